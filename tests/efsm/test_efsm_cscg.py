"""The CSCG baseline: clones tell apart the same output at different places."""

from __future__ import annotations

import numpy as np
import pytest

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.evaluate import horizon_metrics
from controller.efsm.models.cscg import Cscg, CscgConfig
from controller.efsm.models.forecaster import all_programs, rollout_programs
from controller.efsm.models.lookup import LookupTable
from controller.efsm.truth.graph import chapter_graph

SCHEME = SymbolScheme()
Fitted = tuple[Cscg, EfsmDataset, EfsmDataset]


@pytest.fixture(scope="module")
def fitted() -> Fitted:
    g = chapter_graph()
    train = g.walk(200, np.random.default_rng(1), noise_s=0.03, noise_d=0.02)
    test = g.walk(60, np.random.default_rng(2), noise_s=0.03, noise_d=0.02)
    return Cscg(SCHEME, CscgConfig(seed=0)).fit(train), train, test


def test_clones_learn_an_aliased_machine_that_one_symbol_of_context_cannot(
        fitted: Fitted) -> None:
    model, train, test = fitted
    g = chapter_graph()

    def truth(t: int, programs: np.ndarray) -> np.ndarray:
        return np.stack([g.truth(test.points[t].state or "", p) for p in programs])

    starts = list(range(3, len(test)))
    ours = horizon_metrics(model, test, truth, 5, starts, SCHEME)
    lookup = LookupTable(SCHEME, order=1).fit(train)
    theirs = horizon_metrics(lookup, test, truth, 5, starts, SCHEME)
    # Three states emit "blue reached" and two "red reached", "green reached": the symbol
    # alone cannot say where the robot is, the clones (filtered from the history) can.
    assert min(ours[h]["symbol_accuracy"] for h in "12345") >= 0.99
    assert theirs["5"]["symbol_accuracy"] < 0.8
    # d comes from the transitions' own distances (graph d ± 0.02 noise)
    assert max(ours[h]["mse_d"] for h in "12345") < 0.002


def test_the_filter_locates_an_aliased_state_from_its_history(
        fitted: Fitted) -> None:
    model, _, test = fitted
    g = chapter_graph()
    x = test.inputs()
    for t in range(3, len(x)):
        state = test.points[t].state or ""
        pred = rollout_programs(model, x[:t], x[t, :4], all_programs(3))
        true = np.stack([g.truth(state, p) for p in all_programs(3)])
        assert (SCHEME.symbols(pred[..., :3]) == SCHEME.symbols(true[..., :3])).all(), t


def test_same_seed_same_model_and_bad_use_is_refused(
        fitted: Fitted) -> None:
    model, train, _ = fitted
    again = Cscg(SCHEME, CscgConfig(seed=0)).fit(train)
    assert np.array_equal(again.T, model.T) and np.array_equal(again.D, model.D)
    other = Cscg(SCHEME, CscgConfig(seed=1)).fit(train)
    assert not np.array_equal(other.T, model.T)
    assert np.allclose(model.T.sum(axis=2), 1.0)
    with pytest.raises(ValueError, match="not fitted"):
        Cscg(SCHEME).start(np.zeros((0, 5)), np.zeros(4))
    with pytest.raises(ValueError, match="at least 2 BPs"):
        Cscg(SCHEME).fit(train.with_points(list(train.points[:1])))
    with pytest.raises(ValueError, match="clones_per_symbol"):
        CscgConfig(clones_per_symbol=0)
    with pytest.raises(ValueError, match="decisions must have shape"):
        model.start(np.zeros((0, 5)), np.array([0.5, 0, 0, 0.3])).step(np.array([0, 1]))
