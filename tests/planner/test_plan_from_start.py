"""`khepera plan --from-start`: the chapter's planning example, from the arena's start pose."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.cli import app


@pytest.mark.parametrize("extra", [["--port", "socket://127.0.0.1:9", "--camera", "x"],
                                   ["--sim", "chapter", "--warmup", "2"]])
def test_from_start_refuses_a_robot_or_a_warmup(tmp_path: Path, extra: list[str]) -> None:
    result = CliRunner().invoke(app, ["plan", "--model", str(tmp_path / "m.pt"),
                                      "--from-start", *extra])
    assert result.exit_code == 2
    assert "--from-start" in result.output


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_chapter_regime_model_plans_1_1_1_from_the_start(tmp_path: Path) -> None:
    # Seed 0, as bench/chapter.py's seed 0: plain gradient descent from its first
    # initialisation stops at a training MSE of 0.056 and that network plans nothing; the
    # chapter regime's restarts keep the lowest training MSE (0.0145) and plan 1-1-1
    # (bench/RESULTS.md, issue 14, "Restarts").
    cli = CliRunner()
    data, model = tmp_path / "d.json", tmp_path / "m.pt"
    for args in (["efsm", "explore", "--arena", "chapter", "--regime", "chapter", "--seed", "0",
                  "--out", str(data)],
                 ["efsm", "train", "--data", str(data), "--regime", "chapter", "--seed", "0",
                  "--out", str(model)]):
        result = cli.invoke(app, args)
        assert result.exit_code == 0, result.output
    result = cli.invoke(app, ["plan", "--model", str(model), "--sim", "chapter", "--goal",
                              "green-reached", "--from-start", "--execute", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert out["from_start"] and out["start_pose"] == [150.0, 75.0, 0.0]
    assert out["start_symbol"] == "Ro"
    assert out["program"] == [1, 1, 1]
    assert [s["symbol"] for s in out["executed"]] == ["R", "B", "G"]
    assert out["goal_reached"]
    assert out["distance"] == pytest.approx(out["optimal_distance"], abs=1e-3)
