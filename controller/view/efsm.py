"""EFSM hooks for the page: what exploration and planning decide, as it happens.

`ViewedPolicy` wraps an exploration policy: at every branching point it notes the observed
symbol and distance, the decision, and the ensemble's prediction of the next output for each
decision (members' mean), and marks the previous BP's prediction wrong when the observation
disagrees. `viewed_planner` and `bp_hook` do the same for `planning.execute`: the current plan
with its predicted outputs, each re-plan, each BP reached and whether the plan predicted it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.view.hub import Hub
from controller.view.state import EfsmPanel, Json

if TYPE_CHECKING:
    from controller.efsm.data.symbols import GoalPredicate, SymbolScheme
    from controller.efsm.explore.agent import BPEvent
    from controller.efsm.explore.policies import Policy, Situation
    from controller.efsm.planning.execute import Planner

#: as `planning.execute`'s default: a predicted distance off by more is a misprediction
D_TOLERANCE = 0.1


def _output(scheme: SymbolScheme, y: Any) -> Json:
    v = np.asarray(y, dtype=np.float64)
    return {"symbol": scheme.symbol(v[:-1]), "d": round(float(v[-1]), 4)}


def _wrong(predicted: Json | None, seen: Json) -> bool | None:
    if predicted is None:
        return None
    return bool(predicted["symbol"] != seen["symbol"]
                or abs(predicted["d"] - seen["d"]) > D_TOLERANCE)


class ViewedPolicy:
    """`policy`, telling `panel` (and waking `hub`) of every BP and decision."""

    def __init__(self, policy: Policy, scheme: SymbolScheme, panel: EfsmPanel, hub: Hub) -> None:
        self.policy, self.scheme, self.panel, self.hub = policy, scheme, panel, hub
        self.name = policy.name
        self._expected: Json | None = None  # predicted output of the decision just taken

    def decide(self, situation: Situation) -> int:
        decision = self.policy.decide(situation)
        seen = _output(self.scheme, situation.current)
        self.panel.bp("bp", seen["symbol"], seen["d"], decision, self._expected,
                      _wrong(self._expected, seen))
        ahead = self._ahead(situation.members)
        self.panel.predicted = ahead
        self.panel.program = [decision]
        self._expected = ahead[decision] if ahead else None
        self.hub.touch()
        return decision

    def _ahead(self, members: Any) -> list[Json]:
        """Predicted next output after decision 0 and after 1 (members' mean); programs are
        in binary order, so those starting with 1 begin halfway."""
        if members is None:
            return []
        m = np.asarray(members)
        half = m.shape[1] // 2
        return [_output(self.scheme, m[:, a * half, 0, :].mean(axis=0)) for a in (0, 1)]


def viewed_planner(planner: Planner, goal: GoalPredicate, panel: EfsmPanel, hub: Hub
                   ) -> Planner:
    """`planner`, telling `panel` of every plan it makes (the first, then each re-plan)."""
    from controller.efsm.planning.execute import describe

    def plan(model: Any, history: Any, current: Any, goal_: GoalPredicate, horizon: int
             ) -> Any:
        made = planner(model, history, current, goal_, horizon)
        if made is None:
            panel.plan([], [])
        else:
            panel.plan(list(made.program), [describe(goal, y) for y in made.predicted])
        hub.touch()
        return made

    return plan


def bp_hook(panel: EfsmPanel, hub: Hub, scheme: SymbolScheme) -> Callable[[BPEvent], None]:
    """`execute(on_bp=...)`: each BP reached under the plan, against what the plan predicted."""

    def on_bp(event: BPEvent) -> None:
        expected = panel.predicted[0] if panel.predicted else None
        if panel.program:
            panel.decided(panel.program[0])
        symbol, d = scheme.symbol(event.s), round(float(event.d), 4)
        panel.bp(event.kind, symbol, d, None, expected,
                 _wrong(expected, {"symbol": symbol, "d": d}))
        hub.touch()

    return on_bp
