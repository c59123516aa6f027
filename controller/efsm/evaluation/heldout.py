"""Evaluation on a held-out simulated exploration against the simulator's ground truth.

The held-out run saves the simulator at every recorded BP; the true EFSM graph is completed
from each of them, and the truth of a program from BP t is the graph's rollout from the true
state of t. Robustness runs (camera noise raised; 10 % of observations missed) are scored
against the same graph, from their starts whose state the graph knows.
"""

from __future__ import annotations

import copy
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import by_place
from controller.efsm.evaluation.evaluate import GroundTruth, program_errors
from controller.efsm.evaluation.report import Baselines, evaluation_report
from controller.efsm.evaluation.sampling import DEFAULT_MAX_ROWS, add_intervals, choose_rows
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.efsm.models.forecaster import Forecaster, IntArray
from controller.efsm.truth.graph import EfsmGraph
from controller.efsm.truth.sim import Saved, SimGroundTruth, StateNamer

#: (seed, camera noise σ or None for the preset's) → a ground-truth rig, drivers not yet open.
TruthFactory = Callable[[int, float | None], SimGroundTruth]


@dataclass
class HeldOut:
    truth: SimGroundTruth
    data: EfsmDataset
    saved: list[Saved] = field(default_factory=list)


async def held_out_run(truth: SimGroundTruth, n: int, seed: int, source: str,
                       miss: float = 0.0, progress: bool = False) -> HeldOut:
    """n BPs with random decisions (from `seed`), the simulator saved at each; drivers open."""
    saved: list[Saved] = []
    data = await explore(truth.agent, n, random_decider(np.random.default_rng(seed)),
                         dataset_meta(truth.agent, source, seed, miss=miss),
                         labeller=truth.label, on_point=lambda i, e: saved.append(truth.save()),
                         miss=miss, miss_rng=np.random.default_rng(seed + 7919),
                         progress=progress)
    return HeldOut(truth, data, saved)


async def complete_graph(held: HeldOut, progress: bool = False) -> EfsmGraph:
    for s in held.saved:
        if held.truth.start is None:
            held.truth.load(s)
            await held.truth.explore_from_here(progress=progress)
        await held.truth.ensure(s)
    return held.truth.graph()


def graph_truth(graph: EfsmGraph, data: EfsmDataset) -> GroundTruth:
    """The truth of programs from BP t: the graph's rollout from t's recorded state, all
    programs one step at a time through integer tables (a Python walk per program cost
    seconds at horizon 10). KeyError, as `EfsmGraph.rollout`, where a program leaves the
    graph's known arcs."""
    names = sorted(graph.outputs)
    index = {q: i for i, q in enumerate(names)}
    nxt = np.full((len(names), 2), -1, dtype=np.int64)
    dist = np.zeros((len(names), 2))
    for (q, a), tr in graph.transitions.items():
        nxt[index[q], a], dist[index[q], a] = index[tr.target], tr.d
    outputs = np.array([graph.outputs[q] for q in names], dtype=np.float64)

    def truth(t: int, programs: IntArray) -> np.ndarray:
        state = data.points[t].state or ""
        if state not in index:
            raise KeyError(state)
        progs = np.asarray(programs, dtype=np.int64)
        at = np.full(len(progs), index[state], dtype=np.int64)
        out = np.empty((*progs.shape, outputs.shape[1] + 1))
        for j in range(progs.shape[1]):
            a = progs[:, j]
            to = nxt[at, a]
            if (to < 0).any():
                i = int(np.argmax(to < 0))
                raise KeyError((names[at[i]], int(a[i])))
            out[:, j, :-1], out[:, j, -1] = outputs[to], dist[at, a]
            at = to
        return out
    return truth


def known_starts(graph: EfsmGraph, data: EfsmDataset, horizon: int, warmup: int) -> list[int]:
    """Starts from which every program of the horizon can be rolled out on the graph: those
    whose state, and every state reachable from it in fewer than `horizon` decisions, has
    both arcs (a breadth-first search, not 2^horizon rollouts)."""
    whole = {q for q in graph.outputs if all((q, a) in graph.transitions for a in (0, 1))}
    ok = []
    for t in range(warmup, len(data)):
        frontier = {data.points[t].state or ""}
        seen: set[str] = set()
        for _ in range(horizon):
            if not frontier <= whole:
                break
            seen |= frontier
            frontier = {graph.transitions[(q, a)].target for q in frontier
                        for a in (0, 1)} - seen
        else:
            ok.append(t)
    return ok


@dataclass
class Evaluation:
    report: dict[str, Any]
    held: HeldOut
    graph: EfsmGraph


@dataclass
class Robustness:
    """A robustness run: its settings for the report, its data, the starts the graph knows."""

    settings: dict[str, float]
    data: EfsmDataset
    starts: list[int]


@dataclass
class TestRuns:
    """The simulated part of an evaluation, which no model enters (so it can run while the
    model is still being trained): the held-out run, the true graph, the robustness runs.

    `namer` is a copy of the graph's state namer as it was when the graph was complete: the
    robustness runs share the live one and add clusters to it, which must not move where
    training BPs are placed among the graph's states."""

    held: HeldOut
    graph: EfsmGraph
    starts: list[int]
    namer: StateNamer
    robustness: dict[str, Robustness]
    test: dict[str, Any]


