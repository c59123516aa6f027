"""`khepera plan --sim efsm --execute --json` end to end: explore, train, plan and drive.

The model is the full-size one of bench/RESULTS.md (101 BPs of seed 1, 5,000 iterations): a
60-BP / 3,000-iteration model never learnt the start state's neighbourhood and looped between
red and blue until the budget ran out.
"""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.cli import app


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_plan_execute_json_reports_what_happened(tmp_path: Path) -> None:
    cli = CliRunner()
    data, model = tmp_path / "d.json", tmp_path / "m.pt"
    for args in (["efsm", "explore", "--arena", "efsm", "--branching-points", "101", "--seed",
                  "1", "--out", str(data)],
                 ["efsm", "train", "--data", str(data), "--iterations", "5000", "--out",
                  str(model)]):
        result = cli.invoke(app, args)
        assert result.exit_code == 0, result.output
    result = cli.invoke(app, ["plan", "--model", str(model), "--sim", "efsm", "--goal",
                              "green-reached", "--execute", "--json", "--seed", "4",
                              "--warmup", "3"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert {"program", "predicted", "executed", "goal_reached", "distance",
            "optimal_distance"} <= set(out)
    assert out["goal"] == "G" and len(out["program"]) == len(out["predicted"]) >= 1
    steps = out["executed"]
    assert 1 <= len(steps) <= 8  # the default budget
    # the reported distance is what was driven, and a step is flagged exactly when its
    # observed symbol differs from the prediction or d is off by more than 0.1
    assert out["distance"] == pytest.approx(sum(s["d"] for s in steps), abs=1e-3)
    for s in steps:
        off = s["symbol"] != s["predicted"]["symbol"] or abs(s["d"] - s["predicted"]["d"]) > 0.1
        assert s["mispredicted"] == off
    assert out["mispredictions"] == sum(s["mispredicted"] for s in steps)
    # the goal is reached, on the last step only, no worse than 1.1 × the true optimum
    assert out["goal_reached"] and steps[-1]["symbol"] == "G"
    assert all(s["symbol"] != "G" for s in steps[:-1])
    assert out["optimal_distance"] > 0
    assert out["distance"] <= 1.1 * out["optimal_distance"]


def test_a_model_of_other_colours_than_the_arenas_is_refused(tmp_path: Path) -> None:
    cli = CliRunner()
    arena = json.loads((Path(__file__).parents[2] / "sim_backend" / "arenas" /
                        "efsm.json").read_text())
    arena["objects"][0].update(colour="yellow", name="1 yellow")
    yellow = tmp_path / "yellow.json"
    yellow.write_text(json.dumps(arena))
    data, model = tmp_path / "d.json", tmp_path / "m.pt"
    for args in (["efsm", "synth", "--out", str(data), "--branching-points", "30"],
                 ["efsm", "train", "--data", str(data), "--iterations", "20", "--out",
                  str(model)]):
        result = cli.invoke(app, args)
        assert result.exit_code == 0, result.output
    result = cli.invoke(app, ["plan", "--model", str(model), "--sim", str(yellow),
                              "--goal", "green-reached"])
    assert result.exit_code != 0
    assert "reads the colours ['red', 'green', 'blue']" in result.output
    assert "['yellow', 'green', 'blue']" in result.output
