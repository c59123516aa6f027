"""The learner on a known machine: the chapter's quality targets, and planning with it."""

import numpy as np
import pytest

from controller.efsm.data.preprocess import drop_reobservations
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.report import evaluation_report
from controller.efsm.models.train import TrainConfig, make_model, train
from controller.efsm.planning.planner import plan_exhaustive, plan_pruned
from controller.efsm.truth.graph import chapter_graph


@pytest.mark.slow
def test_elman_learns_the_chapter_machine_and_plans() -> None:
    g = chapter_graph()
    train_data = g.walk(87, np.random.default_rng(1), noise_s=0.03, noise_d=0.02)
    test_data = g.walk(40, np.random.default_rng(2), noise_s=0.03, noise_d=0.02)
    assert drop_reobservations(train_data)[1].dropped == ()  # nothing spurious to drop here

    def truth(t: int, programs: np.ndarray) -> np.ndarray:
        return np.stack([g.truth(test_data.points[t].state or "", p) for p in programs])

    model = make_model("elman", 3, 8, seed=0)
    fit = train(model, train_data, TrainConfig(iterations=3000))
    report = evaluation_report(model, train_data, test_data, truth, horizon=5,
                               gru_iterations=300, graph=g)
    cov = report["coverage"]
    assert cov["pairs_total"] == len(g.transitions) == 20
    assert cov["pairs_seen"] == len({(p.state, p.a) for p in train_data.points[:-1]})
    assert fit.mse <= 0.02 and report["train_mse"] == fit.mse  # chapter: 0.01–0.02
    for h in "12345":
        assert report["horizons"][h]["mse"] <= 0.25  # chapter: test MSE 0.01–0.25
    for h in "1234":
        assert report["horizons"][h]["symbol_accuracy"] >= 0.9
    # a deterministic machine the lookup table of (2 symbols, decision) captures exactly
    assert report["baselines"]["lookup"]["horizons"]["1"]["symbol_accuracy"] >= 0.95
    cscg = report["baselines"]["cscg"]
    assert cscg["horizons"]["1"]["symbol_accuracy"] >= 0.95 and cscg["train_mse"] < 0.02
    assert report["situatedness"]["resituated_after"] <= 3

    # planning to "green reached" from every test BP with the context of what came before,
    # each plan executed on the true machine (issue 7: success ≥ 95 %, median ratio ≤ 1.1)
    goal = SymbolScheme().goal("G")
    x = test_data.inputs()
    ratios, success = [], []
    for t in range(3, len(test_data)):
        state = test_data.points[t].state or ""
        a = plan_exhaustive(model, x[:t], x[t, :4], goal, 5)
        b = plan_pruned(model, x[:t], x[t, :4], goal, 5)
        assert a is not None and b is not None and a.program == b.program
        path = g.rollout(state, a.program)
        best = g.shortest(state, lambda s: g.symbol(s) == "G")
        assert best is not None
        success.append(g.symbol(path[-1][0]) == "G")
        ratios.append(sum(d for _, d in path) / best[0])
    assert np.mean(success) >= 0.95
    assert np.median(ratios) <= 1.1
