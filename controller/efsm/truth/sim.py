"""Ground truth from a simulated robot: "what if" rollouts and the true EFSM graph of an arena.

At a branching point the simulator (world + firmware) and the agent are saved, a motor
program is executed through the real behaviours, the true (s, d) of each following BP is
recorded, and everything is restored. Exploring every decision from every state met this way
(breadth first) gives the arena's true EFSM graph. A state is named by what the robot saw and
where it stood: "O1sw" is object 1 *observed* with the robot to its south-west, "R3n" object 3
*reached* from the north (the compass sector of the bearing from the object to the robot).

States are *clusters* of BP positions, not the sectors themselves: fixed sectors split one
place in two when the robot stops near a sector boundary (efsm arena, seed 101: one approach
to red landed at 352° and 356°, "R1n" and "R1nw"), which made one state two with half the
data each. The sector only names a cluster; a later BP of the same object and kind joins the
nearest cluster within `StateNamer.radius_mm`.

This is simulation-only tooling by nature; it gets the simulator through a small interface
(`Snapshotable` and a pose callable) from the composition root.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from rich.progress import BarColumn, TextColumn

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.agent import AgentState, BPEvent, BranchingAgent
from controller.efsm.models.forecaster import FloatArray
from controller.efsm.truth.graph import EfsmGraph, Transition
from controller.progress import Progress

Pose3 = tuple[float, float, float]
COMPASS = ("e", "ne", "n", "nw", "w", "sw", "s", "se")


class Snapshotable(Protocol):
    def snapshot(self) -> Any: ...

    def restore(self, state: Any) -> None: ...


@dataclass(frozen=True)
class Landmark:
    id: int
    colour: str
    x: float  # mm
    y: float


@dataclass(frozen=True)
class Saved:
    sim: Any
    agent: AgentState


def state_name(event: BPEvent, pose: Pose3, landmarks: Sequence[Landmark],
               view_rad: float = math.radians(40.0)) -> str:
    """'O<id><sector>' or 'R<id><sector>' for the object the event is about: of the event's
    colour, nearest the robot; for an observation, nearest among those within `view_rad` of
    the heading when any is (with a colour repeated, the one seen need not be the nearest)."""
    same = [m for m in landmarks if m.colour == event.colour]
    if not same:
        raise ValueError(f"no landmark of colour {event.colour!r} in the arena")
    if event.kind == "observed":
        ahead = [m for m in same if abs(math.remainder(
            math.atan2(m.y - pose[1], m.x - pose[0]) - pose[2], 2 * math.pi)) <= view_rad]
        same = ahead or same
    mark = min(same, key=lambda m: math.hypot(pose[0] - m.x, pose[1] - m.y))
    bearing = math.atan2(pose[1] - mark.y, pose[0] - mark.x)
    sector = COMPASS[round(bearing / (math.pi / 4)) % 8]
    return f"{'O' if event.kind == 'observed' else 'R'}{mark.id}{sector}"


class StateNamer:
    """True state names by clustering BP positions (leader clustering, per object and kind).

    One namer is shared by every rig scored against the same graph, so that a name means the
    same place in all of them. radius_mm: a BP within this distance of a cluster's first BP
    belongs to it (efsm arena: repeated BPs of one place scatter by < 40 mm, distinct places
    of one object lie > 150 mm apart).
    """

    def __init__(self, landmarks: Sequence[Landmark], radius_mm: float = 90.0) -> None:
        if radius_mm <= 0:
            raise ValueError(f"radius_mm must be positive, got {radius_mm}")
        self.landmarks, self.radius = list(landmarks), radius_mm
        self.clusters: list[tuple[str, str, float, float]] = []  # (kind+colour, name, x, y)

    def __call__(self, event: BPEvent, pose: Pose3) -> str:
        key = f"{event.kind}:{event.colour}"
        known = self.find(event.kind, event.colour, pose)
        if known is not None:
            return known
        base = state_name(event, pose, self.landmarks)
        taken = {name for _, name, _, _ in self.clusters}
        name, i = base, 2
        while name in taken:
            name, i = f"{base}{i}", i + 1
        self.clusters.append((key, name, pose[0], pose[1]))
        return name

    def find(self, kind: str, colour: str, pose: Pose3) -> str | None:
        """The name of the known cluster this BP belongs to, or None; adds no cluster (so a
        BP of another run can be placed among the states of a graph without changing it)."""
        key = f"{kind}:{colour}"
        near = [(math.hypot(pose[0] - x, pose[1] - y), name)
                for k, name, x, y in self.clusters if k == key]
        close = [c for c in near if c[0] <= self.radius]
        return min(close)[1] if close else None


class SimGroundTruth:
    """Rollouts and the true graph for an agent on a simulated robot (drivers open)."""

    def __init__(self, agent: BranchingAgent, sim: Snapshotable, pose: Callable[[], Pose3],
                 landmarks: Sequence[Landmark], namer: StateNamer | None = None) -> None:
        self.agent, self.sim, self.pose, self.landmarks = agent, sim, pose, list(landmarks)
        self.namer = namer or StateNamer(landmarks)
        self.outputs: dict[str, tuple[float, ...]] = {}
        self.positions: dict[str, Pose3] = {}
        self.transitions: dict[tuple[str, int], Transition] = {}
        self.saved: dict[str, Saved] = {}
        self.start: str | None = None
        self.segments = 0  # simulated segments driven (a measure of cost)

    def label(self, event: BPEvent) -> tuple[str, Pose3]:
        pose = self.pose()
        return self.namer(event, pose), pose

    def save(self) -> Saved:
        return Saved(self.sim.snapshot(), self.agent.save())

    def load(self, saved: Saved) -> None:
        self.sim.restore(saved.sim)
        self.agent.load(saved.agent)

    async def rollout(self, program: Sequence[int]) -> tuple[FloatArray, list[str]]:
        """From the agent's current BP: the true (s, d) after each decision, and the states.
        The simulator and the agent are left exactly as they were."""
        here = self.save()
        rows, states = [], []
        try:
            for a in program:
                event = await self.agent.next_bp(int(a))
                self.segments += 1
                rows.append([*event.s, event.d])
                states.append(self.label(event)[0])
        finally:
            self.load(here)
        return np.array(rows, dtype=np.float64), states

    def _note(self, state: str, event: BPEvent, pose: Pose3) -> bool:
        """Remember a state's output and a saved world in it; True when it is new."""
        if state in self.outputs:
            return False
        self.outputs[state] = event.s
        self.positions[state] = pose
        self.saved[state] = self.save()
        return True

    async def explore_from_here(self, max_states: int = 80, progress: bool = False) -> None:
        """Breadth-first over both decisions from the agent's current BP; the simulator and
        the agent are restored afterwards. Adds to what is already known."""
        last = self.agent.state.last
        if last is None:
            raise RuntimeError("drive the agent to a branching point before building the graph")
        here = self.save()
        root, pose = self.label(last)
        self.start = self.start or root
        queue: deque[str] = deque()
        self._note(root, last, pose)
        if any((root, a) not in self.transitions for a in (0, 1)):
            queue.append(root)
        try:
            with Progress(TextColumn("true EFSM graph"), BarColumn(),
                          TextColumn("{task.fields[states]} states"), disable=not progress,
                          transient=True) as bar:
                task = bar.add_task("graph", total=None, states=len(self.outputs))
                while queue:
                    state = queue.popleft()
                    for a in (0, 1):
                        if (state, a) in self.transitions:
                            continue
                        self.load(self.saved[state])
                        event = await self.agent.next_bp(a)
                        self.segments += 1
                        target, tpose = self.label(event)
                        self.transitions[(state, a)] = Transition(target, event.d)
                        self._note(target, event, tpose)
                        if target not in queue and len(self.outputs) <= max_states and \
                                any((target, b) not in self.transitions for b in (0, 1)):
                            queue.append(target)
                    bar.update(task, states=len(self.outputs))
        finally:
            self.load(here)

    async def ensure(self, saved: Saved, max_states: int = 80) -> str:
        """Make sure the graph covers the state saved in `saved` (a BP of another run): explore
        from there what is unknown. Returns that state's name; leaves the simulator and the
        agent as they were."""
        here = self.save()
        try:
            self.load(saved)
            last = self.agent.state.last
            if last is None:
                raise RuntimeError("the saved agent has not reached a branching point")
            state = self.label(last)[0]
            if any((state, a) not in self.transitions for a in (0, 1)):
                await self.explore_from_here(max_states)
        finally:
            self.load(here)
        return state

    def graph(self) -> EfsmGraph:
        """The graph of what is known, closed: a state whose decisions were never explored
        (the state cap) keeps no outgoing arcs."""
        if self.start is None:
            raise RuntimeError("no graph yet: call explore_from_here first")
        return EfsmGraph(dict(self.outputs), dict(self.transitions), self.start,
                         scheme=SymbolScheme(channels=self.agent.config.features.colours))

    def complete(self) -> bool:
        return all((s, a) in self.transitions for s in self.outputs for a in (0, 1))