async def _opened(factory: TruthFactory, seed: int, noise: float | None,
                  body: Callable[[SimGroundTruth], Awaitable[Any]],
                  namer: StateNamer | None = None) -> Any:
    truth = factory(seed, noise)
    if namer is not None:
        truth.namer = namer  # names must mean the same places as in the graph scored against
    async with truth.agent:
        return await body(truth)


async def test_runs(factory: TruthFactory, source: str, seed: int, horizon: int = 5,
                    n: int = 60, noise_sigma: float = 16.0, miss: float = 0.1,
                    warmup: int = 3, progress: bool = False) -> TestRuns:
    """Held-out run of `seed`, its true graph and the robustness runs (camera noise raised,
    observations missed). The main rig's drivers stay open in `held` (for planning)."""
    truth = factory(seed, None)
    await truth.agent.__aenter__()
    held = await held_out_run(truth, n, seed, source, progress=progress)
    graph = await complete_graph(held, progress)
    starts = known_starts(graph, held.data, horizon, warmup)
    namer = copy.deepcopy(truth.namer)
    test = {"source": source, "seed": seed, "branching_points": n,
            "graph_states": len(graph.outputs), "graph_complete": truth.complete(),
            "starts_known": len(starts), "segments_simulated": truth.segments}

    async def robust(noise: float | None, p_miss: float, rseed: int) -> tuple[EfsmDataset,
                                                                               list[int]]:
        async def body(t: SimGroundTruth) -> tuple[EfsmDataset, list[int]]:
            h = await held_out_run(t, n, rseed, source, miss=p_miss, progress=progress)
            return h.data, known_starts(graph, h.data, horizon, warmup)
        got: tuple[EfsmDataset, list[int]] = await _opened(factory, rseed, noise, body,
                                                           truth.namer)
        return got

    robustness = {
        "camera_noise": Robustness({"sigma": noise_sigma},
                                   *await robust(noise_sigma, 0.0, seed + 1000)),
        "missed_observations": Robustness({"p": miss}, *await robust(None, miss, seed + 2000)),
    }
    return TestRuns(held, graph, starts, namer, robustness, test)


def scored(model: Forecaster, train_data: EfsmDataset, runs: TestRuns, horizon: int = 5,
           warmup: int = 3, progress: bool = False, gru_iterations: int = 2000,
           baselines: Baselines | None = None, max_rows: int = DEFAULT_MAX_ROWS,
           sample_seed: int = 0) -> Evaluation:
    """The issue-6 report of `model` on `runs`, with the robustness runs' metrics (scored on
    the same programs as the main run; `max_rows`, `sample_seed`: see `evaluation_report`);
    `baselines` fitted beforehand (`report.fit_baselines`) or here."""
    scheme = SymbolScheme.from_meta(train_data.meta)
    held, graph = runs.held, runs.graph
    report = evaluation_report(model, train_data, held.data,  # type: ignore[arg-type]
                               graph_truth(graph, held.data), horizon=horizon, warmup=warmup,
                               progress=progress, gru_iterations=gru_iterations, graph=graph,
                               locate=by_place(runs.namer, scheme), baselines=baselines,
                               max_rows=max_rows, sample_seed=sample_seed)
    programs = choose_rows(list(range(warmup, len(held.data))), horizon, max_rows,
                           sample_seed).programs

    def robust(r: Robustness) -> dict[str, Any]:
        if not r.starts:
            return {}
        err = program_errors(model, r.data, graph_truth(graph, r.data), horizon, r.starts,
                             scheme, programs)
        return add_intervals(err.metrics(), err.hits, len(r.starts), sample_seed)

    report["robustness"] = {
        name: {**r.settings, "starts": len(r.starts), "horizons": robust(r)}
        for name, r in runs.robustness.items()}
    report["test"] = dict(runs.test)
    return Evaluation(report, held, graph)


async def sim_evaluation(model: Forecaster, train_data: EfsmDataset, factory: TruthFactory,
                         source: str, seed: int, horizon: int = 5, n: int = 60,
                         noise_sigma: float = 16.0, miss: float = 0.1, warmup: int = 3,
                         progress: bool = False, gru_iterations: int = 2000,
                         max_rows: int = DEFAULT_MAX_ROWS, sample_seed: int = 0) -> Evaluation:
    """The issue-6 report on a held-out run of `seed`, plus robustness runs (scored on the
    same programs as the main run; `max_rows`, `sample_seed`: see `evaluation_report`).

    The main rig's drivers stay open in the returned `held` (for planning from its BPs)."""
    runs = await test_runs(factory, source, seed, horizon, n, noise_sigma, miss, warmup,
                           progress)
    return scored(model, train_data, runs, horizon, warmup, progress, gru_iterations,
                  max_rows=max_rows, sample_seed=sample_seed)


def symbol_names(graph: EfsmGraph) -> Sequence[str]:
    return sorted({graph.symbol(s) for s in graph.outputs})
