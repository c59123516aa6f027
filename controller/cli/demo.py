"""`khepera demo`: the whole EFSM job in simulation, written to a report folder.

Argument parsing and output; the pipeline is `controller.experiments.demo`. It ends with a
short summary table (the numbers that matter and the report folder); `--json` prints the
summary's JSON instead (it is always in `REPORT/summary.json`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from controller.cli.app import app, run_async, stage
from controller.experiments.demo import SERIAL_SPEED


@app.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="report folder")] = Path("report"),
    seed: Annotated[int, typer.Option()] = 0,
    goal: Annotated[str, typer.Option()] = "green-reached",
    quick: Annotated[bool, typer.Option("--quick", help="small budget (tests)")] = False,
    via_serial: Annotated[bool, typer.Option("--via-serial", help="explore and execute "
                          "through `khepera sim` and the serial driver")] = False,
    speed: Annotated[float, typer.Option(min=0.1, max=100.0, help="with --via-serial: "
                     "simulated seconds per wall second")] = SERIAL_SPEED,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON instead "
                       "of the table")] = False,
) -> None:
    """Explore, train, evaluate, plan and execute on the simulated efsm arena."""
    from controller.experiments.demo import FULL, QUICK, run_demo

    numbers = run_async(run_demo(out, seed, goal, QUICK if quick else FULL,
                                 speed if via_serial else None, on_stage=stage))
    if as_json:
        typer.echo(json.dumps({k: v for k, v in numbers.items() if k != "files"}, indent=1))
    else:
        from rich.console import Console
        console = Console(highlight=False)
        console.print(summary_table(numbers))
        console.print(f"report written to {out}/ (every number in summary.json)",
                      soft_wrap=True, markup=False)


def summary_table(numbers: dict[str, Any]) -> Any:
    """The numbers that matter, one row each, as a rich Table (narrow enough for 80 columns)."""
    from rich.table import Table

    table = Table(title="khepera demo", show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    pre, explored = numbers["preprocessing"], numbers["exploration"]
    via = f"serial ×{explored['speed']:g}" if numbers["via_serial"] else "in process"
    table.add_row("exploration", f"{pre['before']} BPs ({pre['after']} after preprocessing), "
                  f"{explored['seconds']:g} s {via}")
    latency = explored.get("latency_ms")
    if numbers["via_serial"] and latency:
        table.add_row("link latency", f"p50 {latency['p50']:.1f}, p90 {latency['p90']:.1f} ms "
                      "(robot time, sensing to command)")
    coverage = numbers.get("coverage")
    if coverage:
        table.add_row("coverage", f"{coverage['pairs_seen']} of {coverage['pairs_total']} "
                      f"(state, decision) pairs, {coverage['covered_fraction']:.2f} covered")
    table.add_row("training", f"on-line, MSE {numbers['train_mse']:.4f}, "
                  f"{numbers['train_seconds']:.0f} s")
    table.add_row("symbol accuracy", "  ".join(
        f"h{h} {m['symbol_accuracy']:.2f}" for h, m in numbers["horizons"].items()))
    planning = numbers["planning"]
    table.add_row("planning success", ", ".join(
        f"{name} {q['success_rate']:.2f}" for name, q in planning.items()))
    table.add_row("executed / optimal", ", ".join(
        f"{name} {_number(q['median_ratio'])} (median)" for name, q in planning.items()))
    plan = numbers["plan"]
    reached = "reached" if plan["goal_reached"] else "missed"
    table.add_row("demo plan", f"{plan['program']} {reached}, distance "
                  f"{_number(plan['distance'])}")
    table.add_row("graph's optimum", _optimum(plan))
    table.add_row("RL collisions /1000", ", ".join(
        f"{name} {_number(m.get('collisions_per_1000'))}" for name, m in numbers["rl"].items()))
    table.add_row("seconds", f"{numbers['seconds']:g}")
    return table


def _optimum(plan: dict[str, Any]) -> str:
    """The graph's optimum, and whether the plan is its program (the graph keeps one sample of
    each arc's distance, so the same program can execute longer or shorter than it)."""
    best = plan.get("optimal_program")
    by = "" if best is None else " by the same program" if best == plan["program"] \
        else f" by {best}"
    return f"{_number(plan['optimal_distance'])}{by}"


def _number(value: object) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)
