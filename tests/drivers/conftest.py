"""Fixtures of the driver tests: a scripted pty device (`fake_khepera`) and `khepera sim`.

`sim` runs the real emulator as a subprocess, the same command a user types, so killing it is
what unplugging a robot looks like to the driver.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fake_khepera import FakeKhepera

from tests.conftest import EmulatorProcess, start_emulator


@pytest.fixture
def fake() -> Iterator[FakeKhepera]:
    device = FakeKhepera()
    yield device
    device.close()


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[EmulatorProcess]:
    process = start_emulator(tmp_path, tcp=True, camera=True)
    yield process
    process.stop()
