"""EFSM experiments: the simulated rig with its ground truth, the robot's agent, and the
exploration, synthetic-walk, training and evaluation runs behind `khepera efsm`.

controller.efsm loads torch, and the simulator is only needed in simulation: both are imported
inside the functions that use them.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.efsm.models.heads import HEADS
from controller.experiments.errors import InputError
from protocol.files import check_output_path

if TYPE_CHECKING:
    from controller.efsm.data.dataset import EfsmDataset
    from controller.efsm.data.preprocess import PreprocessReport
    from controller.efsm.explore.agent import BranchingAgent
    from controller.efsm.explore.run import Labeller
    from controller.efsm.models.train import TrainResult
    from controller.efsm.truth.sim import SimGroundTruth
    from controller.features import FeatureConfig
    from sim_backend.arena import Arena

#: fewest branching points (after preprocessing) any network is trained on: one input-target
#: pair is no sequence
MIN_TRAINING_POINTS = 3


def min_training_points(kind: str, select_horizon: int) -> int:
    """Fewest branching points a `kind` network can be trained on. An Elman ensemble ranks its
    members by closed-loop rollouts of `select_horizon` BPs from starts after a warm-up, so it
    needs warm-up + horizon + 1 points."""
    if kind != "elman":
        return MIN_TRAINING_POINTS
    import inspect

    from controller.efsm.models.ensemble import closed_loop_loss
    warmup = inspect.signature(closed_loop_loss).parameters["warmup"].default
    return max(MIN_TRAINING_POINTS, int(warmup) + select_horizon + 1)


def landmarks(arena: Arena, features: FeatureConfig | None = None) -> list[tuple[int, str]]:
    """(object id, colour) of each object the branching-point detector can fire on: one whose
    colour the camera's classifier (`controller.features`, with `features`, default the
    arena's `arena_features`) sees as one of its colours."""
    from controller.experiments.rigs import arena_features
    from controller.features import extract_features

    cfg = features if features is not None else arena_features(arena)
    found = []
    for o in arena.objects:
        pixel = np.array([[o.colour]], dtype=np.uint8)
        seen = [c for c, blob in extract_features(pixel, cfg).blobs.items() if blob.count]
        if seen:
            found.append((o.id, seen[0]))
    return found


def sim_truth(arena: str | Arena, seed: int, camera_noise: float | None = None,
              command_delay_s: float = 0.0) -> SimGroundTruth:
    """The simulated robot and camera of the EFSM agent in `arena`, with the simulator's ground
    truth (true pose, landmarks); `command_delay_s` as `SimRobot`'s. The camera's colours
    are the arena's (`arena_features`). Refuses an arena whose landmarks have fewer than two
    colours (the agent could never get past its first object)."""
    from controller.efsm.explore.agent import AgentConfig, BranchingAgent
    from controller.efsm.truth.sim import Landmark, SimGroundTruth
    from controller.experiments.rigs import arena_features
    from drivers.sim import SimCamera, SimRobot
    from protocol.palette import PALETTE_NAMES
    from sim_backend.arena import load_arena
    from sim_backend.world import World

    spec = load_arena(arena) if isinstance(arena, str) else arena
    features = arena_features(spec)
    found = landmarks(spec, features)
    colours = sorted({colour for _, colour in found})
    if len(colours) < 2:
        # After reaching an object the agent looks for one of another colour ("find-another"):
        # with fewer than two colours that segment could only end in BranchingTimeout.
        raise InputError(
            f"arena {spec.name!r} has coloured objects of {len(colours)} colour(s) "
            f"({', '.join(colours) or 'none'}): the EFSM agent needs objects of at least two "
            f"landmark colours ({', '.join(PALETTE_NAMES)})")
    world = World(spec, seed=seed)
    if camera_noise is not None:
        model = world.model.model_copy(update={"camera": world.model.camera.model_copy(
            update={"noise_sigma": camera_noise})})
        world = World(spec, model=model, seed=seed)
    robot = SimRobot(world, seed=seed, command_delay_s=command_delay_s)
    where = {o.id: (o.x, o.y) for o in spec.objects}
    marks = [Landmark(i, colour, *where[i]) for i, colour in found]
    return SimGroundTruth(BranchingAgent(robot, SimCamera(world), AgentConfig(features=features)),
                          robot, lambda: world.pose, marks)


def robot_agent(port: str, camera: str, speed: float = 1.0,
                features: FeatureConfig | None = None) -> BranchingAgent:
    """A robot on a serial link with its camera, whose colours are `features` (None: red,
    green and blue). `speed` ≠ 1 matches the time base of `khepera sim --speed SPEED`:
    control periods and distances are then in robot time."""
    from controller.efsm.explore.agent import AgentConfig, BranchingAgent
    from drivers.base import ScaledClock, WallClock
    from drivers.camera import OpenCVCamera
    from drivers.serial import SerialRobot

    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"--speed must be a positive number, got {speed}")
    clock = WallClock() if speed == 1.0 else ScaledClock(speed)
    config = AgentConfig(features=features) if features is not None else None
    return BranchingAgent(SerialRobot(port, clock=clock), OpenCVCamera(camera), config)


