"""The port vanishing mid-run (`--faults close=T`): `khepera run` exits non-zero within a second,
names the port, stops, and leaves a recording that loads up to the last step (issue 8)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from controller.recording import load_recording

Start = Callable[..., Any]  # the `emulator` fixture (tests/conftest.py)
pytestmark = pytest.mark.slow

CLOSE_AFTER_S = 8.0  # long enough for `khepera run` to start and record steps on a busy machine


def test_run_exits_within_a_second_of_the_port_closing(emulator: Start, tmp_path: Path) -> None:
    emu = emulator("--seed", "2", "--faults", f"close={CLOSE_AFTER_S}")
    record = tmp_path / "run.jsonl"
    env = {**os.environ, "COLUMNS": "400"}  # rich must not wrap the message with the path
    err_path = tmp_path / "run.err"
    reported = None  # when the error message appeared: the loop's own reaction
    with err_path.open("wb") as err:
        run = subprocess.Popen(
            [sys.executable, "-m", "controller.cli", "run", "--port", emu.link, "--behaviour",
             "wall-follow", "--record", str(record), "--no-status"],
            stdout=subprocess.DEVNULL, stderr=err, env=env)
        try:
            deadline = time.monotonic() + CLOSE_AFTER_S + 30
            while run.poll() is None and time.monotonic() < deadline:
                if reported is None and b"error:" in err_path.read_bytes():
                    reported = time.time()
                time.sleep(0.005)
            exited = time.time()
        finally:
            if run.poll() is None:
                run.kill()
        code = run.wait()
    unplugged = re.search(r"unplugged at unix time ([0-9.]+)", emu.output())
    assert unplugged, emu.output()
    assert code == 1
    closed_at = float(unplugged.group(1))
    reaction = (reported or exited) - closed_at
    assert 0.0 < reaction < 0.5  # detected, motors told to stop, recording closed, reported
    message = (tmp_path / "run.err").read_text().replace("\n", "")
    assert f"error: {emu.link}" in message and "port closed" in message, message
    assert not Path(emu.link).exists()  # the emulator removed the link, as on an unplug

    recording = load_recording(record)
    steps = [s.step for s in recording.steps]
    assert len(steps) > 20  # at 20 Hz for several seconds before the unplug
    assert steps == list(range(len(steps)))
    assert recording.end is not None and recording.end.summary["reason"] == "error"
    assert recording.end.summary["steps"] == len(steps)
    assert f"steps: {len(steps)} (error)" in message
    # The limit is for the whole process. What follows the message is interpreter
    # teardown, which `controller.cli` makes slow by importing torch and matplotlib for every
    # subcommand (0.45 s on an idle machine, over 1 s on a busy one).
    assert exited - closed_at < 1.0, f"message after {reaction:.2f} s, exit after " \
        f"{exited - closed_at:.2f} s"
