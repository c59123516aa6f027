"""`khepera sim` as a subprocess for driver tests and benchmarks: the command a user types."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

STARTUP_S = 30.0


@dataclass
class SimProcess:
    proc: subprocess.Popen[str]
    link: str
    endpoints: dict[str, str] = field(default_factory=dict)  # "tcp", "camera" -> URL
    _reader: threading.Thread | None = None

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(5)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.kill()
        if self._reader is not None:
            self._reader.join(5)  # it ends at EOF, now that the process is gone
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def start_sim(link: Path, *options: str) -> SimProcess:
    """`khepera sim --link LINK OPTIONS`, returned once it prints `ready`."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "sim", "--link", str(link), *options],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sim = SimProcess(proc, str(link))
    deadline = time.monotonic() + STARTUP_S
    assert proc.stdout is not None
    seen: list[str] = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        key, _, value = line.strip().partition(": ")
        if key in ("tcp", "camera"):
            sim.endpoints[key] = value
        if line.strip() == "ready":
            # Keep reading its output, or a chatty emulator blocks on a full pipe.
            sim._reader = threading.Thread(target=proc.stdout.read, daemon=True)
            sim._reader.start()
            return sim
    sim.stop()
    raise RuntimeError("khepera sim did not start:\n" + "".join(seen))
