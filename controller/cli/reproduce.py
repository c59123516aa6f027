"""`khepera reproduce`: the chapter's experiments beside ours, in a report folder.

Argument parsing and output; the runs are `controller.experiments.reproduce`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from controller.cli.app import app, stage


@app.command("reproduce")
def reproduce_cmd(
    out: Annotated[Path, typer.Option(help="report folder (reproduce.json, index.md)")
                   ] = Path("reproduce"),
    seed: Annotated[int, typer.Option()] = 0,
    quick: Annotated[bool, typer.Option("--quick", help="small budget (tests): 30 BPs, "
                                        "300 iterations, short RL runs")] = False,
    workers: Annotated[int, typer.Option(min=1, max=3, help="worker processes")] = 2,
) -> None:
    """Run the chapter's EFSM experiments in its mode and ours, and the RL ones, and write a
    row per claim with a verdict (match, better, worse, not comparable)."""
    from dataclasses import replace

    from controller.experiments.reproduce import FULL, QUICK, reproduce

    report = reproduce(out, replace(QUICK if quick else FULL, workers=workers), seed,
                       on_stage=stage)
    width = max(len(r["id"]) for r in report["rows"])
    for r in report["rows"]:
        typer.echo(f"{r['id']:<{width}}  {r['verdict']}")
    typer.echo(f"report written to {out}/ (reproduce.json, index.md) in "
               f"{report['seconds']:.0f} s")
