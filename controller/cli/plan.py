"""`khepera plan`: plan with the learned EFSM to a goal and, with `--execute`, drive there.

Argument parsing and output; the run is `controller.experiments.plan`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from controller.cli.app import app, run_async
from controller.cli.efsm import VIEW_HELP


@app.command("plan")
def plan_cmd(
    model_path: Annotated[Path, typer.Option("--model", help="model file")],
    goal: Annotated[str, typer.Option(help="e.g. green-reached, red-observed")] = "green-reached",
    sim: Annotated[str | None, typer.Option("--sim", help="simulated arena")] = None,
    port: Annotated[str | None, typer.Option(help="serial port or URL of a robot")] = None,
    camera: Annotated[str | None, typer.Option(help="camera URL (with --port)")] = None,
    speed: Annotated[float, typer.Option(help="with --port: robot seconds per wall second, "
                                         "to match `khepera sim --speed` (1 on hardware)")
                     ] = 1.0,
    run: Annotated[bool, typer.Option("--execute", help="drive the plan, re-planning")] = False,
    horizon: Annotated[int, typer.Option(min=1, max=16)] = 5,
    budget: Annotated[int, typer.Option(min=1, help="most decisions executed")] = 8,
    warmup: Annotated[int, typer.Option(min=0, help="random BPs before planning")] = 0,
    seed: Annotated[int, typer.Option()] = 0,
    from_start: Annotated[bool, typer.Option(
        "--from-start", help="plan from the arena's start pose (the chapter's example)")
    ] = False,
    replan: Annotated[str, typer.Option(
        help="with --execute: every (re-plan at each BP) | misprediction (follow the plan "
        "until a BP shows another symbol than predicted)")] = "every",
    max_replans: Annotated[int | None, typer.Option(
        min=0, help="with --execute: most re-plans, then stop [default: no bound]")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
    view: Annotated[str | None, typer.Option(help=VIEW_HELP)] = None,
) -> None:
    """Find the least costly motor program to the goal; --execute drives it."""
    from controller.experiments.plan import plan

    out = run_async(plan(model_path, goal, sim, port, camera, speed, run, horizon, budget,
                         warmup, seed, view, from_start, replan=replan,
                         max_replans=max_replans))
    if as_json:
        typer.echo(json.dumps(out, indent=1))
        return
    typer.echo(f"program {out['program']} → goal {out['goal']}")
    for p in out["predicted"]:
        typer.echo(f"  predicted {p['symbol']:>2} d={p['d']:.3f}")
    if run:
        for step in out["executed"]:
            flag = "  MISPREDICTED" if step["mispredicted"] else ""
            typer.echo(f"  executed {step['decision']} → {step['symbol']:>2} "
                       f"d={step['d']:.3f}{flag}")
        typer.echo(f"goal reached: {out['goal_reached']}, distance {out['distance']:.3f}"
                   f" (optimal {out['optimal_distance']} by {out['optimal_program']}), "
                   f"{out['replans']} re-plans "
                   f"({out['reason']})")
