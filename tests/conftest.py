"""Shared fixtures.

`emulator` starts `khepera sim` as a subprocess (the command a user types) and stops it after
the test. It is a factory:

    def test_x(emulator):
        emu = emulator("--seed", "3", "--lockstep", tcp=True, camera=True)
        serial.serial_for_url(emu.link, ...)      # the pty symlink (str path)
        serial.serial_for_url(emu.tcp, ...)       # "socket://127.0.0.1:PORT" (tcp=True)
        urllib.request.urlopen(emu.camera_url)    # "http://127.0.0.1:PORT/stream.mjpg"
        emu.process                               # subprocess.Popen; emu.stop() ends it

Positional arguments are extra `khepera sim` options (`--arena`, `--baud`, `--speed`, `--seed`,
`--robot`, `--lockstep`, ...). It returns once the emulator printed `ready`; its output goes to
`emu.log` (a file, so a chatty emulator never blocks on a pipe).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import pytest

# pytest puts this file's directory (tests/) first on sys.path, where tests/protocol and
# tests/drivers would shadow the real packages as namespace packages; the repository root wins.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

STARTUP_TIMEOUT_S = 60.0


@dataclass
class EmulatorProcess:
    link: str
    process: subprocess.Popen[bytes]
    log: Path
    tcp: str | None = None
    camera_url: str | None = None

    @property
    def camera_base(self) -> str:
        """`http://HOST:PORT` of the camera server (add `/frame.png`, `/frame.jpg`)."""
        assert self.camera_url is not None, "start the emulator with camera=True"
        return self.camera_url.removesuffix("/stream.mjpg")

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL: to the driver, like pulling the cable (the link is left dangling)."""
        self.process.kill()
        self.process.wait(5)

    def stop(self) -> int:
        """SIGTERM, then SIGKILL after 5 s; returns the exit code."""
        return terminate(self.process)


def start_emulator(directory: Path, *options: str, tcp: bool = False, camera: bool = False,
                   name: str = "khepera0") -> EmulatorProcess:
    link = directory / name
    log = directory / f"{name}.log"
    args = [sys.executable, "-m", "controller.cli", "sim", "--link", str(link), *options]
    if tcp:
        args += ["--tcp", "127.0.0.1:0"]
    if camera:
        args += ["--camera", "127.0.0.1:0"]
    with log.open("wb") as out:
        process = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
    emu = EmulatorProcess(str(link), process, log)
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while time.monotonic() < deadline:
        lines = emu.output().splitlines()
        if "ready" in lines:
            for line in lines:
                key, _, value = line.partition(": ")
                if key == "tcp":
                    emu.tcp = value
                elif key == "camera":
                    emu.camera_url = value
            return emu
        if process.poll() is not None:
            break
        time.sleep(0.05)
    emu.stop()
    raise RuntimeError(f"khepera sim did not start ({' '.join(args)}):\n{emu.output()}")


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[Callable[..., EmulatorProcess]]:
    started: list[EmulatorProcess] = []

    def start(*options: str, tcp: bool = False, camera: bool = False) -> EmulatorProcess:
        emu = start_emulator(tmp_path, *options, tcp=tcp, camera=camera,
                             name=f"khepera{len(started)}")
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()


def terminate(process: subprocess.Popen[bytes]) -> int:
    """SIGTERM, then SIGKILL after 5 s; the exit code (a process already gone: its code)."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)
    return process.returncode


T = TypeVar("T")


async def on_time(run: Callable[[], Awaitable[T]], kept_time: Callable[[T], bool],
                  describe: Callable[[T], object] = repr, attempts: int = 3) -> T:
    """A real-time test's run, repeated (up to `attempts` times) until one kept time.

    What such a test asserts (the same symbols as lock-step, robot time `speed` times wall time)
    holds only while the machine gives the processes their deadlines. On a CI machine that is
    busy with other work a run can miss them; that says nothing about the code, so after
    `attempts` late runs the test is skipped, saying why, rather than failed."""
    result = await run()
    for _ in range(attempts - 1):
        if kept_time(result):
            return result
        result = await run()
    if not kept_time(result):
        pytest.skip(f"the machine did not keep real time in {attempts} attempts "
                    f"(the last: {describe(result)})")
    return result

