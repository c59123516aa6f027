"""Horizons to 16: batched closed-loop prediction, graph truth, row sampling and intervals.

The references here are the slow, obvious computations (one program at a time, one symbol at
a time, `EfsmGraph.truth`, brute-force rollouts): the fast paths must agree with them.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.evaluate import one_thread
from controller.efsm.evaluation.heldout import graph_truth, known_starts
from controller.efsm.evaluation.report import evaluation_report
from controller.efsm.evaluation.sampling import (
    DEFAULT_MAX_ROWS,
    bootstrap_starts,
    choose_rows,
    wilson,
)
from controller.efsm.models.cscg import Cscg, CscgConfig
from controller.efsm.models.forecaster import Forecaster, all_programs, rollout_programs
from controller.efsm.models.lookup import LookupTable
from controller.efsm.models.train import TrainConfig, make_model, train
from controller.efsm.truth.graph import EfsmGraph, chapter_graph

SCHEME = SymbolScheme()
G = chapter_graph()


def test_vectorised_symbols_name_every_row_as_symbol_does() -> None:
    rng = np.random.default_rng(0)
    rows = [rng.random((4000, 3)),
            rng.choice([0.0, 0.3, 0.5, 0.7, 0.8, 1.0, 1.2], size=(2000, 3)),  # ties, edges
            np.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.3, 0.0, 0.0],
                      [np.nan, 1.0, 0.0], [0.8, 0.61, 0.0], [0.8, 0.59, 0.0]])]
    for arr in rows:
        fast = SCHEME.symbols(arr)
        assert fast.shape == (len(arr),)
        assert list(fast) == [SCHEME.symbol(r) for r in arr]
    cube = rng.random((5, 7, 3))
    assert SCHEME.symbols(cube).shape == (5, 7)
    one = SymbolScheme(channels=("red",))
    assert list(one.symbols(np.array([[1.0], [0.5], [0.2]]))) == ["R", "Ro", "E"]


def _models() -> list[Forecaster]:
    data = G.walk(120, np.random.default_rng(1), noise_s=0.03, noise_d=0.02)
    return [make_model("elman", 3, 8, seed=3), make_model("gru", 3, 4, seed=3),
            LookupTable(SCHEME, 2).fit(data),
            Cscg(SCHEME, CscgConfig(em_iterations=20, restarts=1)).fit(data)]


def test_all_programs_in_one_batch_equal_each_program_alone() -> None:
    hist = G.walk(12, np.random.default_rng(5)).inputs()
    programs = all_programs(7)
    for model in _models():
        batched = rollout_programs(model, hist[:-1], hist[-1, :4], programs)
        for i in range(0, len(programs), 9):
            alone = model.start(hist[:-1], hist[-1, :4])
            steps = [alone.step(np.array([a]))[0] for a in programs[i]]
            np.testing.assert_allclose(batched[i], np.array(steps), rtol=0, atol=1e-12)


def test_sixteen_decisions_are_one_batch_of_65536_programs() -> None:
    hist = G.walk(12, np.random.default_rng(5)).inputs()
    net = make_model("elman", 3, 8, seed=3)
    programs = all_programs(16)
    out = rollout_programs(net, hist[:-1], hist[-1, :4], programs)
    assert out.shape == (65536, 16, 4)
    for i in (0, 12345, 65535):
        alone = net.start(hist[:-1], hist[-1, :4])
        steps = [alone.step(np.array([a]))[0] for a in programs[i]]
        np.testing.assert_allclose(out[i], np.array(steps), rtol=0, atol=1e-12)


def test_graph_truth_is_the_graph_rollout_of_every_program() -> None:
    data = G.walk(20, np.random.default_rng(2))
    truth = graph_truth(G, data)
    programs = all_programs(8)
    for t in (0, 7, 19):
        ref = np.stack([G.truth(data.points[t].state or "", p) for p in programs])
        assert np.array_equal(truth(t, programs), ref)


def _holed() -> EfsmGraph:
    """The chapter graph without R3w's decision 1: programs through it cannot be rolled out."""
    arcs = {k: v for k, v in G.transitions.items() if k != ("R3w", 1)}
    return EfsmGraph(dict(G.outputs), arcs, G.start)


def test_known_starts_are_those_every_program_rolls_out_from() -> None:
    holed = _holed()
    data = G.walk(40, np.random.default_rng(4))
    with pytest.raises(KeyError):
        graph_truth(holed, data)(0, np.array([[1, 1, 1, 1, 1, 1]] * 3))
    for horizon in (1, 2, 3, 4, 6):
        brute = []
        for t in range(3, len(data)):
            try:
                for p in all_programs(horizon):
                    holed.rollout(data.points[t].state or "", p)
            except KeyError:
                continue
            brute.append(t)
        assert known_starts(holed, data, horizon, 3) == brute
    assert known_starts(holed, data, 6, 3) != list(range(3, len(data)))  # the hole matters


