"""The held-out evaluation on the efsm arena reports coverage against the simulator's truth.

The steps of `sim_evaluation` (what `khepera efsm evaluate --arena efsm --json` prints) up to
its report, without the robustness runs, on short runs and with few GRU iterations.
"""

import json

import numpy as np
import pytest

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import by_place
from controller.efsm.evaluation.heldout import complete_graph, graph_truth, held_out_run
from controller.efsm.evaluation.report import evaluation_report
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.efsm.models.train import TrainConfig, make_model, train
from controller.experiments.efsm import sim_truth


@pytest.mark.slow
@pytest.mark.timeout(900)  # minutes on a loaded 2-core machine
async def test_held_out_report_has_the_coverage_block() -> None:
    truth = sim_truth("efsm", seed=5)
    async with truth.agent:
        train_data = await explore(truth.agent, 12, random_decider(np.random.default_rng(5)),
                                   dataset_meta(truth.agent, "sim:efsm", 5),
                                   labeller=truth.label)
    model = make_model("elman", train_data.n_s, 8, seed=0)
    train(model, train_data, TrainConfig(iterations=100, members=1, keep=1))
    held_truth = sim_truth("efsm", seed=6)
    async with held_truth.agent:
        held = await held_out_run(held_truth, 8, 6, "sim:efsm")
        graph = await complete_graph(held)
    report = evaluation_report(model, train_data, held.data, graph_truth(graph, held.data),
                               horizon=3, gru_iterations=20, graph=graph,
                               locate=by_place(held_truth.namer,
                                               SymbolScheme.from_meta(train_data.meta)))
    cov = json.loads(json.dumps(report))["coverage"]
    assert set(cov) == {"pairs_seen", "pairs_total", "covered_fraction", "ceiling", "covered",
                        "uncovered"}
    # 12 BPs: at most 11 pairs with an outcome; placed by pose, some of them are found
    assert 0 < cov["pairs_seen"] <= 11
    assert cov["pairs_seen"] <= cov["pairs_total"] == len(graph.transitions)
    assert 0.0 <= cov["covered_fraction"] <= 1.0
    assert set(cov["ceiling"]) == set(cov["covered"]) == set(cov["uncovered"]) == {"1", "2", "3"}
    for h in ("1", "2", "3"):
        assert 0.0 <= cov["ceiling"][h] <= 1.0
        for part in ("covered", "uncovered"):
            m = cov[part][h]
            assert set(m) == {"mse", "symbol_accuracy"}
            assert m["mse"] is None or m["mse"] >= 0.0
            assert m["symbol_accuracy"] is None or 0.0 <= m["symbol_accuracy"] <= 1.0
    world = json.loads(json.dumps(report))["world"]
    assert set(world) == {"stochastic_pairs", "ceiling", "history_ceiling", "expected"}
    assert set(world["ceiling"]) == set(world["expected"]) == {"1", "2", "3"}
    for h in ("1", "2", "3"):
        assert 0.0 <= world["expected"][h]["symbol_accuracy"] <= 1.0
        assert 0.0 < world["ceiling"][h] <= 1.0
    for q, a, counts in world["stochastic_pairs"]:
        assert (q, a) in graph.transitions and len(counts) > 1
