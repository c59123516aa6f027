"""The whole EFSM job of `khepera demo`, in simulation, written to a report folder.

Explore the `efsm` arena, training the network on-line until its own prediction error says
stop (the model is the on-line learner's at that moment), evaluate it against the
simulator's ground truth (with baselines, situatedness, robustness), measure planning quality
(network and lookup table, from many start BPs to every goal), plan to the goal from a held-out
BP and execute it, drawing the path; then the reactive-learning report. With `serial_speed` the
exploration goes through `khepera sim --speed S` (a subprocess), `SerialRobot` on its pty and
`OpenCVCamera` on its MJPEG stream; ground truth needs the in-process simulator (snapshots), so
evaluation, planning quality and the executed plan stay in process. The emulator runs the world
at S × real time and the robot's `ScaledClock(S)` makes the loop's 50 ms period 50 ms of
simulated time, so the serial run sees the same dynamics as the in-process one, S times faster.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.experiments.efsm import robot_agent, sim_truth
from controller.experiments.emulator import EmulatorProcess, running_emulator
from controller.experiments.rl import rl_report

if TYPE_CHECKING:
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.explore.agent import BranchingAgent
    from controller.efsm.models.forecaster import Forecaster
    from controller.loop import LoopSummary, StepRecord

ARENA = "efsm"
#: Simulated seconds per wall second of `--via-serial`, chosen by measurement (bench/RESULTS.md,
#: "Via serial: the gap is the link's latency"): the emulator multiplies the link's wall-clock
#: latency by the speed, and beyond ~10 ms of robot time between sensing and acting the robot
#: explores a less predictable world (`bench/latency.py`). At 4 the latency is 6.4 ms at the
#: median (p99 11) with one missed deadline in 137,000; at 8 it was 18.6 ms (p99 69) and the
#: map came out 0.06-0.10 worse at h5. A full demo at 4 takes about half an hour.
SERIAL_SPEED = 4.0


@dataclass(frozen=True)
class DemoSize:
    bps: int | None  # exploration branching points; None: until the stopping rule says stop
    test: int  # held-out branching points
    starts: int  # start BPs of the planning-quality measurement
    horizon: int
    rl_steps: int  # RL exploration steps
    rl_seeds: int  # RL evaluation start poses
    max_bps: int = 400  # the stopping rule's ceiling (keeps the demo within 5 minutes)


#: the GRU baseline's training iterations (`evaluation.report.fit_baselines`)
GRU_ITERATIONS = 2000

FULL = DemoSize(bps=None, test=60, starts=20, horizon=5, rl_steps=5500, rl_seeds=3)
QUICK = DemoSize(bps=30, test=25, starts=5, horizon=4, rl_steps=1500, rl_seeds=1)


async def run_demo(out: Path, seed: int = 0, goal: str = "green-reached",
                   size: DemoSize = FULL, serial_speed: float | None = None,
                   on_stage: Callable[[str], None] = lambda text: None,
                   parallel: bool = True) -> dict[str, Any]:
    """The whole pipeline; writes `out/summary.json` (and the rest of the report) and returns
    its numbers. `on_stage(text)` announces each stage. In simulation with `parallel` the
    learning side runs in a worker process beside the test side (`demo_learn`): the same
    numbers, sooner on two cores."""
    from controller.files import write_text_atomic
    from controller.threads import compute_threads
    t0 = time.perf_counter()
    with compute_threads(1):
        numbers = await demo_pipeline(out, seed, goal, size, serial_speed, on_stage, parallel)
    numbers["seconds"] = round(time.perf_counter() - t0, 1)
    write_text_atomic(out / "summary.json", json.dumps(numbers, indent=1))
    return numbers


async def demo_pipeline(out: Path, seed: int, goal_text: str, size: DemoSize,
                        serial_speed: float | None, on_stage: Callable[[str], None],
                        parallel: bool = True) -> dict[str, Any]:
    """`run_demo` without the clock and the summary file."""
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.evaluation.heldout import scored, test_runs
    from controller.efsm.evaluation.quality import goal_symbols, planning_quality
    from controller.efsm.figures import draw_graph, draw_tree
    from controller.efsm.models.lookup import LookupTable
    from controller.experiments.demo_learn import (
        Stages,
        baselines_in_worker,
        explore_clean,
        explore_in_worker,
        rl_in_worker,
        worker,
    )
    from controller.files import write_text_atomic
    from sim_backend.arena import load_arena

    arena = load_arena(ARENA)
    out.mkdir(parents=True, exist_ok=True)
    stages = Stages()
    loop = asyncio.get_running_loop()
    rl_text = f"reactive behaviour: RBF Q-learning in e2 ({size.rl_steps} exploration steps)"
    # Through the serial link the exploration keeps real-time deadlines: nothing beside it.
    with worker(parallel and serial_speed is None) as pool:
        on_stage(f"exploring {ARENA}: " + (f"{size.bps} branching points" if size.bps else
                 f"until the map's prediction error says stop (at most {size.max_bps} BPs)")
                 + " with on-line training" + (", in a worker process" if pool else ""))
        if pool is None:
            explored = await explore_clean(out, seed, size.bps, size.max_bps, serial_speed)
        else:
            exploring = loop.run_in_executor(pool, explore_in_worker, out, seed, size.bps,
                                             size.max_bps)
            # queued behind the exploration: the worker's core, not this one, runs it
            learning_rl = loop.run_in_executor(pool, rl_in_worker, out / "rl", "e2",
                                               size.rl_steps, seed, size.rl_seeds)
        with stages.timed("test_runs"):
            on_stage("held-out run, true graph and robustness runs in the simulator")
            runs = await test_runs(lambda sd, noise: sim_truth(ARENA, sd, noise),
                                   f"sim:{ARENA}", seed + 1, size.horizon, size.test,
                                   progress=True)
        fitting = None
        if pool is None:
            on_stage(rl_text)
            with stages.timed("rl"):
                rl = await rl_report(out / "rl", "e2", size.rl_steps, seed,
                                     eval_seeds=size.rl_seeds)
        else:
            on_stage("waiting for the exploration")
            with stages.timed("waiting_for_exploration"):
                explored = await exploring
            on_stage(rl_text + ", then the baselines, in the worker")
            fitting = loop.run_in_executor(pool, baselines_in_worker, explored.clean,
                                           GRU_ITERATIONS)
        trained = explored.trained
        clean = explored.clean
        held, graph = runs.held, runs.graph
        scheme = SymbolScheme.from_meta(clean.meta)
        goals = goal_symbols(graph)
        starts = list(range(3, min(len(held.data), 3 + size.starts)))

        async def quality_of(name: str, m: Forecaster) -> dict[str, Any]:
            with stages.timed(f"planning_{name}"):
                q = await planning_quality(held.truth, m, held.data, held.saved, starts,
                                           goals, size.horizon)
            on_stage(f"  {name}: success {q['success_rate']:.2f}, median ratio "
                     f"{q['median_ratio']}")
            return q

        on_stage("planning quality (lookup table, then network)")
        q_lookup = await quality_of("lookup", LookupTable(scheme, 2).fit(clean))
        stages.add("exploration", explored.exploration["seconds"])
        stages.add("online_training", trained.train_seconds)
        model = trained.model
        quality = {"elman": await quality_of("elman", model), "lookup": q_lookup}
        files = [str(out / n) for n in ("dataset.json", "model.pt", "evaluation.json")]
        draw_graph(graph, held.truth.positions, out / "efsm_graph.png", arena)
        x = held.data.inputs()
        t_tree = min(5, len(held.data) - 1)
        draw_tree(model, x[:t_tree], x[t_tree, :4], scheme, out / "prediction_tree.png")
        files += [str(out / "efsm_graph.png"), str(out / "prediction_tree.png")]
        write_text_atomic(out / "planning.json", json.dumps(quality, indent=1))
        on_stage(f"planning to {goal_text} and executing")
        with stages.timed("plan"):
            demo_run = await execute_once(held, graph, model, scheme, goal_text, size.horizon,
                                          out / "executed_path.png", arena)
        await held.truth.agent.__aexit__(None, None, None)
        write_text_atomic(out / "plan.json", json.dumps(demo_run, indent=1))
        files += [str(out / n) for n in ("planning.json", "plan.json", "executed_path.png")]
        on_stage("evaluating against simulator ground truth")
        with stages.timed("evaluation"):
            ev = scored(model, clean, runs, size.horizon, progress=True,
                        gru_iterations=GRU_ITERATIONS,
                        baselines=None if fitting is None else await fitting)
        write_text_atomic(out / "evaluation.json", json.dumps(ev.report, indent=1))
        if pool is not None:
            with stages.timed("waiting_for_rl"):
                rl = await learning_rl
    files += [*rl["figures"], str(out / "rl" / "evaluation.json")]
    rl_numbers = {name: {k: v["mean"] for k, v in metrics.items()
                         if k in ("collisions_per_1000", "collisions_per_1000_world",
                                  "near_red_fraction")}
                  for name, metrics in rl["policies"].items()}
    rep = ev.report
    return {"preprocessing": {"before": explored.before, "after": len(clean)},
            "train_mse": trained.train_mse, "train_seconds": trained.train_seconds,
            "horizons": rep["horizons"],
            "baselines": {k: v["horizons"] for k, v in rep["baselines"].items()},
            "situatedness": rep["situatedness"]["resituated_after"],
            # null through the link: the emulator's world is not in this process to say
            "coverage": {k: rep["coverage"][k] for k in ("pairs_seen", "pairs_total",
                                                       "covered_fraction", "ceiling")}
            if serial_speed is None else None,
            "planning": {k: {"success_rate": v["success_rate"], "median_ratio": v["median_ratio"],
                             "cases": v["cases"]} for k, v in quality.items()},
            "plan": {k: demo_run[k] for k in ("program", "goal_reached", "distance",
                                               "optimal_distance", "optimal_program")},
            "exploration": explored.exploration, "via_serial": serial_speed is not None,
            "rl": rl_numbers, "parallel": pool is not None, "stage_seconds": stages.seconds,
            "files": files}


async def execute_once(held: Any, graph: Any, model: Any, scheme: SymbolScheme,
                       goal_text: str, horizon: int, png: Path, arena: Any) -> dict[str, Any]:
    """Plan to `goal_text` from the held-out run's BP 3 and drive it with re-planning; draw the
    path into `png`. The executed run, its start state and the optimal distance."""
    from controller.efsm.data.symbols import parse_goal
    from controller.efsm.evaluation.quality import optimal
    from controller.efsm.figures import draw_path
    from controller.efsm.planning.execute import execute
    goal = parse_goal(goal_text, scheme)
    t = 3
    held.truth.load(held.saved[t])
    state = held.data.points[t].state
    poses: list[tuple[float, float, float]] = []
    marks = [(*held.truth.pose()[:2], f"start {state}")]
    agent: BranchingAgent = held.truth.agent
    agent.observers = [PoseTrail(held.truth.pose, poses)]
    start = agent.state.last
    assert start is not None, "a saved held-out BP always has its event"
    run = await execute(agent, model, held.data.inputs()[:t], start, goal, horizon,
                        on_bp=lambda e: marks.append((*held.truth.pose()[:2],
                                                      scheme.symbol(e.s))))
    agent.observers = []
    best = optimal(graph, state, goal.symbol)
    draw_path(arena, poses, png, marks, title=f"plan to {goal.symbol} from {state}: "
              f"{run.program}, reached={run.goal_reached}")
    return {**run.as_dict(), "start_state": state,
            "optimal_distance": None if best is None else best[0],
            "optimal_program": None if best is None else best[1]}


class PoseTrail:
    """A step observer that appends the simulator's true pose at every control step."""

    def __init__(self, pose: Callable[[], tuple[float, float, float]],
                 poses: list[tuple[float, float, float]]) -> None:
        self.pose, self.poses = pose, poses

    def on_step(self, record: object) -> None:
        self.poses.append(self.pose())

    def on_end(self, summary: object) -> None:
        return None


