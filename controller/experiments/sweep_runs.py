"""What one (cell, seed) run of a sweep is, per kind, and how its keys are checked.

- `rl`: train the chapter's learner for `steps` exploration steps (`khepera rl train --seed SEED
  --steps N --set KEY=VALUE…`, every `RLConfig` field a key), then evaluate the learned policy
  greedily for `eval_steps` from the start poses 0 … `eval_seeds`−1 with the metrics of
  `khepera rl evaluate` (`controller.rl.evaluate.metrics`; the run's number is the mean over
  those poses). The random and Braitenberg policies do not depend on the grid and are not rerun.
- `efsm`: explore `arena` (`khepera efsm explore`: `branching_points` null = until the stopping
  rule, at most `max_branching_points`; `policy`), train (`khepera efsm train`: `kind`,
  `hidden`, `iterations`, `members`, `min_gap`), evaluate on a held-out run of seed SEED + 1000
  (`khepera efsm evaluate`: `test_branching_points`, `horizon`), all with the camera's noise σ
  `camera_noise` (null: the preset's).

Runs execute inside Ray workers: `run_one` returns {"metrics", "seconds"}, or {"error": line}
for an expected failure (a `KheperaError`, e.g. a branching point never reached); anything else
raises and keeps its traceback.
"""

from __future__ import annotations

import asyncio
import json
import re
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from controller.efsm.explore.policies import PolicyName
from controller.experiments.errors import InputError
from controller.rl.config import RLConfig
from protocol.errors import KheperaError

Runner = Callable[[str, dict[str, Any], int], dict[str, float | None]]
EVAL_SEED_OFFSET = 1000  # the EFSM held-out run's seed, from the training seed


