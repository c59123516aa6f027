"""`khepera efsm explore|synth|train|evaluate`: the EFSM learner (issue 6).

`explore` drives the branching-point agent on a simulated arena (`--arena`) or on a robot
(`--port` + `--camera`) with random decisions; `synth` walks the hand-written chapter-like
machine. `evaluate --arena A` scores a model on a held-out simulated exploration against the
simulator's ground truth (the true EFSM graph); `--graph chapter` against the synthetic one.
Argument parsing and output; the runs are `controller.experiments.efsm` (which loads torch and
the simulator only when a command needs them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from controller.cli.app import app, run_async
from controller.experiments.errors import InputError
from protocol.files import check_output_path

REGIME_HELP = ("default: the project's methods; chapter: the chapter's (explore: random, 101 "
               "BPs, refractory off; train: plain batch gradient descent, 5,000 iterations, "
               "the best of 3 initialisations by training MSE)")
SPEED_HELP = ("with --port: robot seconds per wall second, to match `khepera sim --speed` "
              "(1 on hardware)")

VIEW_HELP = ("serve a live web view on HOST:PORT (e.g. 127.0.0.1:8080); in simulation the "
             "run then goes in real time, paused, stepped and sped up from the page")

efsm_app = typer.Typer(help="Embedded Flow State Machine: explore, train, evaluate.",
                       no_args_is_help=True)
app.add_typer(efsm_app, name="efsm")


@efsm_app.command("explore")
def explore_cmd(
    out: Annotated[Path, typer.Option(help="dataset file to write (JSON), after every BP")],
    arena: Annotated[str | None, typer.Option(help="simulated arena (name or JSON file)")
                     ] = None,
    port: Annotated[str | None, typer.Option(help="serial port or URL of a robot")] = None,
    camera: Annotated[str | None, typer.Option(help="camera URL (with --port)")] = None,
    speed: Annotated[float, typer.Option(help=SPEED_HELP)] = 1.0,
    branching_points: Annotated[int | None, typer.Option(
        min=1, help="the chapter's fixed budget (101); default: until the stopping rule "
        "says stop")] = None,
    max_branching_points: Annotated[int, typer.Option(
        min=1, help="ceiling on BPs for the stopping rule")] = 600,
    policy: Annotated[str, typer.Option(help="decisions: random | balanced | directed | uncertain")
                      ] = "balanced",
    stop_test: Annotated[str | None, typer.Option(
        help="the stopping rule's test: plateau (100 clean predictions in a row, or an error "
        "rate that stopped falling; the default) | clean (only the former)")] = None,
    seed: Annotated[int, typer.Option()] = 0,
    view: Annotated[str | None, typer.Option(help=VIEW_HELP)] = None,
    regime: Annotated[str, typer.Option(help=REGIME_HELP)] = "default",
    hidden: Annotated[int, typer.Option(
        min=1, help="hidden units of the on-line learner, whose errors the stopping rule "
        "scores (give `efsm train` the same)")] = 8,
    colours: Annotated[str | None, typer.Option(
        help="the robot camera's landmark colours, palette names: red,yellow,green,blue "
        "(with --port; default red,green,blue; a simulated arena gives its own)")] = None,
) -> None:
    """Explore while the map trains on-line, until its own prediction error says it has
    learned enough (or --branching-points N); Ctrl-C keeps every BP recorded so far.
    --regime chapter: the chapter's random decisions at 101 BPs (or --branching-points N),
    no on-line training, the re-observation refractory off."""
    from controller.experiments.chapter import (
        CHAPTER_BRANCHING_POINTS,
        chapter_explore_run,
        check_regime,
    )

    if check_regime(regime) == "chapter":
        if colours is not None:
            raise InputError("--regime chapter explores the chapter's red, green and blue; "
                             "drop --colours")
        data = run_async(chapter_explore_run(
            out, seed, arena, port, camera, speed,
            branching_points or CHAPTER_BRANCHING_POINTS, progress=True))
        typer.echo(f"wrote {len(data)} branching points to {out} (chapter regime)")
        return
    from controller.experiments.efsm import explore_run

    data = run_async(explore_run(out, branching_points, seed, arena=arena, port=port,
                                 camera=camera, speed=speed, progress=True, policy=policy,
                                 max_branching_points=max_branching_points, view=view,
                                 stop_test=stop_test, hidden=hidden, colours=colours))
    typer.echo(f"wrote {len(data)} branching points to {out} (stopped by "
               f"{data.meta.stopped_by})")


@efsm_app.command("synth")
def synth(
    out: Annotated[Path, typer.Option(help="dataset file to write (JSON)")],
    branching_points: Annotated[int, typer.Option(min=2)] = 101,
    seed: Annotated[int, typer.Option()] = 0,
    noise_s: Annotated[float, typer.Option(min=0.0, max=0.5)] = 0.03,
    noise_d: Annotated[float, typer.Option(min=0.0, max=0.5)] = 0.02,
    miss: Annotated[float, typer.Option(min=0.0, max=0.99, help="P(observation missed)")] = 0.0,
) -> None:
    """Random-decision exploration of the chapter-like hand-written EFSM."""
    from controller.experiments.efsm import synth_run

    data = synth_run(out, branching_points, seed, noise_s, noise_d, miss)
    typer.echo(f"wrote {len(data)} branching points to {out}")


@efsm_app.command("train")
def train_cmd(
    data: Annotated[Path, typer.Option(help="branching-point dataset (JSON)")],
    out: Annotated[Path, typer.Option(help="model file to write")],
    iterations: Annotated[int, typer.Option(min=1)] = 5000,
    hidden: Annotated[int, typer.Option(min=1)] = 8,
    kind: Annotated[str, typer.Option(help="elman | gru")] = "elman",
    seed: Annotated[int, typer.Option()] = 0,
    min_gap: Annotated[float, typer.Option(help="re-observation gap, normalised d")] = 0.1,
    members: Annotated[int, typer.Option(min=1, help="Elman: networks trained from different "
                                         "seeds, the best in closed loop kept")] = 8,
    regime: Annotated[str, typer.Option(help=REGIME_HELP)] = "default",
    head: Annotated[str, typer.Option(help="Elman output layer: sigmoid (the chapter's, MSE) "
                                      "| symbols (one unit per symbol, cross-entropy)")
                    ] = "sigmoid",
) -> None:
    """Preprocess (drop re-observations) and train by batch gradient descent on the MSE
    (--head symbols: on the symbols' cross-entropy and d's MSE).
    --regime chapter: plain gradient descent on the whole sequence from three initialisations,
    the lowest training MSE kept (--members is not used)."""
    from controller.experiments.chapter import check_regime
    from controller.experiments.efsm import train_run

    check_regime(regime)
    trained = train_run(data, out, iterations, hidden, kind, seed, min_gap, members,
                        progress=True, regime=regime, head=head,
                        on_preprocessed=lambda r: typer.echo(
                            f"preprocessing: {r.before} → {r.after} branching points"))
    fit = trained.fit
    score = fit.closed_loop[fit.selected] if fit.closed_loop else None
    chosen = "" if score is None else f", member {fit.selected} of {len(fit.member_seeds)} " \
        f"(closed-loop training MSE {score:.4f})"
    typer.echo(f"trained {kind} in {fit.seconds:.1f} s, training MSE {fit.mse:.4f}{chosen} → "
               f"{out}")


@efsm_app.command("evaluate")
def evaluate_cmd(
    model_path: Annotated[Path, typer.Option("--model", help="model file")],
    arena: Annotated[str | None, typer.Option(help="simulated arena: ground truth from the "
                                              "simulator")] = None,
    graph: Annotated[str, typer.Option(help="synthetic ground truth (without --arena)")
                     ] = "chapter",
    seed: Annotated[int, typer.Option(help="seed of the held-out exploration")] = 1,
    branching_points: Annotated[int, typer.Option(min=10)] = 60,
    horizon: Annotated[int, typer.Option(min=1, max=16)] = 5,
    noise_s: Annotated[float, typer.Option(min=0.0, max=0.5)] = 0.03,
    miss: Annotated[float, typer.Option(min=0.0, max=0.99)] = 0.0,
    max_rows: Annotated[int, typer.Option(
        min=1, help="(start, program) rows scored at most; beyond, programs (and starts) are "
        "sampled [default: 16384: horizon 10 is sampled, 5 is not]")] = 16_384,
    sample_seed: Annotated[int, typer.Option(help="seed of the program sample and of the "
                                             "bootstrap intervals")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the report here")] = None,
) -> None:
    """Closed-loop multi-step evaluation of all 2^horizon programs against ground truth
    (sampled beyond --max-rows, with 95 % intervals)."""
    if out is not None:
        check_output_path(out)
    from controller.experiments.efsm import evaluate_run

    report = run_async(evaluate_run(model_path, arena, graph, seed, branching_points, horizon,
                                    noise_s, miss, progress=True, max_rows=max_rows,
                                    sample_seed=sample_seed))
    _emit(report, as_json, out)


def _emit(report: dict[str, Any], as_json: bool, out: Path | None) -> None:
    from controller.files import write_text_atomic
    text = json.dumps(report, indent=1)
    if out is not None:
        write_text_atomic(out, text)
    if as_json:
        typer.echo(text)
    else:
        for h, m in report["horizons"].items():
            lo, hi = m.get("symbol_accuracy_95", (m["symbol_accuracy"],) * 2)
            typer.echo(f"horizon {h}: mse {m['mse']:.4f} symbols {m['symbol_accuracy']:.2f} "
                       f"(95 % {lo:.2f}–{hi:.2f} over starts)")
        if "sampled" in report and not report["sampled"]["exhaustive"]:
            sp = report["sampled"]
            typer.echo(f"sampled {sp['programs']} of {sp['of_programs']} programs from "
                       f"{sp['starts']} of {sp['of_starts']} starts (seed {sp['seed']})")
        if "coverage" in report:
            from controller.efsm.evaluation.coverage import coverage_lines

            for line in coverage_lines(report["coverage"]):
                typer.echo(line)
        if "world" in report:
            from controller.efsm.evaluation.world import world_lines

            for line in world_lines(report["world"]):
                typer.echo(line)
