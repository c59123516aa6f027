"""Flood benchmark: pty `B` round trips while a TCP client floods `khepera sim` and never reads.

Starts `khepera sim --link PATH --tcp 127.0.0.1:0` as a subprocess, measures `--count` pty round
trips of `B` idle (the baseline), then starts a client that sends `N\\r` as fast as the socket
takes it and never reads a reply, and measures `--count` pty round trips and `--count` round
trips of a second, well-behaved TCP client during the flood. Prints p50 / p99 / max in ms for
each, the bytes the flooder got sent and the emulator's memory growth; the last line is one JSON
object. Issue 12's goal: pty p99 under 50 ms during the flood.

    .venv/bin/python bench/flood.py [--count 1000] [--lead 0]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import _bench
import numpy as np
import serial

from sim_backend.flooder import Flooder

GOAL_P99_MS = 50.0


class Sim:
    """`khepera sim` with a pty and TCP, for the length of a `with`."""

    def __init__(self) -> None:
        self._dir = tempfile.TemporaryDirectory()
        self.link = str(Path(self._dir.name) / "khepera0")
        self.tcp: tuple[str, int] | None = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "controller.cli", "sim", "--link", self.link,
             "--tcp", "127.0.0.1:0"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def __enter__(self) -> Sim:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            key, _, value = line.strip().partition(": ")
            if key == "tcp":
                host, _, port = value.removeprefix("socket://").rpartition(":")
                self.tcp = (host, int(port))
            if line.strip() == "ready":
                # Keep reading its output, so a chatty emulator never blocks on the pipe.
                self.log: list[str] = []
                threading.Thread(target=self._drain, daemon=True).start()
                return self
        raise RuntimeError(f"khepera sim exited with {self.proc.wait()}")

    def _drain(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.log.append(line)

    def rss_kib(self) -> int:
        with open(f"/proc/{self.proc.pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0

    def __exit__(self, *exc: object) -> None:
        start = time.monotonic()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.stop_s = time.monotonic() - start
        self._dir.cleanup()


def round_trips(port: Any, count: int) -> dict[str, float]:
    """`count` round trips of `B`, one at a time; p50, p99 and max in ms."""
    times = []
    for _ in range(count):
        start = time.perf_counter()
        port.write(b"B\r")
        reply = port.read_until(b"\n")
        times.append(time.perf_counter() - start)
        if reply != b"b,5.02,5.01\r\n":
            raise RuntimeError(f"B answered {reply!r}")
    ms = np.array(times) * 1000.0
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()), "count": count}


def show(label: str, stats: dict[str, float]) -> None:
    print(f"{label:<34} p50 {stats['p50_ms']:7.2f} ms   p99 {stats['p99_ms']:7.2f} ms   "
          f"max {stats['max_ms']:7.2f} ms   (n={stats['count']:.0f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000, help="round trips per measurement")
    parser.add_argument("--lead", type=float, default=0.0,
                        help="seconds of flood before measuring (0: measure from its start, "
                        "while the emulator still takes the flood's input, the worst case)")
    args = parser.parse_args()
    print(f"machine: {_bench.machine()}")
    result: dict[str, Any] = {"count": args.count, "goal_p99_ms": GOAL_P99_MS}
    with Sim() as sim:
        assert sim.tcp is not None
        with serial.serial_for_url(sim.link, timeout=5.0) as pty:
            result["pty_idle"] = round_trips(pty, args.count)
            show("pty B, idle:", result["pty_idle"])
            rss = sim.rss_kib()
            flooder = Flooder(sim.tcp)
            try:
                time.sleep(args.lead)
                result["pty_flooded"] = round_trips(pty, args.count)
                show("pty B, one TCP client flooding:", result["pty_flooded"])
                with serial.serial_for_url(f"socket://{sim.tcp[0]}:{sim.tcp[1]}",
                                           timeout=5.0) as other:
                    result["tcp_flooded"] = round_trips(other, args.count)
                show("2nd TCP client B, flooding:", result["tcp_flooded"])
                result["flooder_bytes_sent"] = flooder.sent
                result["rss_growth_kib"] = sim.rss_kib() - rss
            finally:
                flooder.close()
        log = list(sim.log)
    result["stop_s"] = sim.stop_s
    result["log_lines"] = len(log)
    result["goal_met"] = result["pty_flooded"]["p99_ms"] < GOAL_P99_MS
    print(f"flooder sent {result['flooder_bytes_sent'] / 1e6:.1f} MB of N lines; emulator RSS "
          f"grew {result['rss_growth_kib'] / 1024:.1f} MiB; {len(log)} log lines; SIGTERM took "
          f"{sim.stop_s:.2f} s")
    print(f"goal pty p99 < {GOAL_P99_MS:.0f} ms while flooded: "
          f"{'met' if result['goal_met'] else 'NOT met'}")
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
