"""The real-time rule of `tests/conftest.py`, run on small test files in a pytest subprocess.

- `on_time` retries and skips only when the independent timing probe was late; a run whose
  probe kept time returns its result, and a wrong result fails.
- The probe counts many short stalls (the probe process stopped ten times for 10 ms) and
  judges such a run late, however short its worst single oversleep.
- At the end of the session the skip reasons of real-time tests are printed, and the session
  fails when they skipped more often than they ran.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import TimingProbe

REPO = Path(__file__).resolve().parent.parent

CONFTEST = f"""
import sys
sys.path.insert(0, {str(REPO)!r})
from tests.conftest import (  # noqa: F401  (hooks are found by name)
    on_time, pytest_collection_modifyitems, pytest_configure, pytest_runtest_logreport,
    pytest_sessionfinish, pytest_terminal_summary)
"""

# max_lateness_s=-1: no probe can be that punctual, so the machine "did not keep time"
TESTS = """
from conftest import on_time

async def answer():
    return 42

async def test_busy_machine_a():
    assert await on_time(answer, attempts=2, max_lateness_s=-1) == 42

async def test_busy_machine_b():
    assert await on_time(answer, attempts=1, max_lateness_s=-1) == 42

async def test_kept_time():
    assert await on_time(answer, max_lateness_s=10.0) == 42

async def test_kept_time_but_wrong():
    assert await on_time(answer, max_lateness_s=10.0) == 41

def test_not_real_time():
    pass
"""


def run_pytest(directory: Path, leave_out: str) -> subprocess.CompletedProcess[str]:
    (directory / "conftest.py").write_text(CONFTEST)
    (directory / "test_cases.py").write_text(TESTS)
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o",
            "asyncio_mode=auto", "--rootdir", str(directory), "-k", f"not {leave_out}",
            str(directory / "test_cases.py")]
    return subprocess.run(args, cwd=directory, capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_more_skips_than_runs_fail_the_session_and_the_reasons_are_printed(
        tmp_path: Path) -> None:
    done = run_pytest(tmp_path, "test_kept_time_but_wrong")
    out = done.stdout
    assert done.returncode == 1, out  # no test failed: the rule did it
    assert "2 passed, 2 skipped" in out
    assert "real-time tests: 1 ran, 2 skipped; FAILED: more skipped than ran" in out
    assert "test_busy_machine_a: the machine did not keep real time in 2 attempts" in out
    assert "limits: -1000 ms late" in out and "runnable on average" in out  # the probe's numbers


@pytest.mark.slow
def test_as_many_runs_as_skips_pass_and_a_punctual_wrong_result_fails(tmp_path: Path) -> None:
    done = run_pytest(tmp_path, "test_busy_machine_b")
    out = done.stdout
    # 2 real-time runs (one wrong), 1 skip: the rule holds, the wrong result is a failure
    assert "real-time tests: 2 ran, 1 skipped; ok" in out, out
    assert "1 failed" in out and "test_kept_time_but_wrong" in out and "assert 42 == 41" in out
    assert done.returncode == 1


async def test_the_probe_judges_many_short_stalls_late() -> None:
    # Stop the probe process ten times for 10 ms, as a busy host stalls a virtual machine:
    # however long one oversleep may be, the stalls are counted and the run is judged late.
    async with TimingProbe() as probe:
        assert probe._process is not None
        pid = probe._process.pid
        await asyncio.sleep(0.1)
        for _ in range(10):
            os.kill(pid, signal.SIGSTOP)
            await asyncio.sleep(0.010)
            os.kill(pid, signal.SIGCONT)
            await asyncio.sleep(0.050)
    result = probe.result
    assert result is not None
    assert result.late >= 8, result  # a stall that starts as a sleep ends can be shorter
    assert not result.kept_time(max_lateness_s=10.0, max_runnable=99), result
    assert result.kept_time(10.0, 99, max_late_share=1.0, max_steal=1.0)
    assert 0.0 <= result.steal <= 1.0
    assert "sleeps by more than 5 ms" in str(result) and "stolen" in str(result)

