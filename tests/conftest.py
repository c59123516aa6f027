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

import asyncio
import os
import shutil
import sys
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest

# pytest puts this file's directory (tests/) first on sys.path, where tests/protocol and
# tests/drivers would shadow the real packages as namespace packages; the repository root wins.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# The one launcher of `khepera sim` (re-exported: tests import these names from here).
from controller.experiments.emulator import (
    STARTUP_TIMEOUT_S,
    EmulatorProcess,
    start_emulator,
    terminate,
)

__all__ = ["EmulatorProcess", "on_time", "start_emulator", "terminate"]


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


T = TypeVar("T")

# --- real-time tests ------------------------------------------------------------------------
#
# A real-time test (one that calls `on_time`) asserts what holds only while the machine gives
# the processes their deadlines. Whether it did is decided by an independent probe, never by
# the result under test: `TimingProbe` is a separate process that, while the test runs, sleeps
# PROBE_INTERVAL_S again and again (is a waiting process woken on time?), after each sleep
# counts the runnable processes of the whole machine (Linux /proc/stat `procs_running`: is
# there a core for each process that wants one?), and over the run reads the CPU time the
# hypervisor took from this virtual machine (/proc/stat's `steal`). It shares nothing with
# the code under test (no event loop, no GIL; a slow regression of ours neither adds
# runnable processes nor steals time, and the scheduler wakes a process that mostly sleeps
# ahead of busy ones), so a clock that sleeps too long or a blocked event loop cannot make
# the probe late, and FAILS. A run is repeated when, during it, the probe
#   - overslept once by more than `max_lateness_s` (one long stall), or
#   - overslept by more than PROBE_LATE_S in more than `max_late_share` of its sleeps (many
#     short ones: 20 stalls of 15 ms miss 20 deadlines of the 12.5 ms serial test and never
#     make one 20 ms oversleep), or
#   - saw more of the machine's CPU time stolen than `max_steal`, or
#   - saw on average more runnable processes than the cores plus the test's own
#     `own_processes` (and the probe);
# after `attempts` such runs the test is skipped, with the probe's numbers as the reason.
# Measured on this 2-core VM (5 ms sleeps, 10 s): idle, beside the serial test, beside two
# busy loops and a niced one, no sleep overslept by 5 ms; beside four busy loops and a niced
# one, 0.05 % did. (A probe timing its own CPU work is no measure: the scheduler favours a
# process that mostly sleeps.)
#
# The session rule (`pytest_terminal_summary`, `pytest_sessionfinish`): the skip reasons of
# real-time tests are always printed, and the run fails (exit code 1) when real-time tests
# skipped more often than they ran, so skips cannot hide a regression in CI.

PROBE_INTERVAL_S = 0.005
PROBE_MAX_LATENESS_S = 0.02
PROBE_LATE_S = 0.005
PROBE_MAX_LATE_SHARE = 0.002
PROBE_MAX_STEAL = 0.01
PROBE_OWN_PROCESSES = 2  # a test and the one helper (emulator, broker) it keeps busy
_PROBE = """
import select, sys, time

def stat():
    running, steal, total = 0, 0, 0
    try:
        with open("/proc/stat") as f:
            for line in f:
                if line.startswith("cpu "):
                    ticks = [int(v) for v in line.split()[1:9]]  # user .. steal
                    steal, total = ticks[7], sum(ticks)
                elif line.startswith("procs_running"):
                    running = int(line.split()[1]) - 1  # not the probe itself
    except (OSError, ValueError, IndexError):
        pass
    return running, steal, total

interval, late_s = float(sys.argv[1]), float(sys.argv[2])
worst, samples, busy, late = 0.0, 0, 0, 0
_, steal0, total0 = stat()
print("ready", flush=True)
while True:
    t0 = time.monotonic()
    if select.select([sys.stdin], [], [], interval)[0]:
        break
    over = time.monotonic() - t0 - interval
    worst = max(worst, over)
    late += over > late_s
    busy += stat()[0]
    samples += 1
_, steal1, total1 = stat()
stolen = (steal1 - steal0) / max(total1 - total0, 1)
print(f"{worst:.6f} {samples} {busy / max(samples, 1):.3f} {late} {stolen:.6f}", flush=True)
"""


@dataclass(frozen=True)
class ProbeResult:
    worst_lateness_s: float  # the worst oversleep of one PROBE_INTERVAL_S sleep
    samples: int
    runnable: float  # mean runnable processes on the machine, the probe not counted
    wall_s: float
    late: int = 0  # sleeps overslept by more than PROBE_LATE_S
    steal: float = 0.0  # share of the machine's CPU time the hypervisor took

    @property
    def late_share(self) -> float:
        return self.late / max(self.samples, 1)

    def kept_time(self, max_lateness_s: float, max_runnable: float,
                  max_late_share: float = PROBE_MAX_LATE_SHARE,
                  max_steal: float = PROBE_MAX_STEAL) -> bool:
        return self.worst_lateness_s <= max_lateness_s and self.runnable <= max_runnable \
            and self.late_share <= max_late_share and self.steal <= max_steal

    def __str__(self) -> str:
        return (f"overslept up to {self.worst_lateness_s * 1000:.1f} ms "
                f"({self.late} of {self.samples} sleeps by more than "
                f"{PROBE_LATE_S * 1000:g} ms) with {self.runnable:.1f} processes runnable on "
                f"average and {self.steal:.1%} of the CPU time stolen")


