"""The one launcher of `khepera sim` as a subprocess (tests, `khepera demo --via-serial`).

    emu = start_emulator(folder, "--seed", "3", "--lockstep", tcp=True, camera=True)
    emu.link          # the pty symlink (str path)
    emu.tcp           # "socket://127.0.0.1:PORT" (tcp=True)
    emu.camera_url    # "http://127.0.0.1:PORT/stream.mjpg" (camera=True)
    emu.stop()        # SIGTERM, then SIGKILL after 5 s

It returns once the emulator printed `ready`. Its output goes to a log file in `folder`, so a
chatty emulator never blocks on a pipe. `running_emulator` is the same as a context manager.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from controller.experiments.errors import EmulatorError

STARTUP_TIMEOUT_S = 60.0
#: how long SIGTERM may take before SIGKILL
STOP_TIMEOUT_S = 5.0


@dataclass
class EmulatorProcess:
    link: str
    process: subprocess.Popen[bytes]
    log: Path
    tcp: str | None = None
    camera_url: str | None = None
    view_url: str | None = None  # `--view HOST:PORT`: the page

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
        self.process.wait(STOP_TIMEOUT_S)

    def stop(self) -> int:
        """SIGTERM, then SIGKILL after 5 s; returns the exit code."""
        return terminate(self.process)


def start_emulator(directory: Path, *options: str, tcp: bool = False, camera: bool = False,
                   name: str = "khepera0",
                   timeout_s: float = STARTUP_TIMEOUT_S) -> EmulatorProcess:
    """`khepera sim --link DIRECTORY/NAME OPTIONS…`, started and ready (raises EmulatorError
    naming the log file when it exits or is not ready within `timeout_s`)."""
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
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        lines = emu.output().splitlines()
        if "ready" in lines:
            for line in lines:
                key, _, value = line.partition(": ")
                if key == "tcp":
                    emu.tcp = value
                elif key == "camera":
                    emu.camera_url = value
                elif key == "view":
                    emu.view_url = value
            return emu
        if process.poll() is not None:
            break
        time.sleep(0.05)
    emu.stop()
    last = (emu.output().strip().splitlines() or ["no output"])[-1]
    raise EmulatorError(f"khepera sim did not start ({last}); its output is in {log}")


@contextlib.contextmanager
def running_emulator(directory: Path, *options: str, tcp: bool = False,
                     camera: bool = False, name: str = "khepera0") -> Iterator[EmulatorProcess]:
    """`start_emulator`, stopped on leaving the block."""
    emu = start_emulator(directory, *options, tcp=tcp, camera=camera, name=name)
    try:
        yield emu
    finally:
        emu.stop()


def terminate(process: subprocess.Popen[bytes]) -> int:
    """SIGTERM, then SIGKILL after 5 s; the exit code (a process already gone: its code)."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(STOP_TIMEOUT_S)
    return process.returncode