class StepCount:
    """A step observer of how well the control loop kept time: steps, missed deadlines, frames
    seen twice, and the sensing-to-command latency on the loop's clock."""

    def __init__(self) -> None:
        self.steps = self.missed = self.repeated_frames = 0
        self.latencies: list[float] = []
        self._frame: object = None

    def on_step(self, record: StepRecord) -> None:
        self.steps += 1
        self.latencies.append(record.latency_s)
        # A camera that keeps up hands each frame to at most two consecutive steps.
        if record.obs.frame is not None and record.obs.frame is self._frame:
            self.repeated_frames += 1
        self._frame = record.obs.frame

    def on_end(self, summary: LoopSummary) -> None:
        self.missed += summary.missed_deadlines

    def as_dict(self) -> dict[str, Any]:
        import numpy as np

        ms = np.percentile(self.latencies, [50, 90, 99]) * 1000 if self.latencies else None
        return {"control_steps": self.steps, "missed_deadlines": self.missed,
                "repeated_frames": self.repeated_frames,
                "latency_ms": None if ms is None else
                {"p50": round(float(ms[0]), 2), "p90": round(float(ms[1]), 2),
                 "p99": round(float(ms[2]), 2)}}


def serial_agent(emu: EmulatorProcess, speed: float) -> BranchingAgent:
    """The EFSM agent on an emulator's pty and camera stream, on a `ScaledClock(speed)`."""
    assert emu.camera_url is not None, "the demo's emulator serves its camera"
    return robot_agent(emu.link, emu.camera_url, speed)


@contextlib.contextmanager
def serial_emulator(seed: int, speed: float) -> Iterator[EmulatorProcess]:
    """`khepera sim --arena efsm --speed SPEED --seed SEED` with its camera, in a temporary
    folder, stopped on leaving the block."""
    with tempfile.TemporaryDirectory() as tmp, running_emulator(
            Path(tmp), "--arena", ARENA, "--speed", f"{speed:g}", "--seed", str(seed),
            camera=True) as emu:
        yield emu