def exploration_rig(arena: str | None, port: str | None, camera: str | None, speed: float,
                    seed: int, camera_noise: float | None = None,
                    colours: str | None = None,
                    ) -> tuple[BranchingAgent, Labeller | None, str]:
    """The agent to explore with, its true-state labeller (simulation only) and the dataset's
    source: the simulated `arena` (camera noise σ `camera_noise`, None: the preset's), or the
    robot at `port` with its `camera`, whose landmark `colours` are palette names separated by
    commas (None: red, green, blue; a simulated camera sees the arena's)."""
    if (arena is None) == (port is None) or (port is not None and camera is None):
        raise InputError("give --arena ARENA, or --port URL and --camera URL")
    if colours is not None and arena is not None:
        raise InputError("--colours is for a robot's camera (--port); in simulation the "
                         "colours are the arena's objects'")
    if arena is not None:
        truth = sim_truth(arena, seed, camera_noise)
        return truth.agent, truth.label, f"sim:{arena}"
    from controller.experiments.rigs import camera_features

    features = camera_features(colours) if colours is not None else None
    return robot_agent(str(port), str(camera), speed, features), None, f"serial:{port}"


async def explore_run(out: Path, branching_points: int | None, seed: int,
                      arena: str | None = None, port: str | None = None,
                      camera: str | None = None, speed: float = 1.0, progress: bool = False,
                      policy: str = "balanced", max_branching_points: int = 600,
                      view: str | None = None, camera_noise: float | None = None,
                      stop_test: str | None = None, hidden: int = 8,
                      colours: str | None = None) -> EfsmDataset:
    """Explore with on-line training (`controller.efsm.explore.online`), in the simulated
    `arena` or on the robot at `port` with its `camera` (training then runs in a worker
    process); the dataset is rewritten to `out` after every BP. `branching_points` None: until
    the stopping rule says stop, at most `max_branching_points`; a number: the chapter's
    fixed budget. Decisions by `policy` (random | balanced | directed | uncertain), seeded by
    `seed`. `view` HOST:PORT serves the live page (`controller.view`). `camera_noise`: the
    simulated camera's σ (None: the preset's). `stop_test`: the rule's test, clean | plateau
    (`controller.efsm.explore.prequential`; None: `DEFAULT_STOP_TEST`). `hidden`: the on-line
    learner's hidden units, whose predictions the stopping rule scores. `colours`: the robot
    camera's landmark colours (`exploration_rig`), the dataset's channels."""
    check_output_path(out)
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.explore.online import (
        DEFAULT_STOP_TEST,
        Learner,
        OnlineConfig,
        explore_online,
        rule_for,
    )
    from controller.efsm.explore.policies import POLICIES, make_policy
    from controller.efsm.explore.prequential import RULE_TESTS
    from controller.efsm.explore.run import dataset_meta

    if policy not in POLICIES:
        raise InputError(f"--policy {policy!r}: expected one of {', '.join(POLICIES)}")
    test = next((t for t in RULE_TESTS if t == (stop_test or DEFAULT_STOP_TEST)), None)
    if test is None:
        raise InputError(f"--stop-test {stop_test!r}: expected one of {', '.join(RULE_TESTS)}")
    agent, labeller, source = exploration_rig(arena, port, camera, speed, seed,
                                               camera_noise, colours)
    meta = dataset_meta(agent, source, seed)
    chosen = make_policy(policy, seed, SymbolScheme.from_meta(meta))
    live = None
    if view is not None:
        from controller.view.efsm import ViewedPolicy
        from controller.view.live import LiveView
        live = LiveView.for_agent(view, agent, getattr(agent.robot, "world", None), source)
        assert live.efsm is not None
        chosen = ViewedPolicy(chosen, SymbolScheme.from_meta(meta), live.efsm, live.hub)
    async with live or contextlib.nullcontext(), agent:
        result = await explore_online(
            agent, chosen, meta,
            rule_for(branching_points, max_branching_points, test),
            Learner(OnlineConfig(seed=seed, hidden=hidden), background=port is not None), out=out,
            labeller=labeller)
    return result.data


def synth_run(out: Path, branching_points: int, seed: int, noise_s: float, noise_d: float,
              miss: float) -> EfsmDataset:
    """Random-decision walk of the chapter-like hand-written EFSM, saved to `out`."""
    check_output_path(out)
    from controller.efsm.data.dataset import save_dataset
    from controller.efsm.truth.graph import chapter_graph

    data = chapter_graph().walk(branching_points, np.random.default_rng(seed),
                                source="synthetic:chapter", noise_s=noise_s, noise_d=noise_d,
                                miss=miss)
    data = data.model_copy(update={"meta": data.meta.model_copy(update={"seed": seed})})
    save_dataset(data, out)
    return data


