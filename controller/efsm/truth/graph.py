"""An explicit EFSM graph: states with outputs, decisions leading to states over distances.

It serves twice: as the true map of an arena (built from simulator ground truth) and, for
tests and benchmarks, as a hand-written machine like the chapter's Figure 12 that generates
exploration data without a simulator.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from controller.efsm.data.dataset import BranchingPoint, DatasetMeta, EfsmDataset
from controller.efsm.data.symbols import SymbolScheme


@dataclass(frozen=True)
class Transition:
    target: str
    d: float  # normalised distance to the next branching point


@dataclass
class EfsmGraph:
    outputs: dict[str, tuple[float, ...]]  # state → its sensory output s
    transitions: dict[tuple[str, int], Transition]
    start: str
    scheme: SymbolScheme = field(default_factory=SymbolScheme)

    def __post_init__(self) -> None:
        if self.start not in self.outputs:
            raise ValueError(f"start state {self.start!r} is not a state")
        n_s = len(self.scheme.channels)
        for state, s in self.outputs.items():
            if len(s) != n_s:
                raise ValueError(f"state {state!r}: output has {len(s)} values, the scheme "
                                 f"{n_s} channels ({', '.join(self.scheme.channels)})")
        for (src, a), tr in self.transitions.items():
            if src not in self.outputs or tr.target not in self.outputs:
                raise ValueError(f"transition ({src!r}, {a}) → {tr.target!r}: unknown state")
            if a not in (0, 1) or not 0.0 <= tr.d <= 1.0:
                raise ValueError(f"transition ({src!r}, {a}): decision or d out of range")

    def symbol(self, state: str) -> str:
        return self.scheme.symbol(self.outputs[state])

    def rollout(self, state: str, program: Sequence[int]) -> list[tuple[str, float]]:
        """The states met and the distances travelled executing `program` from `state`."""
        out = []
        for a in program:
            tr = self.transitions[(state, int(a))]
            state = tr.target
            out.append((state, tr.d))
        return out

    def truth(self, state: str, program: Sequence[int]) -> np.ndarray:
        """(k, n_s + 1) the true (s, d) after each decision of `program`."""
        return np.array([[*self.outputs[s], d] for s, d in self.rollout(state, program)])

    def shortest(self, state: str, goal: Callable[[str], bool],
                 max_decisions: int = 64) -> tuple[float, list[int]] | None:
        """Dijkstra: least total distance to a state meeting `goal` (ties: fewer decisions)."""
        heap: list[tuple[float, int, list[int], str]] = [(0.0, 0, [], state)]
        settled: set[str] = set()
        while heap:
            dist, n, prog, s = heapq.heappop(heap)
            if n and goal(s):
                return dist, prog
            if s in settled or n >= max_decisions:
                continue
            settled.add(s)
            for a in (0, 1):
                tr = self.transitions.get((s, a))
                if tr is not None:
                    heapq.heappush(heap, (dist + tr.d, n + 1, [*prog, a], tr.target))
        return None

    def walk(self, n: int, rng: np.random.Generator, source: str = "synthetic",
             noise_s: float = 0.0, noise_d: float = 0.0, miss: float = 0.0) -> EfsmDataset:
        """Exploration with random decisions: n branching points from the start state.

        noise_s, noise_d: Gaussian noise added to what is recorded (clipped to [0, 1]);
        miss: probability that an 'observed' branching point is overlooked, i.e. the robot
        carries on with decision 0 without recording it (the chapter's "overlooked blue").
        """
        if not 0.0 <= miss < 1.0:
            raise ValueError(f"miss={miss} must be in [0, 1): at 1 no observation is recorded")
        points: list[BranchingPoint] = []
        state, d = self.start, 0.0
        while len(points) < n:
            sym = self.symbol(state)
            if points and miss > 0 and sym.endswith("o") and rng.random() < miss:
                tr = self.transitions[(state, 0)]
                state, d = tr.target, min(1.0, d + tr.d)
                continue
            a = int(rng.integers(0, 2))
            s = np.array(self.outputs[state])
            if noise_s:
                s = np.clip(s + rng.normal(0.0, noise_s, size=s.shape), 0.0, 1.0)
            dd = float(np.clip(d + rng.normal(0, noise_d), 0.0, 1.0)) if noise_d else d
            points.append(BranchingPoint(s=tuple(float(v) for v in s), d=dd, a=a,
                                         state=state))
            tr = self.transitions[(state, a)]
            state, d = tr.target, tr.d
        meta = DatasetMeta(source=source, channels=self.scheme.channels,
                           observed_level=self.scheme.observed, reached_level=self.scheme.reached,
                           symbol_tolerance=self.scheme.tolerance,
                           notes={"noise_s": noise_s, "noise_d": noise_d, "miss": miss})
        return EfsmDataset(meta=meta, points=tuple(points))


def chapter_graph(scheme: SymbolScheme | None = None) -> EfsmGraph:
    """A hand-written room like the chapter's Figure 12: 1 red, 2 green, 3 blue.

    Oi = object i observed while following the wall; Ri<x> = object i reached, <x> telling
    where from (same output, different state: the reason for context units). From the start
    (O1w) the shortest way to "green reached" is 1-1-1, as in the chapter.
    """
    sc = scheme or SymbolScheme()
    o, r = sc.observed, sc.reached
    red_o, grn_o, blu_o = (o, 0.0, 0.0), (0.0, o, 0.0), (0.0, 0.0, o)
    red_r, grn_r, blu_r = (r, 0.0, 0.0), (0.0, r, 0.0), (0.0, 0.0, r)
    outputs: dict[str, tuple[float, ...]] = {"O1w": red_o, "O3n": blu_o, "O2e": grn_o,
               "R1w": red_r, "R1s": red_r, "R3r": blu_r, "R3n": blu_r, "R3w": blu_r,
               "R2e": grn_r, "R2b": grn_r}
    t = {  # (state, decision): (next state, distance)
        ("O1w", 0): ("O3n", 0.30), ("O1w", 1): ("R1w", 0.12),
        ("O3n", 0): ("O2e", 0.35), ("O3n", 1): ("R3n", 0.12),
        ("O2e", 0): ("O1w", 0.40), ("O2e", 1): ("R2e", 0.12),
        ("R1w", 0): ("O3n", 0.42), ("R1w", 1): ("R3r", 0.25),
        ("R1s", 0): ("O3n", 0.38), ("R1s", 1): ("R2b", 0.35),
        ("R3r", 0): ("O2e", 0.30), ("R3r", 1): ("R2b", 0.28),
        ("R3n", 0): ("O2e", 0.28), ("R3n", 1): ("R1s", 0.30),
        ("R3w", 0): ("O2e", 0.25), ("R3w", 1): ("R1s", 0.28),
        ("R2e", 0): ("O1w", 0.35), ("R2e", 1): ("R3w", 0.30),
        ("R2b", 0): ("O1w", 0.32), ("R2b", 1): ("R3w", 0.33),
    }
    transitions = {k: Transition(*v) for k, v in t.items()}
    return EfsmGraph(outputs, transitions, start="O1w", scheme=sc)


class GraphForecaster:
    """The true graph as a forecaster from a known state: an oracle for planners and tests."""

    def __init__(self, graph: EfsmGraph, state: str) -> None:
        self.graph, self.state = graph, state
        self.n_s = len(graph.scheme.channels)

    def start(self, history: np.ndarray, current: np.ndarray) -> GraphRollout:
        return GraphRollout(self.graph, [self.state])


class GraphRollout:
    def __init__(self, graph: EfsmGraph, states: list[str]) -> None:
        self.graph, self.states = graph, states

    @property
    def size(self) -> int:
        return len(self.states)

    def step(self, decisions: np.ndarray) -> np.ndarray:
        out = []
        for i, a in enumerate(decisions):
            tr = self.graph.transitions[(self.states[i], int(a))]
            self.states[i] = tr.target
            out.append([*self.graph.outputs[tr.target], tr.d])
        return np.array(out, dtype=np.float64)

    def select(self, rows: np.ndarray) -> GraphRollout:
        return GraphRollout(self.graph, [self.states[int(i)] for i in rows])
