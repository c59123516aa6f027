"""The verdict rules of `khepera reproduce`, on made-up numbers."""

from typing import Any

from controller.experiments.reproduce_rows import efsm_rows, range_verdict, rl_rows


def _mode(after: int, program: list[int], reached: bool, distance: float) -> dict[str, Any]:
    return {"preprocessing": {"before": 101, "after": after},
            "train": {"mse": [0.01, 0.015, 0.02, 0.02, 0.02]},
            "test": {"mse": [0.01, 0.02, 0.05, 0.1, 0.4],
                     "symbol_accuracy": [1.0, 0.98, 0.95, 0.92, 0.7]},
            "programs": {"symbol_accuracy": [1.0, 1.0, 0.95, 0.9, 0.8], "unclear": 3,
                         "outputs": 160},
            "plan": {"program": program, "executed": program, "goal_reached": reached,
                     "distance": distance, "optimal_distance": 0.2155,
                     "optimal_program": [1, 1, 1]},
            "situatedness": 2}


def test_range_verdict() -> None:
    assert range_verdict((0.01, 0.02), [0.012, 0.024]) == "match"
    assert range_verdict((0.01, 0.02), [0.001, 0.004]) == "better"
    assert range_verdict((0.01, 0.02), [0.01, 0.03]) == "worse"


def test_chapter_like_numbers_match_and_a_missed_plan_is_worse() -> None:
    rows = {r["id"]: r for r in efsm_rows(_mode(86, [1, 1, 1], True, 0.2155),
                                          _mode(101, [1, 1, 1], True, 0.2155))}
    assert rows["efsm.preprocessing"]["verdict"] == "match"
    assert rows["efsm.preprocessing"]["ours_chapter_mode"] == "101 → 86"
    assert rows["efsm.train_mse"]["verdict"] == "match"
    assert rows["efsm.test_mse"]["verdict"] == "worse"  # 0.4 > 1.25 × 0.25
    assert rows["efsm.horizons"]["verdict"] == "match"  # h1–h4 ≥ 0.9, h5 less
    assert rows["efsm.programs32"]["verdict"] == "match"
    assert rows["efsm.plan111"]["verdict"] == "match"
    bad = {r["id"]: r for r in efsm_rows(_mode(60, [0, 1], True, 0.63),
                                         _mode(101, [1, 1, 1], True, 0.2155))}
    assert bad["efsm.preprocessing"]["verdict"] == "worse"
    assert bad["efsm.plan111"]["verdict"] == "worse"
    slow = efsm_rows(_mode(86, [1, 1, 1], True, 0.30), _mode(101, [1, 1, 1], True, 0.2))
    assert {r["id"]: r for r in slow}["efsm.plan111"]["verdict"] == "worse"  # not optimal


def _rl_part(qa_min: float, hits: float) -> dict[str, Any]:
    return {"q": {"turn_min": 0.1, "turn_median": 0.1, "forward_near": 0.5,
                  "forward_open": 0.01, "qa_min": qa_min, "qa_max": -0.1},
            "policies": {"learned": {"collisions_per_1000": hits, "near_red_fraction": 0.2,
                                     "distinct_objects": 2.0},
                         "random": {"collisions_per_1000": 10.0, "near_red_fraction": 0.05,
                                    "distinct_objects": 1.0}}}


def test_rl_rows_are_not_comparable_without_a_chapter_mode() -> None:
    part = _rl_part(-9.0, 0.0)
    rows = rl_rows({"e1": part, "e2": part})
    assert {r["id"] for r in rows} == {"rl.fig3_turn", "rl.fig3_forward", "rl.fig4_qa",
                                       "rl.e1", "rl.e2"}
    assert all(r["verdict"] == "not comparable" and r["ours_chapter_mode"] is None
               for r in rows)


def test_rl_rows_judge_the_chapter_mode() -> None:
    default = _rl_part(-9.0, 0.0)
    good = {r["id"]: r for r in rl_rows({"e1": default, "e2": default},
                                        {"e1": _rl_part(-0.6, 1.0), "e2": _rl_part(-0.6, 1.0)})}
    assert all(r["verdict"] == "match" for r in good.values())
    assert good["rl.fig4_qa"]["ours_chapter_mode"] == "-0.60 to -0.10"
    assert good["rl.fig4_qa"]["ours_default"] == "-9.00 to -0.10"
    # the default's Q_A scale and a chapter mode that collides like random are worse
    bad = {r["id"]: r for r in rl_rows({"e1": default, "e2": default},
                                       {"e1": _rl_part(-9.0, 8.0), "e2": _rl_part(-9.0, 2.0)})}
    assert bad["rl.fig4_qa"]["verdict"] == "worse"
    assert bad["rl.e1"]["verdict"] == "worse"  # 8 > half of random's 10
    assert bad["rl.e2"]["verdict"] == "match"
    assert "chapter mode random" in bad["rl.e1"]["notes"]
