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
    assert model.config.head == SIZE.head == "symbols"  # the pipeline's output head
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
    # the optimum is the true graph's one sample per arc, so an execution of that very
    # program may come out a little shorter (`quality.optimal`): below 1, but not far
    assert plan["median_ratio"] is None or 0.9 <= plan["median_ratio"] <= 3.0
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


def fake_line(n: int, k: int, seed: int, elman: list[float], bps: int,
              success: float, ratio: float | None) -> dict[str, Any]:
    def acc(values: list[float]) -> dict[str, dict[str, float]]:
        return {str(h): {"mean": v, "lo": v - 0.05, "hi": v + 0.05}
                for h, v in enumerate(values, 1)}
    return {"N": n, "K": k, "seed": seed, "bps": bps, "max_bps": 600, "stopped_by": "rule",
            "true_graph": {"states": 3 * n}, "test_graph_states": 3 * n,
            "accuracy": {name: acc([v / (2 if name == "lookup" else 1) for v in elman])
                         for name in MODELS},
            "ceiling": {str(h): 0.99 for h in range(1, len(elman) + 1)},
            "history_ceiling": {str(h): 0.99 for h in range(1, len(elman) + 1)},
            "planning": {"success_rate": success, "median_ratio": ratio},
            "horizon": len(elman), "stopped_by_rule": True, "goals_met": {},
            "seconds": {"total": 1.0}}


def test_across_seeds_gives_each_arenas_mean_and_range(tmp_path: Path) -> None:
    from controller.experiments.scale import across_seeds

    lines = [fake_line(10, 3, 1, [0.9, 0.8], 400, 1.0, 1.0),
             fake_line(5, 3, 1, [1.0, 1.0], 300, 1.0, 1.0),
             fake_line(10, 3, 2, [0.7, 0.5], 500, 0.9, None),
             fake_line(10, 3, 3, [0.8, 0.5], 330, 0.95, 1.2)]
    groups = across_seeds(lines)
    assert [(g["N"], g["K"], g["seeds"]) for g in groups] == [(10, 3, [1, 2, 3]),
                                                              (5, 3, [1])]
    ten = groups[0]
    assert ten["accuracy"]["elman"]["1"] == pytest.approx({"mean": 0.8, "min": 0.7,
                                                           "max": 0.9, "n": 3})
    assert ten["accuracy"]["lookup"]["2"]["mean"] == pytest.approx((0.4 + 0.25 + 0.25) / 3)
    assert ten["bps"] == pytest.approx({"mean": 410, "min": 330, "max": 500, "n": 3})
    # a seed without a median ratio (no plan succeeded) is left out, and counted out
    assert ten["median_ratio"] == pytest.approx({"mean": 1.1, "min": 1.0, "max": 1.2, "n": 2})
    assert summary(lines)["across_seeds"] == groups
    assert "across_seeds" not in summary(lines[:2])  # one seed per arena: nothing to add
    paths = draw_scale(lines, tmp_path)  # the seeds drawn as mean and range
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_arenas_in_parallel_give_the_lines_of_one_after_the_other(
        line: dict[str, Any], tmp_path: Path) -> None:
    lines = list(run_scale([(3, 3, 600)], [1, 2], tmp_path, SIZE, jobs=2))
    assert [got["seed"] for got in lines] == [1, 2]  # the order asked, whichever ends first

    def same(got: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in got.items() if k not in ("seconds", "arena")}

    assert same(lines[0]) == same(line)  # seed 1, run alone by the module's fixture
    assert lines[1]["layout_seed"] != line["layout_seed"]  # seed 2: another layout
    with pytest.raises(ValueError, match="jobs"):
        next(run_scale([(3, 3, 600)], 1, tmp_path, SIZE, jobs=0))


def test_a_size_names_a_bad_output_head() -> None:
    with pytest.raises(ValueError, match="output head 'softmax'"):
        ScaleSize(head="softmax")  # type: ignore[arg-type]
    assert ScaleSize().head == "symbols"