def test_rows_are_exhaustive_within_the_budget_and_drawn_beyond_it() -> None:
    starts = list(range(3, 60))
    five = choose_rows(starts, 5)
    assert five.exhaustive and np.array_equal(five.programs, all_programs(5))
    ten = choose_rows(starts, 10, seed=7)
    per_start = DEFAULT_MAX_ROWS // len(starts)
    assert not ten.exhaustive and ten.starts == starts and len(ten.programs) == per_start
    codes = ten.programs @ (1 << np.arange(9, -1, -1))
    assert len(set(codes.tolist())) == per_start and list(codes) == sorted(codes)
    assert np.array_equal(choose_rows(starts, 10, seed=7).programs, ten.programs)
    assert not np.array_equal(choose_rows(starts, 10, seed=8).programs, ten.programs)
    many = choose_rows(list(range(1000)), 16, max_rows=6400, seed=1)  # 64 programs each
    assert len(many.programs) == 64 and len(many.starts) == 100
    assert many.block() == {"programs": 64, "of_programs": 65536, "starts": 100,
                            "of_starts": 1000, "exhaustive": False, "seed": 1}


def test_wilson_matches_newcombe_1998() -> None:
    # Newcombe, Statistics in Medicine 17 (1998) 857–872, Table I, method 3 (score)
    assert wilson(81, 263) == pytest.approx((0.2553, 0.3662), abs=1e-4)
    assert wilson(15, 148) == pytest.approx((0.0624, 0.1605), abs=1e-4)
    lo, hi = wilson(0, 10)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.2775, abs=1e-4)


def test_bootstrap_over_starts_sees_what_independent_rows_do_not() -> None:
    # 20 starts of 50 programs: half the starts always right, half always wrong
    hits = np.repeat(np.arange(20) % 2 == 0, 50)[:, None]
    lo, hi = bootstrap_starts(hits, 20, seed=0)[0]
    w_lo, w_hi = wilson(float(hits.sum()), len(hits))
    assert lo < 0.5 < hi and hi - lo > 2 * (w_hi - w_lo)  # 20 clusters, not 1000 trials
    assert np.array_equal(bootstrap_starts(np.ones((100, 3), bool), 10), np.ones((3, 2)))
    with pytest.raises(ValueError, match="do not split"):
        bootstrap_starts(hits, 7)


def _reference(model: Forecaster, test_data, starts, horizon):  # type: ignore[no-untyped-def]
    """The evaluation as it was: one program at a time, `EfsmGraph.truth`, `symbol` per row."""
    x = test_data.inputs()
    sq_s, sq_d, hit = [], [], []
    for t in starts:
        start = model.start(x[:t], x[t, :4])
        for p in all_programs(horizon):
            roll = start.select(np.zeros(1, dtype=np.int64))  # a fresh copy of one row
            pred = np.array([roll.step(np.array([a]))[0] for a in p])
            true = G.truth(test_data.points[t].state or "", p)
            err = (pred - true) ** 2
            sq_s.append(err[:, :3].mean(axis=1))
            sq_d.append(err[:, 3])
            hit.append([SCHEME.symbol(a[:3]) == SCHEME.symbol(b[:3])
                        for a, b in zip(pred, true, strict=True)])
    return np.array(sq_s), np.array(sq_d), np.array(hit)


@pytest.mark.slow
def test_horizon_five_is_exhaustive_and_unchanged_and_ten_is_sampled_with_intervals() -> None:
    train_data = G.walk(87, np.random.default_rng(1), noise_s=0.03, noise_d=0.02)
    test_data = G.walk(40, np.random.default_rng(2), noise_s=0.03, noise_d=0.02)
    model = make_model("elman", 3, 8, seed=0)
    train(model, train_data, TrainConfig(iterations=300, members=1, keep=1))
    truth = graph_truth(G, test_data)
    five = evaluation_report(model, train_data, test_data, truth, horizon=5,
                             gru_iterations=5, graph=G)
    assert five["programs"] == 32 and five["starts"] == 37 and five["sampled"]["exhaustive"]
    with one_thread():
        sq_s, sq_d, hit = _reference(model, test_data, range(3, 40), 5)
    for j, h in enumerate("12345"):
        m = five["horizons"][h]
        assert m["symbol_accuracy"] == pytest.approx(hit[:, j].mean(), abs=1e-12)
        assert m["mse_s"] == pytest.approx(sq_s[:, j].mean(), abs=1e-12)
        assert m["mse_d"] == pytest.approx(sq_d[:, j].mean(), abs=1e-12)
        lo, hi = m["symbol_accuracy_95"]
        assert lo <= m["symbol_accuracy"] <= hi

    ten = evaluation_report(model, train_data, test_data, truth, horizon=10,
                            gru_iterations=5, graph=G, max_rows=4096, sample_seed=3)
    assert list(ten["horizons"]) == [str(h) for h in range(1, 11)]
    assert ten["sampled"] == {"programs": 110, "of_programs": 1024, "starts": 37,
                              "of_starts": 37, "exhaustive": False, "seed": 3}
    assert list(ten["baselines"]) == ["lookup", "gru", "cscg"]
    for block in (ten, *ten["baselines"].values()):
        assert list(block["horizons"]) == [str(h) for h in range(1, 11)]
    # the first five steps of the sampled programs: the exhaustive numbers within the interval
    for h in "12345":
        lo, hi = ten["horizons"][h]["symbol_accuracy_95"]
        assert lo <= five["horizons"][h]["symbol_accuracy"] <= hi
    assert set(ten["coverage"]["ceiling"]) == set(ten["world"]["ceiling"]) == \
        {str(h) for h in range(1, 11)}
