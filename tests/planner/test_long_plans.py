"""Plans of up to 16 decisions, and re-planning only where the world contradicts the model.

The world is a hand-made corridor whose optimum is worked out by hand: states C0..C7, decision
0 steps one state on (d 0.1), decision 1 two states on (d 0.25, dearer than two single steps),
and from C3 decision 1 is a trap straight to the goal at d 0.5. A program with k double steps
reaching C7 from C0 costs 0.7 + 0.05 k, the trap 0.3 + 0.5 = 0.8; so the optimum is seven
single steps (0.7), and at horizon 6 (too short for it) one double step as late as possible.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.agent import BranchingAgent
from controller.efsm.planning.execute import execute
from controller.efsm.planning.planner import plan_exhaustive, plan_pruned
from controller.efsm.truth.graph import EfsmGraph, GraphForecaster, GraphRollout, Transition
from controller.experiments.errors import InputError
from controller.experiments.plan import plan
from tests.planner.test_execute import GraphAgent

SCHEME = SymbolScheme()
RED_O, GREEN_R, BLUE_O = (0.5, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.5)
NO_CONTEXT = np.zeros((0, 5))


def corridor(n: int = 8, detour: bool = False, trap: bool = True) -> EfsmGraph:
    """C0..C{n-1}, the last "green reached"; with `detour`, C3 --0--> X (blue observed, d 0.2)
    and X --0--> C5 (d 0.2): the world the model below does not know."""
    outputs: dict[str, tuple[float, ...]] = {f"C{i}": RED_O for i in range(n - 1)}
    outputs |= {f"C{n - 1}": GREEN_R, "X": BLUE_O}
    arcs = {}
    for i in range(n):
        arcs[(f"C{i}", 0)] = Transition(f"C{(i + 1) % n}", 0.1)
        arcs[(f"C{i}", 1)] = Transition(f"C{(i + 2) % n}", 0.25)
    if trap:
        arcs[("C3", 1)] = Transition(f"C{n - 1}", 0.5)
    arcs[("X", 0)] = arcs[("X", 1)] = Transition("C5", 0.2)
    if detour:
        arcs[("C3", 0)] = Transition("X", 0.2)
    return EfsmGraph(outputs, arcs, "C0", SCHEME)


def test_the_least_distance_program_of_seven_decisions_is_found() -> None:
    g = corridor()
    goal = SCHEME.goal("G")
    # (the exhaustive search at 8, not 16: the graph oracle steps its rows in Python)
    for planner, horizon in ((plan_pruned, 16), (plan_exhaustive, 8)):
        plan = planner(GraphForecaster(g, "C0"), NO_CONTEXT, np.array([*RED_O, 0.0]), goal,
                       horizon)
        assert plan is not None
        assert plan.program == (0,) * 7 and plan.cost == pytest.approx(0.7)
    six = plan_pruned(GraphForecaster(g, "C0"), NO_CONTEXT, np.array([*RED_O, 0.0]), goal, 6)
    assert six is not None and six.program == (0, 0, 0, 0, 0, 1)
    assert six.cost == pytest.approx(0.75)
    best = g.shortest("C0", lambda s: g.symbol(s) == "G")  # Dijkstra agrees
    assert best is not None and best[0] == pytest.approx(0.7) and len(best[1]) == 7


def test_pruning_keeps_a_horizon_16_search_far_below_2_to_the_16() -> None:
    g = corridor(16, trap=False)  # the goal fifteen single steps away, 1.5 + 0.05 k
    plan = plan_pruned(GraphForecaster(g, "C0"), NO_CONTEXT, np.array([*RED_O, 0.0]),
                       SCHEME.goal("G"), 16)
    assert plan is not None and plan.program == (0,) * 15
    assert plan.cost == pytest.approx(1.5)
    assert plan.expanded < 2**17 // 4


class CorridorModel:
    """Believes the corridor without the detour; knows where it is by replaying the history
    on the world it believes (what a learned model's context does, right or wrong)."""

    n_s = 3

    def __init__(self, world: EfsmGraph) -> None:
        self.believed, self.world = corridor(), world

    def start(self, history: np.ndarray, current: np.ndarray) -> GraphRollout:
        state = "C0"
        for row in history:
            state = self.world.transitions[(state, int(row[-1]))].target
        if state == "X":  # what it sees tells it nothing it knows: take the nearest place
            state = "C4"
        return GraphRollout(self.believed, [state])


async def run_detour(**replanning: Any) -> tuple[Any, GraphAgent]:
    """The corridor with the detour the model does not know, executed from C0."""
    world = corridor(detour=True)
    agent = GraphAgent(world)
    run = await execute(cast(BranchingAgent, agent), CorridorModel(world), NO_CONTEXT,
                        agent.event(0.0), SCHEME.goal("G"), horizon=16, budget=20,
                        **replanning)
    return run, agent


async def test_a_misprediction_triggers_one_replan_and_the_goal_is_still_reached() -> None:
    run, agent = await run_detour(replan="misprediction", max_replans=3)
    assert run.program == [0] * 7  # the believed optimum
    # C0..C3 as predicted, then X (blue observed) where C4 (red observed) was predicted
    assert [e["mispredicted"] for e in run.executed[:4]] == [False, False, False, True]
    assert run.executed[3]["symbol"] == "Bo" and run.executed[3]["predicted"]["symbol"] == "Ro"
    assert run.replans == 1 and run.replanned_at == [4]
    # re-planned from X (believed C4): C4→C5→C6→C7 predicted; really X→C5→C6→C7, the first
    # step of it at d 0.2 where 0.1 was predicted (same symbol: no further re-plan)
    assert [e["decision"] for e in run.executed] == [0, 0, 0, 0, 0, 0, 0]
    assert run.goal_reached and run.reason == "goal" and agent.state == "C7"
    assert run.distance == pytest.approx(0.3 + 0.2 + 0.2 + 0.1 + 0.1)


async def test_replans_are_bounded_and_every_bp_replanning_is_unchanged() -> None:
    run, _ = await run_detour(replan="misprediction", max_replans=0)
    assert not run.goal_reached and run.reason == "replans" and len(run.executed) == 4
    every, _ = await run_detour()
    assert every.goal_reached and every.replans == len(every.executed) - 1 == 6
    with pytest.raises(ValueError, match="replan"):
        await run_detour(replan="sometimes")


async def test_plan_refuses_an_unknown_replan_mode_before_driving(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--replan 'sometimes'"):
        await plan(tmp_path / "absent.pt", sim="efsm", run=True, replan="sometimes")
