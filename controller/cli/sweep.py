"""`khepera sweep rl|efsm`: a grid of settings × seeds on Ray (issue 17).

Argument parsing, progress lines and exit codes; the runs, their resumption and the table are
`controller.experiments.sweep` (with `sweep_runs`, `sweep_table`). Exit codes: 0 every run
finished, 1 some run failed (the others are kept; a rerun retries only what is missing), 2 bad
input, 130/143/129 ended by SIGINT/SIGTERM/SIGHUP (finished runs kept).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Annotated

import typer

from controller.cli.app import EXIT_FAILURE, app

GRID_HELP = ("KEY=V1,V2,... (JSON values, else text); repeatable, one axis each. rl: a field "
             "of controller.rl.config.RLConfig, or steps, eval_steps, eval_seeds, arena; efsm: "
             "branching_points, max_branching_points, policy, kind, hidden, iterations, "
             "members, min_gap, camera_noise, test_branching_points, horizon, arena")


@app.command("sweep")
def sweep_cmd(
    kind: Annotated[str, typer.Argument(help="rl or efsm", metavar="rl|efsm")],
    grid: Annotated[list[str], typer.Option("--grid", help=GRID_HELP)],
    out: Annotated[Path, typer.Option("--out", help="Folder: runs/, results.csv, results.json, "
                                      "figures. Rerun into it to finish what is missing.")],
    seeds: Annotated[str, typer.Option("--seeds", help="N-M, N or N,M,...")] = "0-9",
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="rl: training steps "
                                              "(the key `steps` in every cell)")] = None,
    settings: Annotated[list[str] | None, typer.Option("--set", help="KEY=VALUE, the same in "
                                                       "every cell; repeatable")] = None,
    address: Annotated[str | None, typer.Option("--address", help="A running Ray cluster: "
                                                "its head's HOST:PORT (ray start --head), or "
                                                "auto on one of its nodes; default: a new "
                                                "local Ray")] = None,
    num_cpus: Annotated[int | None, typer.Option("--num-cpus", min=1, help="Local Ray: CPUs "
                                                 "(parallel runs); default all")] = None,
) -> None:
    """Train and evaluate every cell of the grid for every seed, one Ray task each; a rerun
    skips the runs already finished. Writes OUT/results.csv and OUT/results.json (per cell:
    mean and 95 % t-interval over seeds of each metric) and figures (lines for one --grid,
    heat maps for two)."""
    from controller.experiments.sweep import SweepError, make_spec, run_sweep

    fixed = list(settings or [])
    if steps is not None:
        if kind != "rl":
            raise SweepError("--steps is rl's training length; for efsm use --set "
                             "iterations=N or --set branching_points=N")
        fixed.append(f"steps={steps}")
    spec = make_spec(kind, grid, seeds, fixed)
    total = len(spec.cells()) * len(spec.seeds)
    typer.echo(f"sweep {kind}: {len(spec.cells())} cell(s) × {len(spec.seeds)} seed(s) = "
               f"{total} runs into {out}", err=True)

    def progress(done: int, of: int, what: str) -> None:
        typer.echo(f"[{done}/{of}] {what}", err=True)

    received: list[int] = []
    try:
        with _signals_as_interrupt(received):
            outcome = run_sweep(spec, out, address=address, num_cpus=num_cpus,
                                progress=progress)
    except KeyboardInterrupt:
        signum = received[0] if received else signal.SIGINT
        typer.echo(f"{signal.Signals(signum).name}: finished runs are kept in {out / 'runs'}; "
                   "the same command runs only the rest", err=True)
        raise typer.Exit(128 + signum) from None
    runs = outcome.table["runs"]
    for failure in outcome.failed:
        typer.echo(f"error: {failure}", err=True)
    typer.echo(f"{runs['finished']}/{runs['total']} runs finished ({len(outcome.submitted)} "
               f"submitted, {outcome.skipped} finished before, {len(outcome.failed)} failed); "
               f"wrote {out / 'results.csv'}, {out / 'results.json'}"
               + "".join(f", {out / f}" for f in outcome.table["figures"]))
    if outcome.failed:
        raise typer.Exit(EXIT_FAILURE)


@contextmanager
def _signals_as_interrupt(received: list[int]) -> Iterator[None]:
    """SIGTERM and SIGHUP end the sweep as Ctrl-C does (queued tasks cancelled, the table of
    the finished runs written); the signal is appended to `received`. They raise
    KeyboardInterrupt, not `SignalExit`: Ray's `wait` turns any SystemExit raised by a handler
    inside it into SystemExit(1)."""

    def stop(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        raise KeyboardInterrupt

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup's SIGHUP stays ignored
            previous[sig] = signal.signal(sig, stop)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