class TimingProbe:
    """`async with TimingProbe() as probe:` runs the probe process around the block;
    `probe.result` afterwards."""

    def __init__(self, interval_s: float = PROBE_INTERVAL_S, late_s: float = PROBE_LATE_S
                 ) -> None:
        self.interval_s = interval_s
        self.late_s = late_s
        self.result: ProbeResult | None = None
        self._process: asyncio.subprocess.Process | None = None
        self._t0 = 0.0

    async def __aenter__(self) -> TimingProbe:
        self._process = await asyncio.create_subprocess_exec(
            sys.executable, "-c", _PROBE, str(self.interval_s), str(self.late_s),
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE)
        assert self._process.stdout is not None
        ready = await asyncio.wait_for(self._process.stdout.readline(), STARTUP_TIMEOUT_S)
        assert ready.strip() == b"ready", ready
        self._t0 = time.monotonic()
        return self

    async def __aexit__(self, *exc: object) -> None:
        process = self._process
        assert process is not None and process.stdin is not None
        process.stdin.close()  # EOF ends the probe's loop
        out, _ = await asyncio.wait_for(process.communicate(), STARTUP_TIMEOUT_S)
        worst, samples, share, late, steal = out.split()
        self.result = ProbeResult(float(worst), int(samples), float(share),
                                  time.monotonic() - self._t0, int(late), float(steal))


async def on_time(run: Callable[[], Awaitable[T]], attempts: int = 3,
                  max_lateness_s: float = PROBE_MAX_LATENESS_S,
                  own_processes: int = PROBE_OWN_PROCESSES,
                  max_late_share: float = PROBE_MAX_LATE_SHARE,
                  max_steal: float = PROBE_MAX_STEAL) -> T:
    """`run()`'s result from the first of up to `attempts` runs during which the timing
    probe kept time (oversleeping by at most `max_lateness_s`, by more than PROBE_LATE_S in
    at most `max_late_share` of its sleeps, at most `max_steal` of the CPU time stolen, no
    more runnable processes on average than cores + `own_processes`); skipped when none did.

    The result is not looked at: the caller asserts on it, and a wrong result of a run with
    a punctual probe fails the test."""
    max_runnable = (os.cpu_count() or 1) + own_processes
    late: list[ProbeResult] = []
    for _ in range(attempts):
        async with TimingProbe() as probe:
            result = await run()
        assert probe.result is not None
        if probe.result.kept_time(max_lateness_s, max_runnable, max_late_share, max_steal):
            return result
        late.append(probe.result)
    pytest.skip(f"the machine did not keep real time in {attempts} attempts: the timing "
                f"probe {'; '.join(str(r) for r in late)} (limits: "
                f"{max_lateness_s * 1000:g} ms late, {max_late_share:.1%} of sleeps "
                f"{PROBE_LATE_S * 1000:g} ms late, {max_steal:.0%} stolen, "
                f"{max_runnable} runnable)")


REALTIME = "realtime"
_realtime_reports: dict[str, list[pytest.TestReport]] = {"ran": [], "skipped": []}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", f"{REALTIME}: a real-time test (it calls on_time); "
                            "added automatically")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test whose body calls `on_time` as real-time (no test can forget it)."""
    for item in items:
        function = getattr(item, "function", None)
        if function is not None and "on_time" in function.__code__.co_names:
            item.add_marker(REALTIME)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if REALTIME not in report.keywords:
        return
    if report.skipped:
        _realtime_reports["skipped"].append(report)
    elif report.when == "call":
        _realtime_reports["ran"].append(report)


def _realtime_verdict() -> tuple[int, int, bool]:
    ran, skipped = len(_realtime_reports["ran"]), len(_realtime_reports["skipped"])
    return ran, skipped, skipped > ran


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int,
                            config: pytest.Config) -> None:
    ran, skipped, failing = _realtime_verdict()
    if not skipped:
        return
    terminalreporter.section("real-time tests")
    for report in _realtime_reports["skipped"]:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        terminalreporter.write_line(f"SKIPPED {report.nodeid}: "
                                    f"{str(reason).removeprefix('Skipped: ')}")
    verdict = "FAILED: more skipped than ran" if failing else "ok"
    terminalreporter.write_line(f"real-time tests: {ran} ran, {skipped} skipped; {verdict}")


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if _realtime_verdict()[2] and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


# A real headless browser (Debian's Chromium, driven by Playwright) for the live view's tests.
# `make services` installs chromium when root on Debian; without it these tests are skipped
# with the reason (a failure in CI). No browser is downloaded: Playwright drives it.
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture
async def browser() -> AsyncIterator[Any]:
    playwright = pytest.importorskip("playwright.async_api")
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):  # `make test` installs it: in CI a missing browser is a failure
            pytest.fail(f"{CHROMIUM} is missing: `make services` should have installed chromium")
        pytest.skip("Debian's chromium is not installed (apt-get install chromium; "
                    "`make services` installs it as root)")
    async with playwright.async_playwright() as p:
        # root (CI) cannot use Chromium's sandbox
        chrome = await p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield chrome
        finally:
            await chrome.close()
