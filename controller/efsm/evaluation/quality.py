"""Planning quality against the truth: executed plans from many start BPs to every goal.

For each start BP of a held-out run (its saved simulator state and its context) and each goal
symbol, the plan is executed with re-planning; success = goal observed within the budget, and
the executed distance is compared with the optimal one, Dijkstra over the true graph.
"""

from __future__ import annotations

from collections.abc import Sequence
from statistics import median
from typing import Any

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import Forecaster
from controller.efsm.planning.execute import execute
from controller.efsm.truth.graph import EfsmGraph
from controller.efsm.truth.sim import Saved, SimGroundTruth


def goal_symbols(graph: EfsmGraph) -> list[str]:
    """The symbols a plan can aim at: every "reached" output of the true graph."""
    return sorted({graph.symbol(s) for s in graph.outputs
                   if not graph.symbol(s).endswith("o") and graph.symbol(s) != "E"})


def optimal(graph: EfsmGraph, state: str, symbol: str) -> tuple[float, list[int]] | None:
    """The least distance to a state of `symbol` on the graph, and its program. The graph
    keeps one sample of each arc's distance, so an execution of this very program may come
    out longer or shorter than its optimum."""
    return graph.shortest(state, lambda s: graph.symbol(s) == symbol)


async def planning_quality(truth: SimGroundTruth, model: Forecaster, data: EfsmDataset,
                           saved: Sequence[Saved], starts: Sequence[int], goals: Sequence[str],
                           horizon: int = 5, budget: int = 8) -> dict[str, Any]:
    """`saved[t]` is the simulator at BP t of `data`; the simulator is restored at the end."""
    graph = truth.graph()
    scheme = SymbolScheme.from_meta(data.meta)
    x = data.inputs()
    here = truth.save()
    runs: list[dict[str, Any]] = []
    try:
        for t in starts:
            state = data.points[t].state
            if state is None:
                raise ValueError(f"BP {t} carries no true state: not a simulated run")
            for symbol in goals:
                found = optimal(graph, state, symbol)
                if found is None:
                    continue
                best = found[0]
                truth.load(saved[t])
                last = truth.agent.state.last
                assert last is not None
                run = await execute(truth.agent, model, x[:t], last, scheme.goal(symbol),
                                    horizon=horizon, budget=budget)
                runs.append({"start": t, "state": state, "goal": symbol,
                             "goal_reached": run.goal_reached, "distance": run.distance,
                             "optimal_distance": best, "mispredictions": run.mispredictions,
                             "decisions": len(run.executed)})
    finally:
        truth.load(here)
    ok = [r for r in runs if r["goal_reached"]]
    ratios = [r["distance"] / r["optimal_distance"] for r in ok if r["optimal_distance"] > 0]
    return {"cases": len(runs), "success_rate": len(ok) / len(runs) if runs else 0.0,
            "median_ratio": median(ratios) if ratios else None,
            "mean_mispredictions": sum(r["mispredictions"] for r in runs) / max(1, len(runs)),
            "runs": runs}
