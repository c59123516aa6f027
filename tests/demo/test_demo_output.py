"""`khepera demo`'s output as a user reads it: a short table ending with the report folder, or
with `--json` the summary's JSON (the pipeline is replaced by fixed numbers: this is about the
CLI, `test_demo.py` runs the real one)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

import controller.experiments.demo as demo
from controller.cli import app

NUMBERS: dict[str, Any] = {
    "preprocessing": {"before": 101, "after": 97}, "train_mse": 0.0123, "train_seconds": 41.7,
    "horizons": {"1": {"mse": 0.01, "symbol_accuracy": 0.984},
                 "2": {"mse": 0.02, "symbol_accuracy": 0.871}},
    "baselines": {}, "situatedness": 2,
    "planning": {"elman": {"success_rate": 0.95, "median_ratio": 1.0, "cases": 40},
                 "lookup": {"success_rate": 0.6, "median_ratio": 1.25, "cases": 40}},
    "plan": {"program": [1, 0], "goal_reached": True, "distance": 0.5, "optimal_distance": 0.4,
             "optimal_program": [0, 1, 1]},
    "exploration": {"seconds": 60.2, "control_steps": 9000, "missed_deadlines": 0,
                    "repeated_frames": 0, "speed": None},
    "via_serial": False,
    "coverage": {"pairs_seen": 20, "pairs_total": 22, "covered_fraction": 0.982,
                 "ceiling": {"1": 1.0, "2": 0.996}},
    "rl": {"learned": {"collisions_per_1000": 1.5}, "random": {"collisions_per_1000": 40.0}},
    "files": ["report/dataset.json"], "seconds": 160.4,
}


@pytest.fixture
def fixed_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    async def run_demo(out: Path, *args: object, **kwargs: object) -> dict[str, Any]:
        return json.loads(json.dumps(NUMBERS))

    monkeypatch.setattr(demo, "run_demo", run_demo)


def test_the_demo_ends_with_a_short_table(fixed_numbers: None, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert len(text.splitlines()) < 25 and "{" not in text  # not the JSON
    for row in ("101 BPs (97 after preprocessing)", "h1 0.98", "h2 0.87", "elman 0.95",
                "lookup 0.60", "lookup 1.25 (median)",
                "[1, 0] reached, distance 0.5", "0.4 by [0, 1, 1]", "learned 1.5", "160.4",
                "20 of 22 (state, decision) pairs, 0.98 covered"):
        assert row in text, row
    assert "link latency" not in text  # in process there is no link
    assert text.splitlines()[-1].startswith(f"report written to {tmp_path / 'rep'}/")


def test_a_plan_that_is_the_optimal_program_says_so(monkeypatch: pytest.MonkeyPatch,
                                                     tmp_path: Path) -> None:
    """Executed longer than the graph's optimum by the optimum's own program: the graph keeps
    one sample of each arc's distance, so the table must not read as a worse plan."""
    numbers = json.loads(json.dumps(NUMBERS))
    numbers["plan"].update(program=[1, 1, 0], distance=0.94, optimal_distance=0.72,
                           optimal_program=[1, 1, 0])

    async def run_demo(out: Path, *args: object, **kwargs: object) -> dict[str, Any]:
        return numbers

    monkeypatch.setattr(demo, "run_demo", run_demo)
    result = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    assert "[1, 1, 0] reached, distance 0.94" in result.stdout
    assert "0.72 by the same program" in result.stdout


def test_json_prints_the_summary_without_the_file_list(fixed_numbers: None,
                                                       tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "rep"), "--json"])
    assert result.exit_code == 0, result.output
    expected = {k: v for k, v in NUMBERS.items() if k != "files"}
    assert json.loads(result.stdout) == expected


def test_through_the_link_the_table_gives_its_latency(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    numbers = json.loads(json.dumps(NUMBERS))
    numbers["via_serial"], numbers["coverage"] = True, None
    numbers["exploration"].update(speed=4.0, latency_ms={"p50": 6.6, "p90": 8.37, "p99": 10.5})

    async def run_demo(out: Path, *args: object, **kwargs: object) -> dict[str, Any]:
        return numbers

    monkeypatch.setattr(demo, "run_demo", run_demo)
    result = CliRunner().invoke(app, ["demo", "--via-serial", "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    assert "serial ×4" in result.stdout
    assert "p50 6.6, p90 8.4 ms (robot time" in result.stdout
    assert "coverage" not in result.stdout
