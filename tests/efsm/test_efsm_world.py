"""The world's share of the error: scoring against the outcome distributions the runs saw.

On the chapter graph (controller/efsm/truth/graph.py; symbols O1w Ro, O3n Bo, O2e Go, R1w R),
a hand-made run takes (O1w, 0) four times: three times it ends at O2e, once at O3n (the
graph's own outcome). Expected values are worked out by hand below.
"""

import numpy as np

from controller.efsm.data.dataset import BranchingPoint, DatasetMeta, EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import by_name
from controller.efsm.evaluation.world import outcome_counts, world_lines, world_scores
from controller.efsm.models.forecaster import FloatArray
from controller.efsm.truth.graph import GraphRollout, chapter_graph

G = chapter_graph()
SCHEME = SymbolScheme()


def run(states: list[str], d: float = 0.5) -> EfsmDataset:
    """BPs in the given states, decision 0 at each, every BP after the first at distance d."""
    return EfsmDataset(meta=DatasetMeta(source="synthetic:test"), points=tuple(
        BranchingPoint(s=G.outputs[q], d=0.0 if i == 0 else d, a=0, state=q)
        for i, q in enumerate(states)))


TRAIN = run(["O1w", "O2e", "O1w", "O2e", "O1w", "O2e", "O1w", "O3n"])


class GraphModel:
    """Predicts the graph's one outcome of every pair (what the deterministic truth says)."""

    n_s = 3

    def __init__(self, state: str) -> None:
        self.state = state

    def start(self, history: FloatArray, current: FloatArray) -> GraphRollout:
        return GraphRollout(G, [self.state])


def test_outcomes_are_counted_per_pair_and_untaken_pairs_get_the_graph_s() -> None:
    out = outcome_counts(G, [(TRAIN, by_name(G))])
    assert out[("O1w", 0)] == {"O2e": [3.0, 1.5], "O3n": [1.0, 0.5]}  # count, summed d
    assert out[("O2e", 0)] == {"O1w": [3.0, 1.5]}
    assert out[("R1w", 1)] == {"R3r": [1.0, G.transitions[("R1w", 1)].d]}
    assert set(out) == set(G.transitions)


def test_expected_accuracy_and_ceiling_under_a_stochastic_pair() -> None:
    test = run(["O1w"])
    out = outcome_counts(G, [(TRAIN, by_name(G))])
    w = world_scores(GraphModel("O1w"), G, test, [0], 2, SCHEME, out)
    # rows: programs 00 01 10 11 from O1w. Step 1 after 0: O2e (Go) 3/4, O3n (Bo) 1/4; the
    # graph model says O3n. After 1: R1w, certain.
    assert w.expected_hits[:, 0].tolist() == [0.25, 0.25, 1.0, 1.0]
    assert w.ceiling_hits[:, 0].tolist() == [0.75, 0.75, 1.0, 1.0]
    # 00, step 2: O2e→O1w (Ro) 3/4, O3n→O2e (Go) 1/4; the model says O2e: right 1/4 of times.
    # 01, step 2: O2e→R2e (G) 3/4, O3n→R3n (B) 1/4; the model says R3n.
    assert w.expected_hits[:2, 1].tolist() == [0.25, 0.25]
    assert w.ceiling_hits[:2, 1].tolist() == [0.75, 0.75]
    pred = np.array([*G.outputs["O3n"], 0.3])
    sq = 0.75 * np.mean((pred - [*G.outputs["O2e"], 0.5]) ** 2) + \
        0.25 * np.mean((pred - [*G.outputs["O3n"], 0.5]) ** 2)
    assert np.isclose(w.expected_sq[0, 0], sq)
    block = w.block()
    assert block["stochastic_pairs"] == [["O1w", 0, {"O2e": 3, "O3n": 1}]]
    assert block["ceiling"]["1"] == 0.875 and block["expected"]["1"]["symbol_accuracy"] == 0.625
    lines = world_lines(block)
    assert "O1w-0 (3/1)" in lines[0] and "0.62" in lines[1] and "0.88" in lines[1]


def test_a_deterministic_world_has_no_stochastic_pair_and_a_perfect_ceiling() -> None:
    walk = run(["O1w", "O3n", "O2e", "O1w", "O3n", "O2e"])  # the graph's own outcomes
    out = outcome_counts(G, [(walk, by_name(G))])
    w = world_scores(GraphModel("O1w"), G, run(["O1w"]), [0], 3, SCHEME, out)
    assert w.block()["stochastic_pairs"] == []
    assert (w.ceiling_hits == 1.0).all() and (w.expected_hits == 1.0).all()
    assert world_lines(w.block())[0].endswith("none")
