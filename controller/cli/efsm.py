"""`khepera efsm synth|train|evaluate`: the EFSM learner (issue 6).

`synth` explores the hand-written chapter-like EFSM (`controller.efsm.graph.chapter_graph`);
exploring a simulated arena or the real robot (`explore`) needs the branching-point detector
and decision behaviours wired to the drivers, which is not done yet. `evaluate --graph chapter`
uses that machine as ground truth.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from controller.cli.app import app
from controller.efsm.dataset import DatasetError, load_dataset, save_dataset, write_text_atomic
from controller.efsm.graph import chapter_graph
from controller.efsm.modelfile import ModelFileError, load_model, save_model
from controller.efsm.preprocess import drop_reobservations
from controller.efsm.report import evaluation_report
from controller.efsm.train import TrainConfig, make_model, train

efsm_app = typer.Typer(help="Embedded Flow State Machine: explore, train, evaluate.",
                       no_args_is_help=True)
app.add_typer(efsm_app, name="efsm")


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
    data = chapter_graph().walk(branching_points, np.random.default_rng(seed),
                                source="synthetic:chapter", noise_s=noise_s, noise_d=noise_d,
                                miss=miss)
    save_dataset(data.model_copy(update={"meta": data.meta.model_copy(update={"seed": seed})}),
                 out)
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
) -> None:
    """Preprocess (drop re-observations) and train by batch gradient descent on the MSE."""
    try:
        dataset = load_dataset(data)
        model = make_model(kind, dataset.n_s, hidden, seed)
    except (DatasetError, ValueError) as e:
        raise typer.BadParameter(str(e)) from None
    clean, report = drop_reobservations(dataset, min_gap)
    typer.echo(f"preprocessing: {report.before} → {report.after} branching points")
    fit = train(model, clean, TrainConfig(iterations=iterations, seed=seed), progress=True)
    save_model(model, out, clean, {"train_mse": fit.mse, "seconds": fit.seconds,
                                   "iterations": iterations})
    typer.echo(f"trained {kind} in {fit.seconds:.1f} s, training MSE {fit.mse:.4f} → {out}")


@efsm_app.command("evaluate")
def evaluate_cmd(
    model_path: Annotated[Path, typer.Option("--model", help="model file")],
    graph: Annotated[str, typer.Option(help="ground-truth machine: chapter")] = "chapter",
    seed: Annotated[int, typer.Option(help="seed of the held-out exploration")] = 1,
    branching_points: Annotated[int, typer.Option(min=10)] = 60,
    horizon: Annotated[int, typer.Option(min=1, max=10)] = 5,
    noise_s: Annotated[float, typer.Option(min=0.0, max=0.5)] = 0.03,
    miss: Annotated[float, typer.Option(min=0.0, max=0.99)] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the report here")] = None,
) -> None:
    """Closed-loop multi-step evaluation of all 2^horizon programs against ground truth."""
    if graph != "chapter":
        raise typer.BadParameter(f"graph {graph!r}: only 'chapter' is available")
    try:
        model, train_data, _ = load_model(model_path)
    except ModelFileError as e:
        raise typer.BadParameter(str(e)) from None
    g = chapter_graph()
    test = g.walk(branching_points, np.random.default_rng(seed), noise_s=noise_s,
                  noise_d=0.02, miss=miss)

    def truth(t: int, programs: np.ndarray) -> np.ndarray:
        return np.stack([g.truth(test.points[t].state or "", p) for p in programs])

    report = evaluation_report(model, train_data, test, truth, horizon=horizon, progress=True)
    report["test"] = {"graph": graph, "seed": seed, "noise_s": noise_s, "miss": miss}
    text = json.dumps(report, indent=1)
    if out is not None:
        write_text_atomic(out, text)
    if as_json:
        typer.echo(text)
    else:
        for h, m in report["horizons"].items():
            typer.echo(f"horizon {h}: mse {m['mse']:.4f} symbols {m['symbol_accuracy']:.2f}")
