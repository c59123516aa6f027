"""The directed policy: it heads for the least tried situations through the empirical graph,
gives up targets it cannot reach, and covers a known machine faster than `balanced`."""

import asyncio

import numpy as np
import pytest

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.policies import (
    BalancedPolicy,
    DirectedPolicy,
    Situation,
    SituationGraph,
    make_policy,
    nearest,
    situation_graph,
)
from controller.efsm.explore.synthetic import GraphAgent
from controller.efsm.truth.graph import chapter_graph

SCHEME = SymbolScheme()
RED_O, GREEN_R, BLUE_R = (0.5, 0.0, 0.0, 0.3), (0.0, 1.0, 0.0, 0.2), (0.0, 0.0, 1.0, 0.4)


def test_nearest_takes_the_first_step_of_the_shortest_path() -> None:
    # here -0-> A -0-> T ; here -1-> B -0-> C -1-> T : decision 0 is nearer
    succ = {(("h",), 0): {("A",)}, (("A",), 0): {("T",)}, (("h",), 1): {("B",)},
            (("B",), 0): {("C",)}, (("C",), 1): {("T",)}}
    g = SituationGraph(tried={}, succ=succ, here=("h",))
    assert nearest(g, frozenset({("T",)})) == [0]
    assert nearest(g, frozenset({("C",)})) == [1]
    assert nearest(g, frozenset({("A",), ("C",)})) == [0]  # depth 1 beats depth 2
    assert nearest(g, frozenset({("nowhere",)})) == []


def _situation(hist: list[tuple[tuple[float, ...], int]], here: tuple[float, ...]
               ) -> Situation:
    return Situation(np.array([[*s, a] for s, a in hist]), np.array(here))


def test_directed_heads_for_the_least_tried_situation() -> None:
    """One symbol of memory. Green reached (here) has had 0 and 1 twice each, red observed 0
    three times and 1 twice, blue reached each once: blue is the target, and only green -1->
    red observed -1-> blue reaches it in two decisions (green -0-> has led back to green)."""
    ro, g, b = RED_O, GREEN_R, BLUE_R
    hist = [(ro, 1), (b, 0), (ro, 0), (g, 0), (g, 1), (ro, 1), (b, 1), (ro, 0), (g, 1),
            (ro, 0), (g, 0)]
    here = _situation(hist, g)
    graph = situation_graph(SCHEME, here, memory=1)
    assert graph.tried == {("Ro",): [3, 2], ("G",): [2, 2], ("B",): [1, 1]}
    assert graph.here == ("G",) and graph.succ[(("G",), 0)] == {("G",)}
    assert DirectedPolicy(np.random.default_rng(0), SCHEME, memory=1).targets(graph) == \
        {("B",)}
    assert {DirectedPolicy(np.random.default_rng(s), SCHEME, memory=1).decide(here)
            for s in range(10)} == {1}
    # `balanced` sees a tie here and lets its coin decide
    assert {BalancedPolicy(np.random.default_rng(s), SCHEME, memory=1).decide(here)
            for s in range(10)} == {0, 1}


def test_directed_gives_up_a_target_it_cannot_reach() -> None:
    policy = DirectedPolicy(np.random.default_rng(0), SCHEME, memory=1, patience=3)
    succ = {(("h",), 0): {("h",)}, (("h",), 1): {("T",)}}
    g = SituationGraph(tried={("h",): [5, 5], ("T",): [1, 0]}, succ=succ, here=("h",))
    targets = policy.targets(g)
    assert targets == {("T",)}
    for _ in range(3):
        policy._chase(targets)
    assert policy.abandoned == set()
    policy._chase(targets)  # the 4th decision toward it: given up
    assert policy.abandoned == {("T",)} and policy.targets(g) == {("h",)}
    g.here = ("T",)  # met again: a target once more
    assert ("T",) in policy.targets(g) and policy.abandoned == set()


def _walk(name: str, seed: int, cap: int = 400) -> tuple[int, list[int]]:
    """BPs a policy takes to try every (state, decision) pair of the chapter machine, and
    its decisions."""
    g = chapter_graph()
    agent = GraphAgent(g, np.random.default_rng(seed), noise_s=0.03, noise_d=0.02)
    policy = make_policy(name, seed, g.scheme)
    rows: list[list[float]] = []
    seen: set[tuple[str, int]] = set()
    decision: int | None = None
    for t in range(cap):
        event = asyncio.run(agent.next_bp(decision))  # the graph agent never awaits
        x = np.array(rows) if rows else np.zeros((0, len(event.s) + 2))
        decision = policy.decide(Situation(x, np.array([*event.s, event.d])))
        seen.add((agent.state or "", decision))
        rows.append([*event.s, event.d, decision])
        if seen >= set(g.transitions):
            return t + 1, [int(r[-1]) for r in rows]
    return cap, [int(r[-1]) for r in rows]


def _bps_to_cover(name: str, seed: int) -> int:
    return _walk(name, seed)[0]


def test_directed_same_seed_same_decisions() -> None:
    assert _walk("directed", 5) == _walk("directed", 5)
    assert _walk("directed", 5)[1] != _walk("directed", 6)[1]


@pytest.mark.parametrize("rival", ["balanced", "random"])
def test_directed_covers_the_chapter_machine_faster(rival: str) -> None:
    seeds = range(12)
    directed = [_bps_to_cover("directed", s) for s in seeds]
    other = [_bps_to_cover(rival, s) for s in seeds]
    assert max(directed) < max(other)
    assert sum(directed) < sum(other)
    assert max(directed) <= 40  # 20 pairs: at worst twice that
