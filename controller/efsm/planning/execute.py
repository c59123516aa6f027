"""Executing a plan with re-planning: decide, drive, observe, plan again.

`replan="every"` (model-predictive): at each BP the planner chooses a program from the current
context; only its first decision is executed. `replan="misprediction"`: the plan is followed
decision by decision while each BP shows the output symbol it predicted; when the observed
symbol differs, the plan is re-made from the new situation (the context with what was really
seen), at most `max_replans` times — long plans (up to 16 decisions) then cost one search
instead of one per BP, and the number of re-plans says how far the world strayed from the
model. Either way the real observation joins the context, and a prediction that was wrong
(another output symbol, or a distance off by more than `d_tolerance`) is recorded as a
misprediction. The run ends when the observed output meets the goal ("goal"), when no program
within the horizon is predicted to reach it ("no plan"), after `budget` decisions ("budget"),
or at a misprediction after `max_replans` re-plans ("replans").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from controller.efsm.data.symbols import GoalPredicate
from controller.efsm.explore.agent import BPEvent, BranchingAgent
from controller.efsm.models.forecaster import FloatArray, Forecaster
from controller.efsm.planning.planner import Plan, plan_pruned

Planner = Callable[[Forecaster, FloatArray, FloatArray, GoalPredicate, int], Plan | None]
Replan = Literal["every", "misprediction"]


@dataclass
class Execution:
    program: list[int]  # the first plan
    predicted: list[dict[str, Any]]  # the first plan's predicted outputs
    executed: list[dict[str, Any]] = field(default_factory=list)
    goal_reached: bool = False
    distance: float = 0.0  # sum of the observed normalised d
    replans: int = 0
    mispredictions: int = 0
    reason: str = ""  # "goal", "no plan", "budget", "replans"
    replanned_at: list[int] = field(default_factory=list)  # decisions executed before each

    def as_dict(self) -> dict[str, Any]:
        return {"program": self.program, "predicted": self.predicted, "executed": self.executed,
                "goal_reached": self.goal_reached, "distance": self.distance,
                "replans": self.replans, "mispredictions": self.mispredictions,
                "reason": self.reason, "replanned_at": self.replanned_at}


def describe(goal: GoalPredicate, y: FloatArray) -> dict[str, Any]:
    n_s = len(goal.scheme.channels)
    return {"symbol": goal.scheme.symbol(y[:n_s]), "s": [round(float(v), 4) for v in y[:n_s]],
            "d": round(float(y[n_s]), 4)}


async def execute(agent: BranchingAgent, model: Forecaster, history: FloatArray,
                  current: BPEvent, goal: GoalPredicate, horizon: int = 5, budget: int = 8,
                  planner: Planner = plan_pruned, d_tolerance: float = 0.1,
                  on_bp: Callable[[BPEvent], None] | None = None, replan: Replan = "every",
                  max_replans: int | None = None) -> Execution:
    """Drive the agent (at BP `current`, its context `history` (t, n_s + 2)) to the goal.
    max_replans: None, no bound (only the budget ends the run)."""
    if budget < 1:
        raise ValueError(f"budget must be at least one decision, got {budget}")
    if replan not in ("every", "misprediction"):
        raise ValueError(f"replan={replan!r}: expected 'every' or 'misprediction'")
    if max_replans is not None and max_replans < 0:
        raise ValueError(f"max_replans must be ≥ 0, got {max_replans}")
    hist = np.asarray(history, dtype=np.float64).reshape(-1, model.n_s + 2)
    cur = np.array([*current.s, current.d])
    first = planner(model, hist, cur, goal, horizon)
    run = Execution(list(first.program) if first else [],
                    [describe(goal, y) for y in first.predicted] if first else [])
    plan, step = first, 0  # step: the next decision of `plan` to execute
    while True:
        if plan is None:
            run.reason = "no plan"
            return run
        a = plan.program[step]
        event = await agent.next_bp(a)
        if on_bp is not None:
            on_bp(event)
        seen = np.array([*event.s, event.d])
        want, got = describe(goal, plan.predicted[step]), describe(goal, seen)
        wrong = want["symbol"] != got["symbol"] or abs(want["d"] - got["d"]) > d_tolerance
        run.mispredictions += int(wrong)
        run.executed.append({"decision": a, **got, "predicted": want, "mispredicted": wrong})
        run.distance += float(event.d)
        hist = np.vstack([hist, [*cur, float(a)]])
        cur = seen
        if bool(goal(seen[None, :])[0]):
            run.goal_reached, run.reason = True, "goal"
            return run
        if len(run.executed) >= budget:
            run.reason = "budget"
            return run
        step += 1
        if replan == "misprediction" and want["symbol"] == got["symbol"] and \
                step < len(plan.program):
            continue
        if max_replans is not None and run.replans >= max_replans:
            run.reason = "replans"
            return run
        plan, step = planner(model, hist, cur, goal, horizon), 0
        run.replans += 1
        run.replanned_at.append(len(run.executed))
