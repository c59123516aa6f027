"""`khepera rl train|evaluate|baseline`: the learned reactive behaviour (issue 5) and the
deep-RL baselines beside it (issue 18).

Argument parsing and output; the sessions, training and evaluation are
`controller.experiments.rl` and `controller.experiments.rl_baselines`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from controller.cli.app import app, run_async
from controller.progress import progress_bar
from controller.rl.config import RLConfig
from protocol.files import check_output_path

REGIME_HELP = ("default: the project's methods; chapter: the chapter's (cs from the 24 colour "
               "range rays, unscaled inputs, act_A = Σcs, plain greedy, no mirrored steps; "
               "simulation only); --set overrides on top")

rl_app = typer.Typer(help="Learned reactive behaviour: modular RBF Q-learning with ABA-F.",
                     no_args_is_help=True)
app.add_typer(rl_app, name="rl")


@rl_app.command("train")
def train_cmd(
    out: Annotated[Path, typer.Option("--out", help="Model file to write (.npz).")],
    arena: str = typer.Option("e2", "--arena", help="Shipped arena or arena JSON file."),
    steps: int = typer.Option(5500, "--steps", min=1, help="Exploration steps."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world and of the random actions."),
    eta: float = typer.Option(RLConfig().eta, "--eta", min=1e-6, max=1.0, help="Learning step."),
    settings: Annotated[list[str] | None, typer.Option("--set", help="Override a parameter of "
                        "controller.rl.config.RLConfig, KEY=VALUE (JSON value); repeatable.")
                        ] = None,
    regime: Annotated[str, typer.Option(help=REGIME_HELP)] = "default",
) -> None:
    """Explore with random actions in simulation; save the two modules' networks.
    --regime chapter: the chapter's method (`RLConfig.chapter()`); the model file records it."""
    from controller.experiments.rl import parse_settings, rl_train

    config = parse_settings(settings or [], eta, regime)
    bar, task = progress_bar("exploring", total=steps)
    with bar:
        trained = run_async(rl_train(out, arena, steps, seed, config,
                                     progress=lambda i: bar.update(task, completed=i)))
    result = trained.result
    typer.echo(f"trained {steps} steps ({config.regime} regime) in {result.seconds:.1f} s: "
               "module C "
               f"{result.policy.net_c.size} Gaussians, module A {result.policy.net_a.size}; "
               f"wrote {out}")


@rl_app.command("evaluate")
def evaluate_cmd(
    model: Annotated[Path | None, typer.Option("--model", help="Model file from `khepera rl "
                                               "train`.")] = None,
    policy: Annotated[str | None, typer.Option("--policy", help="sb3:PATH, a model from "
                      "`khepera rl baseline` (instead of --model; simulation only).")] = None,
    steps: int = typer.Option(500, "--steps", min=1, help="Greedy test steps per run."),
    sim: str | None = typer.Option(None, "--sim", help="Evaluate in this simulated arena."),
    port: str | None = typer.Option(None, "--port", help="Serial port URL of a robot."),
    camera_url: str | None = typer.Option(None, "--camera", help="Camera source (with --port)."),
    robot_preset: str = typer.Option("chapter-rl", "--robot", help="Robot preset (with --port)."),
    seeds: int = typer.Option(10, "--seeds", min=1, help="Runs (start poses) per policy."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    out: Annotated[Path | None, typer.Option("--out", help="Also write the JSON report.")] = None,
    figures: Annotated[Path | None, typer.Option("--figures", help="PNG figures here.")] = None,
) -> None:
    """Learned vs random vs Braitenberg: collisions, red objects, dwell, progress (95 % CI).
    With --policy sb3:PATH the same metrics of that deep-RL baseline, from the same starts."""
    from controller.experiments.errors import InputError

    if (model is None) == (policy is None):
        raise InputError("give exactly one of --model FILE or --policy sb3:PATH")
    if out is not None:
        check_output_path(out)
    from controller.files import write_json_atomic

    if policy is not None:
        report = _evaluate_baseline(policy, steps, seeds, sim, port, figures)
    else:
        from controller.experiments.rl import rl_evaluate

        assert model is not None
        bar, task = progress_bar("evaluating", total=3 * seeds)
        with bar:
            report = run_async(rl_evaluate(model, steps, seeds, sim=sim, port=port,
                                           camera=camera_url, robot_preset=robot_preset,
                                           figures=figures,
                                           progress=lambda name, seed: bar.advance(task)))
    if out is not None:
        write_json_atomic(out, report)
    if as_json:
        typer.echo(json.dumps(report, indent=1))
    else:
        for name, summary in report["policies"].items():
            parts = [f"{k}={v['mean']:.3g}" for k, v in summary.items()
                     if isinstance(v, dict) and v.get("mean") is not None]
            typer.echo(f"{name:12s} " + " ".join(parts))


def _evaluate_baseline(policy: str, steps: int, seeds: int, sim: str | None, port: str | None,
                       figures: Path | None) -> dict[str, Any]:
    from controller.experiments.errors import InputError
    from controller.experiments.rl_baselines import baseline_evaluate

    kind, sep, path = policy.partition(":")
    if kind != "sb3" or not sep or not path:
        raise InputError(f"--policy {policy!r}: expected sb3:PATH")
    if sim is None or port is not None:
        raise InputError("--policy sb3:PATH is evaluated in simulation: give --sim ARENA "
                         "(not --port)")
    if figures is not None:
        raise InputError("--figures draws the chapter learner's Q values: not with --policy")
    bar, task = progress_bar("evaluating", total=seeds)
    with bar:
        return baseline_evaluate(Path(path), sim, steps, seeds,
                                 progress=lambda seed: bar.advance(task))


@rl_app.command("baseline")
def baseline_cmd(
    out: Annotated[Path, typer.Option("--out", help="Model file to write (.zip).")],
    algo: str = typer.Option("dqn", "--algo", help="Stable-Baselines3 algorithm: dqn or ppo."),
    arena: str = typer.Option("e2", "--arena", help="Shipped arena or arena JSON file."),
    steps: int = typer.Option(5500, "--steps", min=1, help="Environment steps of training."),
    seed: int = typer.Option(0, "--seed", help="Seed of the networks, the worlds, the starts."),
    episode: int = typer.Option(500, "--episode-steps", min=1, help="Steps per episode."),
) -> None:
    """Train a deep-RL baseline (SB3 DQN or PPO) on the same task; evaluate it with
    `khepera rl evaluate --policy sb3:OUT --sim ARENA`. Needs the `sb3` extra."""
    from controller.experiments.rl_baselines import baseline_train

    bar, task = progress_bar(f"training {algo}", total=steps)
    with bar:
        meta = baseline_train(out, algo, arena, steps, seed, max_steps=episode,
                              progress=lambda i: bar.update(task, completed=i))
    typer.echo(f"trained {algo} for {steps} steps in {meta['seconds']:.1f} s; wrote {out}")
