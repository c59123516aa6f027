"""`khepera demo --quick`: the whole job end to end on a small budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.cli import app


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_quick_demo_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "report"
    result = CliRunner().invoke(app, ["demo", "--quick", "--out", str(out), "--seed", "2"])
    assert result.exit_code == 0, result.output
    # stdout: the short table and the report folder, not the JSON (it is in summary.json)
    assert "symbol accuracy" in result.stdout and "{" not in result.stdout
    assert result.stdout.splitlines()[-1].startswith(f"report written to {out}/")
    summary = json.loads((out / "summary.json").read_text())
    for name in ("dataset.json", "model.pt", "evaluation.json", "planning.json", "plan.json",
                 "efsm_graph.png", "prediction_tree.png", "executed_path.png"):
        assert (out / name).stat().st_size > 0, name
    assert summary["preprocessing"]["before"] == 30
    assert set(summary["horizons"]) == {"1", "2", "3", "4"}
    assert 0.0 <= summary["horizons"]["1"]["mse"] <= 0.25
    plan = json.loads((out / "plan.json").read_text())
    assert {"program", "predicted", "executed", "goal_reached", "distance",
            "optimal_distance"} <= set(plan)
    assert summary["planning"]["lookup"]["cases"] > 0
    # the exploration carries the simulator's true states, so the report says what it covered
    points = json.loads((out / "dataset.json").read_text())["points"]
    assert all(p["state"] is not None and p["pose"] is not None for p in points)
    coverage = json.loads((out / "evaluation.json").read_text())["coverage"]
    assert 0 < coverage["pairs_seen"] <= coverage["pairs_total"]
    assert coverage["covered_fraction"] > 0
    assert summary["coverage"]["pairs_seen"] == coverage["pairs_seen"]
    # the reactive-learning part: figures of issue 5 and the three policies compared
    for name in ("path_e2.png", "q_c.png", "q_a.png", "q_joint.png", "gaussians.png",
                 "evaluation.json"):
        assert (out / "rl" / name).stat().st_size > 0, name
    assert set(summary["rl"]) == {"learned", "random", "braitenberg"}
    assert summary["rl"]["random"]["collisions_per_1000"] > 0  # random exploration does collide
