"""Planning with the learned EFSM (`khepera plan`): drive to a first branching point (plus
`warmup` random BPs, to give the network a context), plan the least costly motor program to the
goal and, if asked, execute it with re-planning. In simulation the optimal distance comes from
Dijkstra over the arena's true EFSM graph, built from simulator ground truth.

`from_start` is the chapter's planning example ("the shortest path from beginning to the green
object"): the robot stands at the arena's start pose, follows the wall to the first branching
point and plans from there with the blank context, as the network's training sequence began."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from controller.experiments.efsm import robot_agent, sim_truth
from controller.experiments.errors import InputError

if TYPE_CHECKING:
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.explore.agent import BranchingAgent
    from controller.efsm.models.forecaster import Forecaster
    from controller.efsm.planning.execute import Planner, Replan
    from controller.efsm.truth.sim import SimGroundTruth
    from controller.view.live import LiveView


async def plan_run(model: Forecaster, scheme: SymbolScheme, agent: BranchingAgent,
                   truth: SimGroundTruth | None, goal_text: str, horizon: int, budget: int,
                   warmup: int, seed: int, run: bool, live: LiveView | None = None,
                   replan: Replan = "every", max_replans: int | None = None
                   ) -> dict[str, Any]:
    """Plan (and with `run`, execute) from where the agent (drivers open) reaches its next BP.
    `live`: the page is told of every BP, plan and re-plan (the ground truth's rollouts are
    not shown). `replan`, `max_replans`: see `controller.efsm.planning.execute`."""
    from controller.efsm.data.symbols import parse_goal
    from controller.efsm.evaluation.quality import optimal
    from controller.efsm.planning.execute import describe, execute
    from controller.efsm.planning.planner import plan_pruned
    goal = parse_goal(goal_text, scheme)
    rng = np.random.default_rng(seed)
    rows: list[list[float]] = []
    panel = live.efsm if live is not None else None
    if panel is not None:
        panel.goal = goal.symbol
    event = await agent.next_bp(None)
    if panel is not None:
        panel.bp(event.kind, scheme.symbol(event.s), event.d)
    for _ in range(warmup):
        a = int(rng.integers(0, 2))
        rows.append([*event.s, event.d, float(a)])
        event = await agent.next_bp(a)
        if panel is not None:
            panel.decided(a)
            panel.bp(event.kind, scheme.symbol(event.s), event.d)
    history = np.array(rows, dtype=np.float64).reshape(-1, model.n_s + 2)
    out: dict[str, Any] = {"goal": goal.symbol, "start_symbol": scheme.symbol(event.s)}
    best = None
    if truth is not None:
        state = truth.label(event)[0]
        with live.muted() if live is not None else contextlib.nullcontext():
            await truth.explore_from_here()
        best = optimal(truth.graph(), state, goal.symbol)
        out["start_state"] = state
    out["optimal_distance"] = None if best is None else best[0]
    out["optimal_program"] = None if best is None else best[1]
    planner: Planner = plan_pruned
    on_bp = None
    if live is not None and panel is not None:
        from controller.view.efsm import bp_hook, viewed_planner
        planner = viewed_planner(plan_pruned, goal, panel, live.hub)
        on_bp = bp_hook(panel, live.hub, scheme)
    if run:
        result = await execute(agent, model, history, event, goal, horizon, budget,
                               planner=planner, on_bp=on_bp, replan=replan,
                               max_replans=max_replans)
        out.update(result.as_dict())
    else:
        plan = planner(model, history, np.array([*event.s, event.d]), goal, horizon)
        out.update({"program": list(plan.program) if plan else [],
                    "predicted": [describe(goal, y) for y in plan.predicted] if plan else [],
                    "cost": plan.cost if plan else None})
    return out


async def plan(model_path: Path, goal: str = "green-reached", sim: str | None = None,
               port: str | None = None, camera: str | None = None, speed: float = 1.0,
               run: bool = False, horizon: int = 5, budget: int = 8, warmup: int = 0,
               seed: int = 0, view: str | None = None, from_start: bool = False,
               replan: str = "every", max_replans: int | None = None) -> dict[str, Any]:
    """`plan_run` with the model file's network on the simulated arena `sim`, or on the robot
    at `port` with its `camera`. `from_start`: from the first BP after the arena's start pose,
    blank context (simulation only, no warm-up). Everything is checked before a wheel turns."""
    from controller.efsm.data.symbols import SymbolScheme, parse_goal
    from controller.efsm.models.modelfile import load_model
    from controller.features import FeatureConfig

    if (sim is None) == (port is None) or (port is not None and camera is None):
        raise InputError("give --sim ARENA, or --port URL and --camera URL")
    if replan not in ("every", "misprediction"):
        raise InputError(f"--replan {replan!r}: expected 'every' or 'misprediction'")
    if from_start and sim is None:
        raise InputError("--from-start needs --sim ARENA (a robot starts where it stands)")
    if from_start and warmup:
        raise InputError(f"--from-start plans with the blank context: drop --warmup {warmup}")
    model, data, _ = load_model(model_path)
    scheme = SymbolScheme.from_meta(data.meta)
    try:
        parse_goal(goal, scheme)
    except ValueError as exc:
        raise InputError(f"--goal: {exc}") from None
    truth = sim_truth(sim, seed) if sim is not None else None
    # The model's channels are the colours the camera must tell apart, on a robot too.
    features = FeatureConfig(colours=data.meta.channels)
    if truth is not None and truth.agent.config.features.colours != features.colours:
        raise InputError(f"--model {model_path} reads the colours {list(features.colours)}; "
                         f"arena {sim!r} has {list(truth.agent.config.features.colours)}")
    agent = truth.agent if truth is not None else robot_agent(str(port), str(camera), speed,
                                                              features)
    start_pose = truth.pose() if truth is not None else None
    live = None
    if view is not None:
        from controller.view.live import LiveView
        live = LiveView.for_agent(view, agent, getattr(agent.robot, "world", None),
                                  f"sim:{sim}" if sim is not None else f"serial:{port}")
    async with live or contextlib.nullcontext(), agent:
        out = await plan_run(model, scheme, agent, truth, goal, horizon, budget, warmup, seed,
                             run, live, cast("Replan", replan), max_replans)
    if from_start and start_pose is not None:
        out["from_start"] = True
        out["start_pose"] = [round(start_pose[0], 1), round(start_pose[1], 1),
                             round(float(np.degrees(start_pose[2])), 1)]
    return out
