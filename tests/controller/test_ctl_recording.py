"""Recordings: round trip, damaged files, a killed run, and replay through `ReplayRobot`."""

from __future__ import annotations

import base64
import errno
import json
import os
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest

from controller.behaviours import WheelCommand, make_behaviour
from controller.loop import ControlLoop
from controller.recording import (
    RecordingError,
    RecordingWriteFailed,
    RecordingWriter,
    load_recording,
    replay_robot,
)
from drivers.replay import ReplayCamera, ReplayEnded
from tests.controller.helpers import FakeRobot, Scripted


async def record_fake(path: Path, steps: int = 12) -> FakeRobot:
    robot = FakeRobot()
    robot.proximity = (1, 2, 3, 4, 5, 6, 7, 8)
    writer = RecordingWriter(path, robot.model, 0.05, meta={"why": "test"})
    await ControlLoop(robot, Scripted(robot.model, WheelCommand(4, 6)),
                      observers=[writer]).run(steps=steps)
    return robot


async def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    await record_fake(path)
    rec = load_recording(path)
    assert rec.header.version == 1 and rec.header.meta == {"why": "test"}
    assert rec.model.name == "khepera2" and not rec.truncated
    assert len(rec.steps) == 12 and rec.end is not None and rec.end.summary["steps"] == 12
    s = rec.steps[3]
    assert s.prox == (1, 2, 3, 4, 5, 6, 7, 8) and s.cmd == (4, 6)
    assert s.t == pytest.approx(0.15)
    # FakeRobot moves each encoder by 5 × the last command per step: step 3 has seen 3 moves.
    assert s.enc == (60, 90)


async def test_truncated_last_line_is_tolerated_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    await record_fake(path)
    lines = path.read_bytes().split(b"\n")
    # Drop the end line and cut step 11 (the last) in the middle, as a kill mid-write would:
    # steps 0..10 remain complete.
    path.write_bytes(b"\n".join(lines[:-3]) + b"\n" + lines[-3][:40])
    rec = load_recording(path)
    assert rec.truncated and rec.end is None and len(rec.steps) == 11
    assert rec.steps[-1].step == 10


