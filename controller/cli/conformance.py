"""`khepera conformance`: run the protocol conformance suite against any device."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from controller.cli.app import app
from drivers.conformance import ConformanceReport, run_suite


def render(report: ConformanceReport, console: Console) -> None:
    table = Table(title=f"Protocol conformance: {report.port}")
    table.add_column("check")
    table.add_column("result")
    table.add_column("detail", overflow="fold")
    for result in report.results:
        verdict = "[green]pass[/green]" if result.passed else "[red]FAIL[/red]"
        table.add_row(result.name, verdict, result.detail)
    console.print(table)
    console.print(report.summary(), markup=False, highlight=False)


@app.command()
def conformance(
    port: Annotated[str, typer.Option("--port", help="Device path, pty path or pyserial URL "
                    "(socket://HOST:PORT).")],
    no_motion: Annotated[bool, typer.Option("--no-motion", help="Skip the checks that make the "
                         "robot move.")] = False,
    baud: Annotated[int, typer.Option("--baud", min=1, help="Baud rate of the serial link.")
                    ] = 38400,
    timeout: Annotated[float, typer.Option("--timeout", min=0.01, help="Seconds to wait for "
                       "each reply.")] = 1.0,
) -> None:
    """Check a device against the Khepera serial protocol; exit 1 on any failure."""
    report = run_suite(port, motion=not no_motion, baud=baud, timeout=timeout)
    render(report, Console(width=140))
    if not report.passed:
        raise typer.Exit(1)
