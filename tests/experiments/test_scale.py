"""`bench/scale.py`'s pipeline on the smallest generated arena with tiny budgets: the JSON line
has the documented shape, its numbers are what they claim to be, and the figures redraw from
a saved JSONL."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from controller.efsm.models.modelfile import load_model
from controller.experiments.scale import MODELS, ScaleSize, goals_met, run_scale, summary
from controller.experiments.scale_figures import draw_scale, read_lines

BPS, HORIZON, GOALS = 24, 3, 4
SIZE = ScaleSize(bps=BPS, iterations=60, members=2, gru_iterations=30, test_bps=14,
                 horizon=HORIZON, goals=GOALS, plan_horizon=3, plan_budget=4, hidden=5)


@pytest.fixture(scope="module")
def line(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("scale")
    lines = list(run_scale([(3, 3, 600)], 1, out, SIZE))
    assert len(lines) == 1
    return lines[0]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_line_shape_and_numbers(line: dict[str, Any]) -> None:
    assert json.loads(json.dumps(line)) == line  # one JSON line, nothing unserialisable
    assert (line["N"], line["K"], line["seed"]) == (3, 3, 1)
    for name in ("arena", ):
        assert Path(line[name]).exists()
    # one network size for the on-line learner (whose errors the stopping rule scores) and
    # the model trained after it
    data = json.loads((Path(line["arena"]).parent / "dataset-n3-k3-s1.json").read_text())
    assert data["meta"]["exploration"]["training"]["hidden"] == SIZE.hidden
    model, _, _ = load_model(Path(line["arena"]).parent / "model-n3-k3-s1.pt")
    assert model.config.hidden == SIZE.hidden
    # a fixed budget: exactly that many BPs, and the rule did not stop it
    assert line["bps"] == BPS
    assert line["stopped_by"] == "budget" and line["stopped_by_rule"] is False
    assert line["true_graph"]["states"] >= 6  # an observed and a reached state per landmark
    assert set(line["accuracy"]) == set(MODELS)
    for name, acc in line["accuracy"].items():
        assert list(acc) == [str(h) for h in range(1, HORIZON + 1)], name
        for h, v in acc.items():
            assert 0.0 <= v["lo"] <= v["mean"] <= v["hi"] <= 1.0, (name, h, v)
    plan = line["planning"]
    # three colours, each reached somewhere: the goal symbols are the three "reached" ones
    assert len(plan["goals"]) == 3 and all(not g.endswith("o") for g in plan["goals"])
    assert plan["starts"] == math.ceil(GOALS / 3)
    # every landmark is reachable (the arena was validated), so no (start, goal) is dropped
    assert plan["cases"] == plan["starts"] * len(plan["goals"])
    assert 0.0 <= plan["success_rate"] <= 1.0
    assert plan["median_ratio"] is None or plan["median_ratio"] >= 1.0 - 1e-9
    stages = line["seconds"]
    assert list(stages) == ["generate", "explore", "train", "test_runs", "baselines",
                            "evaluate", "planning", "total"]
    assert abs(sum(v for k, v in stages.items() if k != "total") - stages["total"]) < 1.0
    # the bars follow from the numbers in the line (no horizon 10 here: no h10 bar)
    el = {int(h): v["mean"] for h, v in line["accuracy"]["elman"].items()}
    met = line["goals_met"]
    assert "elman_h10_ge_0.80" not in met
    assert met["elman_h1_h5_ge_0.90"] == all(v >= 0.90 for v in el.values())
    assert met["planning_success_ge_0.95"] == (plan["success_rate"] >= 0.95)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_figures_redraw_from_jsonl(line: dict[str, Any], tmp_path: Path) -> None:
    saved = tmp_path / "scale.jsonl"
    saved.write_text(json.dumps(line) + "\n" + json.dumps(summary([line])) + "\n\n")
    assert read_lines(saved) == [line]
    paths = draw_scale(read_lines(saved), tmp_path / "fig")
    assert [p.name for p in paths] == ["scale_horizon.png", "scale_vs_n.png", "scale_bps.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_goals_met_at_the_bars() -> None:
    def acc(values: list[float]) -> dict[str, dict[str, float]]:
        return {str(h): {"mean": v, "lo": v, "hi": v} for h, v in enumerate(values, 1)}
    ok = {"success_rate": 0.95, "median_ratio": 1.05}
    met = goals_met(acc([0.9] * 5 + [0.85] * 4 + [0.8]), ok)
    assert met == {"elman_h1_h5_ge_0.90": True, "elman_all_ge_0.95": False,
                   "elman_h10_ge_0.80": True, "planning_success_ge_0.95": True,
                   "median_ratio_le_1.05": True}
    met = goals_met(acc([0.95] * 4 + [0.89] + [0.95] * 4 + [0.79]),
                    {"success_rate": 0.94, "median_ratio": None})
    assert met == {"elman_h1_h5_ge_0.90": False, "elman_all_ge_0.95": False,
                   "elman_h10_ge_0.80": False, "planning_success_ge_0.95": False,
                   "median_ratio_le_1.05": False}