async def test_damage_wrong_version_and_wrong_format_are_named(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    await record_fake(path)
    lines = path.read_text().split("\n")
    bad = lines.copy()
    bad[4] = bad[4].replace('"prox":[1,2', '"prox":[1')
    path.write_text("\n".join(bad))
    with pytest.raises(RecordingError, match=r"line 5: prox"):
        load_recording(path)
    bad = lines.copy()
    bad[6] = "{garbage"
    path.write_text("\n".join(bad))
    with pytest.raises(RecordingError, match="line 7: not valid JSON"):
        load_recording(path)
    header = json.loads(lines[0])
    header["version"] = 99
    path.write_text("\n".join([json.dumps(header), *lines[1:]]))
    with pytest.raises(RecordingError, match="version 99"):
        load_recording(path)
    path.write_text('{"format": "something-else", "version": 1}\n')
    with pytest.raises(RecordingError, match="not a recording file"):
        load_recording(path)
    path.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        load_recording(path)
    with pytest.raises(RecordingError, match="cannot read"):
        load_recording(tmp_path / "missing.jsonl")


async def test_out_of_range_proximity_and_damaged_frames_are_named(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    await record_fake(path)
    lines = path.read_text().split("\n")
    bad = lines.copy()
    bad[3] = bad[3].replace('"prox":[1,2', '"prox":[1,4096')
    path.write_text("\n".join(bad))
    with pytest.raises(RecordingError, match=r"line 4: prox\[1\].*1023"):
        load_recording(path)
    frame = {"h": 2, "w": 2, "zlib_b64": "bm90IHpsaWI="}  # base64 of b"not zlib"
    step = json.loads(lines[2]) | {"frame": frame}
    path.write_text("\n".join([lines[0], lines[1], json.dumps(step), *lines[3:]]))
    with pytest.raises(RecordingError, match=r"line 3: frame.*does not decode"):
        load_recording(path)
    frame["zlib_b64"] = base64.b64encode(zlib.compress(bytes(5))).decode()
    step = json.loads(lines[2]) | {"frame": frame}
    path.write_text("\n".join([lines[0], lines[1], json.dumps(step), *lines[3:]]))
    with pytest.raises(RecordingError, match=r"line 3: frame.*5 bytes.*needs 12"):
        load_recording(path)


async def test_replay_robot_plays_the_sensor_stream_back(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    await record_fake(path, steps=8)
    rec = load_recording(path)
    robot = replay_robot(rec)
    behaviour = Scripted(robot.model, WheelCommand(1, 2))
    summary = await ControlLoop(robot, behaviour).run(steps=len(robot))
    assert summary.steps == 8
    assert [o.encoders for o in behaviour.seen] == [s.enc for s in rec.steps]
    assert robot.commands[:8] == [(1, 2)] * 8 and robot.commands[8] == (0, 0)
    with pytest.raises(ReplayEnded):
        await robot.read_proximity()


async def test_frames_round_trip_through_replay_camera(tmp_path: Path) -> None:
    class Cam:
        width, height = 80, 60

        def __init__(self) -> None:
            self.n = 0

        async def open(self) -> None: ...

        async def close(self) -> None: ...

        async def grab(self) -> np.ndarray:
            self.n += 1
            frame = np.full((60, 80, 3), 100, np.uint8)
            frame[0:10, 0:self.n] = (230, 20, 20)  # 10·n red pixels
            return frame

    robot = FakeRobot()
    path = tmp_path / "frames.jsonl"
    writer = RecordingWriter(path, robot.model, 0.05, frames=True)
    await ControlLoop(robot, Scripted(robot.model), camera=Cam(),  # type: ignore[arg-type]
                      observers=[writer]).run(steps=5)
    rec = load_recording(path)
    assert [s.camera["red"][0] for s in rec.steps] == [10, 20, 30, 40, 50]  # type: ignore[index]
    replayed = replay_robot(rec)
    approach = make_behaviour("approach-red", replayed.model)
    seen = Scripted(replayed.model)
    await ControlLoop(replayed, seen, camera=ReplayCamera(replayed)).run(steps=5)
    assert [o.camera.blobs["red"].count for o in seen.seen] == [10, 20, 30, 40, 50]  # type: ignore[union-attr]
    assert approach.name == "approach"


@pytest.mark.slow
def test_sigkill_mid_run_keeps_every_flushed_step(tmp_path: Path) -> None:
    path = tmp_path / "killed.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "run", "--sim", "default", "--behaviour",
         "wall-follow", "--record", str(path), "--no-status", "--period", "0.05"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if path.exists() and path.read_bytes().count(b"\n") > 200:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = path.read_bytes().count(b"\n")
    rec = load_recording(path)
    assert rec.end is None and len(rec.steps) >= 200
    assert len(rec.steps) in (lines - 1, lines)  # every complete line is a step
    assert [s.step for s in rec.steps] == list(range(len(rec.steps)))


# --- issue 12: the disk fills during `run --record` -------------------------------------------

class FullAfter:
    """A file that takes `lines` writes, then half of the next one, then reports a full disk
    (as a real one does: the kernel writes what fits, then ENOSPC)."""

    def __init__(self, file: IO[str], lines: int) -> None:
        self.file, self.left = file, lines

    def write(self, text: str) -> int:
        if self.left <= 0:
            self.file.write(text[: len(text) // 2])
            self.file.flush()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.left -= 1
        return self.file.write(text)

    def flush(self) -> None:
        self.file.flush()

    def fileno(self) -> int:
        return self.file.fileno()

    def close(self) -> None:
        self.file.close()


def filling_writer(path: Path, robot: FakeRobot, steps: int) -> RecordingWriter:
    writer = RecordingWriter(path, robot.model, 0.05)
    writer._file = FullAfter(writer._file, steps)  # type: ignore[arg-type]
    return writer


async def test_disk_full_mid_run_keeps_the_flushed_steps_and_stops_the_motors(
        tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    robot = FakeRobot()
    loop = ControlLoop(robot, Scripted(robot.model, WheelCommand(4, 6)),
                       observers=[filling_writer(path, robot, 5)])
    with pytest.raises(RecordingWriteFailed) as err:
        await loop.run(steps=50)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    assert "No space left on device" in message and "after 5 steps" in message
    assert robot.commands[-2:] == [(0, 0), (0, 0)]  # the exit path's stop, then close
    assert loop.summary.steps == 6 and loop.summary.stopped_cleanly
    rec = load_recording(path)
    assert [s.step for s in rec.steps] == [0, 1, 2, 3, 4] and rec.truncated and rec.end is None


async def test_a_full_device_from_the_start_is_one_line(tmp_path: Path) -> None:
    if not Path("/dev/full").is_char_device():
        pytest.skip("no /dev/full")
    with pytest.raises(RecordingWriteFailed, match="/dev/full: No space left on device"):
        RecordingWriter("/dev/full", FakeRobot().model, 0.05)


def test_run_record_on_a_filling_disk_ends_with_one_line_and_the_summary(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from controller.cli import app

    real_init = RecordingWriter.__init__

    def init(self: RecordingWriter, *args: Any, **kwargs: Any) -> None:
        real_init(self, *args, **kwargs)
        self._file = FullAfter(self._file, 30)  # type: ignore[arg-type]

    monkeypatch.setattr(RecordingWriter, "__init__", init)
    path = tmp_path / "run.jsonl"
    result = CliRunner().invoke(app, ["run", "--sim", "default", "--steps", "200",
                                      "--record", str(path), "--no-status"])
    assert result.exit_code == 1, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error")]
    assert len(errors) == 1 and "No space left on device" in errors[0], result.stderr
    assert "motors stopped: yes" in result.stderr and "steps: 31 (error)" in result.stderr
    assert len(load_recording(path).steps) == 30
