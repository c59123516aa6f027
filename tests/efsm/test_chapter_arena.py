"""The `chapter` arena, laid out after the chapter's Figs. 10–13: from the start the robot
follows the wall and observes red first, and 1-1-1 (approach red, find another: blue, find
another: green) is the least-distance program to "green reached" on its true EFSM graph."""

import asyncio
import math

import pytest

from controller.efsm.truth.graph import EfsmGraph
from controller.experiments.efsm import landmarks, sim_truth
from sim_backend.arena import SHIPPED_ARENAS, load_arena


def test_chapter_arena_validates_with_the_three_landmarks() -> None:
    assert "chapter" in SHIPPED_ARENAS
    arena = load_arena("chapter")
    assert sorted(landmarks(arena)) == [(1, "red"), (2, "green"), (3, "blue")]
    # the start faces along the south wall with the wall on the right: right-wall following
    assert arena.start.y < 150 and math.cos(math.radians(arena.start.theta_deg)) > 0.9


async def _graph() -> tuple[EfsmGraph, str, list[str]]:
    truth = sim_truth("chapter", 0)
    async with truth.agent:
        first = await truth.agent.next_bp(None)
        start = truth.label(first)[0]
        await truth.explore_from_here(max_states=40)
        # what 1-1-1 meets, executed for real from the start
        met = [truth.graph().symbol(s) for s in (await truth.rollout([1, 1, 1]))[1]]
    return truth.graph(), start, met


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_true_graph_has_1_1_1_optimal_to_green_from_the_start() -> None:
    graph, start, met = asyncio.run(_graph())
    assert graph.symbol(start) == "Ro"  # red observed first
    assert met == ["R", "B", "G"]  # approach red, find another: blue, find another: green
    best = graph.shortest(start, lambda s: graph.symbol(s) == "G")
    assert best is not None and best[1] == [1, 1, 1]
    # strictly best: every other program that reaches green costs more
    others = []
    for a in (0, 1):
        tr = graph.transitions[(start, a)]
        rest = graph.shortest(tr.target, lambda s: graph.symbol(s) == "G")
        if rest is not None and a == 0:
            others.append(tr.d + rest[0])
    assert all(o > best[0] + 0.05 for o in others)
