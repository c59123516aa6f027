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
from controller.efsm.truth.graph import EfsmGraph, GraphRollout, Transition, chapter_graph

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


# Two red places A1 and A2 that only their context tells apart: from A1 decision 0 leads to
# green, from A2 to blue; decision 1 swaps A1 and A2; green leads back to A1, blue to A2.
ALIASED = EfsmGraph(
    outputs={"A1": (0.5, 0.0, 0.0), "A2": (0.5, 0.0, 0.0), "G": (0.0, 0.5, 0.0),
             "B": (0.0, 0.0, 0.5)},
    transitions={("A1", 0): Transition("G", 0.2), ("A1", 1): Transition("A2", 0.3),
                 ("A2", 0): Transition("B", 0.2), ("A2", 1): Transition("A1", 0.3),
                 ("G", 0): Transition("A1", 0.2), ("G", 1): Transition("A1", 0.2),
                 ("B", 0): Transition("A2", 0.2), ("B", 1): Transition("A2", 0.2)},
    start="A1")


def aliased_run(states: list[str], decisions: list[int]) -> EfsmDataset:
    return EfsmDataset(meta=DatasetMeta(source="synthetic:test"), points=tuple(
        BranchingPoint(s=ALIASED.outputs[q], d=0.0 if i == 0 else 0.2, a=a, state=q)
        for i, (q, a) in enumerate(zip(states, decisions, strict=True))))


class AliasedModel:
    """Predicts from A1 whatever it is given (the history ceiling does not depend on it)."""

    n_s = 3

    def start(self, history: FloatArray, current: FloatArray) -> GraphRollout:
        return GraphRollout(ALIASED, ["A1"])


def test_the_history_ceiling_is_what_the_symbols_so_far_tell_about_the_state() -> None:
    out = outcome_counts(ALIASED, [])
    # BP 0 alone is "red": A1 or A2. A guess of the next symbol after decision 0 (green or
    # blue) is right from one of them only, whichever it is, so over both starts exactly half.
    alone = [world_scores(AliasedModel(), ALIASED, aliased_run([q], [0]), [0], 1, SCHEME,
                          out).history_hits[:, 0] for q in ("A1", "A2")]
    assert alone[0][0] + alone[1][0] == 1.0  # program 0: one of the two starts is right
    assert alone[0][1] == alone[1][1] == 1.0  # program 1: red either way
    # Green, then decision 1 → A1: the history names the place, and the ceiling is perfect.
    told = aliased_run(["G", "A1"], [1, 0])
    w = world_scores(AliasedModel(), ALIASED, told, [1], 3, SCHEME, out)
    assert (w.history_hits == 1.0).all() and (w.ceiling_hits == 1.0).all()
    # Blue, then → A2: the model (which assumes A1) is wrong where the history is not.
    w2 = world_scores(AliasedModel(), ALIASED, aliased_run(["B", "A2"], [0, 0]), [1], 1,
                      SCHEME, out)
    assert w2.history_hits[:, 0].tolist() == [1.0, 1.0]
    assert w2.expected_hits[0, 0] == 0.0  # the model says green, the world blue
    assert "history's symbols: 1.00" in world_lines(w2.block())[1]


def test_the_history_ceiling_never_exceeds_the_state_knowing_one() -> None:
    out = outcome_counts(G, [(TRAIN, by_name(G))])
    test = run(["O1w", "O2e", "O1w", "O3n"])
    w = world_scores(GraphModel("O1w"), G, test, [0, 2], 3, SCHEME, out)
    assert (w.history_hits <= w.ceiling_hits + 1e-12).all()
    assert w.history_hits.mean() > 0.0