class RLRun(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    arena: str = "e2"
    steps: int = Field(5500, ge=1, description="exploration (training) steps")
    eval_steps: int = Field(500, ge=1, description="greedy test steps per start pose")
    eval_seeds: int = Field(3, ge=1, description="start poses 0 … N−1 of the evaluation")


class EfsmRun(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    arena: str = "efsm"
    branching_points: int | None = Field(None, ge=1, description="null: the stopping rule")
    max_branching_points: int = Field(600, ge=1)
    policy: PolicyName = "balanced"
    kind: Literal["elman", "gru"] = "elman"
    hidden: int = Field(8, ge=1)
    iterations: int = Field(5000, ge=1)
    members: int = Field(8, ge=1)
    min_gap: float = Field(0.1, ge=0, le=1)
    camera_noise: float | None = Field(None, ge=0, description="σ of the camera; null: preset")
    test_branching_points: int = Field(60, ge=2)
    horizon: int = Field(5, ge=1, le=8)


KINDS: dict[str, type[BaseModel]] = {"rl": RLRun, "efsm": EfsmRun}
#: the metrics drawn in the figures (the table has all)
HEADLINE = {"rl": ("collisions_per_1000", "near_red_fraction", "distinct_objects",
                   "forward_per_step"),
            "efsm": ("symbol_accuracy_h1", "symbol_accuracy_last", "mse_h1",
                     "branching_points")}


def keys(kind: str) -> list[str]:
    own = list(KINDS[kind].model_fields)
    return own + list(RLConfig.model_fields) if kind == "rl" else own


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def check_value(kind: str, key: str, text: str) -> Any:
    """The value of one `KEY=TEXT` (JSON, else text), checked; `InputError` says why not."""
    if key not in keys(kind):
        raise InputError(f"unknown key {key!r} for sweep {kind}; expected one of "
                         f"{', '.join(keys(kind))}")
    value = _value(text)
    if key in KINDS[kind].model_fields:
        _validate(KINDS[kind], {key: value})
        return _arena(str(value)) if key == "arena" else value
    # the field alone; its relations to others (p1 < p2) are the cell's (`check_cell`)
    info = RLConfig.model_fields[key]
    try:
        # the field's type with its constraints (gt, le, …), built at run time
        TypeAdapter(Annotated[info.annotation, info]).validate_python(value)  # type: ignore[arg-type]
    except ValidationError as exc:
        raise InputError(exc.errors()[0]["msg"]) from None
    return value


def check_cell(kind: str, params: dict[str, Any]) -> None:
    """The whole combination (e.g. RLConfig's p1 < p2), as a run will build it."""
    _split(kind, params)


def _split(kind: str, params: dict[str, Any]) -> tuple[Any, RLConfig | None]:
    own = {k: v for k, v in params.items() if k in KINDS[kind].model_fields}
    run = _validate(KINDS[kind], own)
    if kind != "rl":
        return run, None
    from controller.experiments.rl import parse_settings  # as `khepera rl train --set`
    rest = [f"{k}={json.dumps(v)}" for k, v in params.items() if k not in own]
    try:
        return run, parse_settings(rest, RLConfig().eta)
    except InputError as exc:  # "--set FIELD: Value error, why": keep the why
        raise InputError(re.sub(r"^--set [^:]*: (Value error, )?", "", str(exc))) from None


def _validate(model: type[BaseModel], values: dict[str, Any]) -> BaseModel:
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise InputError(first["msg"]) from None


def _arena(name: str) -> str:
    """A shipped arena's name, or an arena file's absolute path (a worker's folder may differ);
    loaded once here so that a bad one fails before any run."""
    from sim_backend.arena import load_arena
    load_arena(name)
    path = Path(name)
    return str(path.resolve()) if path.is_file() else name


def run_one(kind: str, params: dict[str, Any], seed: int,
            runner: Runner | None = None) -> dict[str, Any]:
    """One run (in a Ray worker): {"metrics": {name: number or None}, "seconds"}."""
    t0 = time.perf_counter()
    try:
        metrics = runner(kind, params, seed) if runner is not None else \
            asyncio.run(_RUNS[kind](params, seed))
    except KheperaError as exc:
        return {"error": " ".join(str(exc).split()) or type(exc).__name__}
    return {"metrics": metrics, "seconds": round(time.perf_counter() - t0, 3)}


async def rl_run(params: dict[str, Any], seed: int) -> dict[str, float | None]:
    import numpy as np

    from controller.experiments.rl import sim_session
    from controller.rl.evaluate import (
        METRICS,
        LearnedController,
        commands_for,
        metrics,
        run_controller,
        summarise,
    )
    from controller.rl.train import train
    from sim_backend.arena import load_arena

    run, config = _split("rl", params)
    assert isinstance(run, RLRun) and config is not None
    arena = load_arena(run.arena)
    robot, camera, _ = sim_session(arena, seed, random_start=False)  # as `khepera rl train`
    async with robot, camera:
        result = await train(robot, camera, run.steps, np.random.default_rng(seed), config)
    runs = []
    for pose in range(run.eval_seeds):  # as the learned policy of `khepera rl evaluate`
        robot, camera, probe = sim_session(arena, pose)
        controller = LearnedController(result.policy, commands_for(robot, config))
        async with robot, camera:
            trace = await run_controller(robot, camera, controller, run.eval_steps, config,
                                         probe)
        runs.append(metrics(trace))
    summary = summarise(runs)
    out: dict[str, float | None] = {m: summary[m]["mean"] for m in METRICS}  # type: ignore[index]
    out.update(gaussians_c=float(result.policy.net_c.size),
               gaussians_a=float(result.policy.net_a.size),
               train_collision_steps=float(result.collision_steps))
    return out


async def efsm_run(params: dict[str, Any], seed: int) -> dict[str, float | None]:
    from controller.efsm.evaluation.heldout import sim_evaluation
    from controller.efsm.models.modelfile import load_model
    from controller.experiments.efsm import explore_run, sim_truth, train_run

    run, _ = _split("efsm", params)
    assert isinstance(run, EfsmRun)
    with tempfile.TemporaryDirectory(prefix="khepera-sweep-") as tmp:
        data = await explore_run(Path(tmp, "data.json"), run.branching_points, seed,
                                 arena=run.arena, policy=run.policy,
                                 max_branching_points=run.max_branching_points,
                                 camera_noise=run.camera_noise)
        fit = train_run(Path(tmp, "data.json"), Path(tmp, "model.pt"), run.iterations,
                        run.hidden, run.kind, seed, run.min_gap, run.members)
        model, train_data, _ = load_model(Path(tmp, "model.pt"))

    def truth(sd: int, noise: float | None) -> Any:  # the robustness run keeps its own noise
        return sim_truth(run.arena, sd, run.camera_noise if noise is None else noise)

    ev = await sim_evaluation(model, train_data, truth, f"sim:{run.arena}",
                              seed + EVAL_SEED_OFFSET, run.horizon, run.test_branching_points)
    await ev.held.truth.agent.__aexit__(None, None, None)
    horizons: dict[str, dict[str, float]] = ev.report["horizons"]
    out: dict[str, float | None] = {"branching_points": float(len(data)),
                                    "train_mse": fit.fit.mse}
    for h, row in horizons.items():
        out[f"symbol_accuracy_h{h}"] = row["symbol_accuracy"]
        out[f"mse_h{h}"] = row["mse"]
    last = horizons.get(str(run.horizon))
    out["symbol_accuracy_last"] = last["symbol_accuracy"] if last else None
    return out


_RUNS = {"rl": rl_run, "efsm": efsm_run}
