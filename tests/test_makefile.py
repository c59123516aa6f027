"""The Makefile's set-up rule: install once, again only when pyproject.toml changes."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def _dry_run(folder: Path, target: str) -> str:
    out = subprocess.run(["make", "--no-print-directory", "-n", target], cwd=folder,
                         capture_output=True, text=True, check=True)
    return out.stdout


@pytest.fixture
def project(tmp_path: Path) -> Path:
    shutil.copy(ROOT / "Makefile", tmp_path / "Makefile")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_fresh_clone_installs_before_running(project: Path) -> None:
    for target in ("demo", "test"):
        plan = _dry_run(project, target)
        assert "-m venv .venv" in plan
        assert "pip install -q -e '.[dev,sb3,sweep]'" in plan
        # the job itself comes after the set-up
        assert plan.index("pip install") < plan.index(".venv/bin/khepera demo"
                                                       if target == "demo"
                                                       else ".venv/bin/pytest")


def test_second_call_does_not_reinstall(project: Path) -> None:
    stamp = project / ".venv" / ".installed"
    stamp.parent.mkdir()
    stamp.touch()
    pyproject = project / "pyproject.toml"
    os.utime(pyproject, (stamp.stat().st_mtime - 10, stamp.stat().st_mtime - 10))
    for target in ("demo", "test"):
        assert "pip install" not in _dry_run(project, target)


def test_newer_pyproject_reinstalls(project: Path) -> None:
    stamp = project / ".venv" / ".installed"
    stamp.parent.mkdir()
    stamp.touch()
    later = stamp.stat().st_mtime + 10
    os.utime(project / "pyproject.toml", (later, later))
    assert "pip install -q -e '.[dev,sb3,sweep]'" in _dry_run(project, "demo")


def test_help_lists_every_job(project: Path) -> None:
    out = subprocess.run(["make", "help"], cwd=project, capture_output=True, text=True,
                         check=True).stdout
    for target in ("demo", "test", "lint", "bench", "clean", "help"):
        assert f"make {target} " in out


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci.split("# The README's test command:")[1]
    readme = (ROOT / "README.md").read_text()
    assert "make test" in readme.split("\n## ")[0] + readme.split("\n## ")[1]


def test_services_install_debians_chromium_and_download_no_browser(project: Path) -> None:
    plan = _dry_run(project, "services")
    assert "command -v chromium" in plan and "apt-get install -y -qq chromium" in plan
    assert "playwright install" not in plan