@dataclass
class Trained:
    preprocessing: PreprocessReport
    fit: TrainResult


def train_run(data: Path, out: Path, iterations: int = 5000, hidden: int = 8,
              kind: str = "elman", seed: int = 0, min_gap: float = 0.1, members: int = 8,
              progress: bool = False,
              on_preprocessed: Callable[[PreprocessReport], None] | None = None,
              regime: str = "default", head: str = "sigmoid") -> Trained:
    """Drop re-observations closer than `min_gap`, train a `kind` network, save it to `out`.
    `regime` "chapter": `models.train.chapter_config` (members ignored). `head`: the Elman
    network's output layer (`controller.efsm.models.heads`)."""
    check_output_path(out)
    from controller.efsm.data.dataset import load_dataset
    from controller.efsm.data.preprocess import drop_reobservations
    from controller.efsm.models.modelfile import save_model
    from controller.efsm.models.train import TrainConfig, chapter_config, make_model, train

    if not 0.0 <= min_gap <= 1.0:  # also refuses NaN
        raise InputError(f"--min-gap {min_gap}: must be a normalised distance in [0, 1]")
    if kind not in ("elman", "gru"):
        raise InputError(f"--kind {kind!r}: expected elman or gru")
    if head not in HEADS or (kind == "gru" and head != "sigmoid"):
        raise InputError(f"--head {head!r}: expected one of {', '.join(HEADS)} "
                         f"(the GRU: sigmoid only)")
    try:
        config = chapter_config(seed, iterations) if regime == "chapter" else \
            TrainConfig(iterations=iterations, seed=seed, members=members,
                        keep=min(members, TrainConfig.keep))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    dataset = load_dataset(data)
    clean, report = drop_reobservations(dataset, min_gap)
    needed = min_training_points(kind, config.select_horizon)
    if len(clean) < needed:
        raise InputError(f"{data}: {len(clean)} branching point(s) after preprocessing "
                         f"(of {len(dataset)}); training {kind} needs at least {needed}")
    if on_preprocessed is not None:
        on_preprocessed(report)
    meta = dataset.meta
    model = make_model(kind, dataset.n_s, hidden, seed, head,
                       (meta.observed_level, meta.reached_level))
    fit = train(model, clean, config, progress=progress)
    save_model(model, out, clean, {"train_mse": fit.mse, "seconds": fit.seconds,
                                   "iterations": iterations, "members": len(fit.member_seeds),
                                   "selected": fit.selected,
                                   "chapter_regime": int(config.regime == "chapter")})
    return Trained(report, fit)


async def evaluate_run(model_path: Path, arena: str | None = None, graph: str = "chapter",
                       seed: int = 1, branching_points: int = 60, horizon: int = 5,
                       noise_s: float = 0.03, miss: float = 0.0,
                       progress: bool = False, max_rows: int | None = None,
                       sample_seed: int = 0, command_delay_s: float = 0.0) -> dict[str, Any]:
    """Closed-loop multi-step evaluation of all 2^horizon programs on a held-out run of `seed`:
    in the simulated `arena` against the simulator's ground truth, else against the synthetic
    `graph` ("chapter"); beyond `max_rows` (start, program) rows, programs drawn from
    `sample_seed` (`controller.efsm.evaluation.sampling`). `command_delay_s`: the simulated
    robot's (`SimRobot`), for a model explored behind a link of that latency."""
    from controller.efsm.evaluation.heldout import graph_truth, sim_evaluation
    from controller.efsm.evaluation.report import evaluation_report
    from controller.efsm.evaluation.sampling import DEFAULT_MAX_ROWS
    from controller.efsm.models.modelfile import load_model
    from controller.efsm.truth.graph import chapter_graph

    if arena is None and graph != "chapter":
        raise InputError(f"--graph {graph!r}: only 'chapter' is available")
    model, train_data, info = load_model(model_path)
    if arena is not None:
        ev = await sim_evaluation(model, train_data,
                                  lambda sd, noise: sim_truth(arena, sd, noise, command_delay_s),
                                  f"sim:{arena}", seed, horizon, branching_points,
                                  progress=progress, max_rows=max_rows or DEFAULT_MAX_ROWS,
                                  sample_seed=sample_seed)
        await ev.held.truth.agent.__aexit__(None, None, None)
        return {**ev.report, "train_info": info}
    g = chapter_graph()
    test = g.walk(branching_points, np.random.default_rng(seed), noise_s=noise_s,
                  noise_d=0.02, miss=miss)
    report = evaluation_report(model, train_data, test, graph_truth(g, test), horizon=horizon,
                               progress=progress, graph=g,
                               max_rows=max_rows or DEFAULT_MAX_ROWS, sample_seed=sample_seed)
    report["test"] = {"graph": graph, "seed": seed, "noise_s": noise_s, "miss": miss}
    return report
