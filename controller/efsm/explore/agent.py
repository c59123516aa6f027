"""The branching-point agent: right-wall following with a binary decision at every BP.

Decisions (the chapter's): at an *observed* BP 0 keeps following the wall, 1 approaches the
object; at a *reached* BP 0 finds the wall (turn right, Braitenberg, follow), 1 finds another
object (turn left until one is observed, approach it). The agent drives one *segment* at a
time — from one BP to the next — through the ordinary `ControlLoop`, so it runs unchanged on
any `Robot` + `Camera`; the robot halts at each BP while the decision is taken (planning
takes time on a real robot too), and every segment ends with the loop's stop.

The distance d of a BP is the path length from the encoders since the previous BP (the
loop's odometry, through the `RobotModel`), divided by `d_max_mm` and capped at 1.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Literal

from controller.behaviours import STOP, Approach, Behaviour, FindAnother, FindWall
from controller.behaviours.base import WheelCommand
from controller.efsm.explore.detector import BranchingDetector, DetectorConfig, intensity
from controller.efsm.explore.follow import GuardedFollow
from controller.features import FeatureConfig, Observation
from controller.loop import ControlLoop, StepObserver
from drivers.base import Camera, Clock, Robot
from protocol.errors import KheperaError
from protocol.robot_model import RobotModel

Kind = Literal["observed", "reached"]


class BranchingTimeout(KheperaError, RuntimeError):
    """No branching point within the segment's time budget."""


@dataclass(frozen=True)
class AgentConfig:
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    d_max_mm: float = 3500.0  # d = path length / d_max_mm, capped at 1
    max_segment_s: float = 400.0  # on the loop's clock; a lap of the efsm room takes ~110 s
    #: the object of the previous BP seen again within this path length is the same sighting
    #: (its pixel count dips as the robot drives past): the chapter's re-observations.
    refractory_mm: float = 300.0
    #: the camera's colours and rules: BPs are of these colours, s has one value per colour
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        if self.d_max_mm <= 0 or self.max_segment_s <= 0:
            raise ValueError(f"d_max_mm and max_segment_s must be positive: {self}")


@dataclass(frozen=True)
class BPEvent:
    """A branching point as the robot saw it."""

    kind: Kind
    colour: str
    s: tuple[float, ...]  # one per camera colour, in [0, 1], see `detector.intensity`
    distance_mm: float  # path length since the previous BP
    d: float  # normalised, in [0, 1]
    steps: int  # control steps of the segment


@dataclass
class AgentState:
    """What the agent carries from one segment to the next (saved with the world for rollouts)."""

    last: BPEvent | None = None
    disarmed: set[str] = field(default_factory=set)


class SegmentBehaviour(Behaviour):
    """Drives the behaviour a decision calls for and watches the camera for the next BP."""

    name = "efsm-segment"

    def __init__(self, model: RobotModel, detector: BranchingDetector,
                 last: BPEvent | None, decision: int | None, refractory_mm: float = 0.0
                 ) -> None:
        super().__init__(model)
        self.detector, self.refractory = detector, refractory_mm
        self.last_colour = last.colour if last is not None else None
        self.event: tuple[Kind, str, tuple[float, ...], float] | None = None
        self.mode, self.inner = self._choose(last, decision)

    def _choose(self, last: BPEvent | None, decision: int | None) -> tuple[str, Behaviour]:
        m = self.model
        if last is None or (last.kind == "observed" and decision == 0):
            return "follow", GuardedFollow(m)
        if decision not in (0, 1):
            raise ValueError(f"decision at a {last.kind} BP must be 0 or 1, got {decision!r}")
        self.target = last.colour
        if last.kind == "observed":
            return "approach", Approach(m, colour=last.colour)
        if decision == 0:
            return "find-wall", FindWall(m)
        return "find-another", FindAnother(m, exclude=last.colour)

    @property
    def phase(self) -> str:
        return f"{self.mode}:{self.inner.phase}"

    def step(self, obs: Observation) -> WheelCommand:
        if self.event is not None:
            return STOP
        cam = obs.camera
        if cam is None:
            raise RuntimeError("the EFSM agent needs a camera")
        self.detector.update(cam)
        found: tuple[Kind, str | None]
        if self.mode == "approach":
            found = ("reached", self.detector.reached(cam, frozenset({self.target})))
        elif self.mode == "find-another":
            found = ("reached", self.detector.reached(
                cam, frozenset(c for c in cam.blobs if c != self.target)))
        else:
            if self.mode == "find-wall" and self.inner.done:
                # Following from here on, with the guard against orbiting an object.
                self.mode, self.inner = "follow", GuardedFollow(self.model)
            seen = self.detector.observed(cam) if self.mode == "follow" else None
            if seen is not None and seen == self.last_colour and \
                    obs.distance_mm < self.refractory:
                self.detector.disarm(seen)
                seen = None
            found = ("observed", seen)
        kind, colour = found
        if colour is not None:
            self.event = (kind, colour, intensity(cam, self.detector.config), obs.distance_mm)
            return STOP
        return self.inner.step(obs)


class BranchingAgent:
    """One robot, one camera, BP by BP. Open it (async with) before `next_bp`."""

    def __init__(self, robot: Robot, camera: Camera, config: AgentConfig | None = None,
                 period: float | None = None, clock: Clock | None = None) -> None:
        self.robot, self.camera = robot, camera
        self.config = config or AgentConfig()
        self.period, self.clock = period, clock
        self.state = AgentState()
        self.observers: list[StepObserver] = []  # also told of every control step

    async def __aenter__(self) -> BranchingAgent:
        await self.robot.open()
        try:
            await self.camera.open()
        except BaseException:
            await self.robot.close()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        try:
            await self.robot.stop()
        finally:
            try:
                await self.camera.close()
            finally:
                await self.robot.close()

    def save(self) -> AgentState:
        return copy.deepcopy(self.state)

    def load(self, state: AgentState) -> None:
        self.state = copy.deepcopy(state)

    async def next_bp(self, decision: int | None = None) -> BPEvent:
        """Execute `decision` at the last BP (None before the first) up to the next BP."""
        st = self.state
        detector = BranchingDetector(self.config.detector, set(st.disarmed))
        if st.last is not None:
            detector.disarm(st.last.colour)  # it is in view now: one BP per sighting
        behaviour = SegmentBehaviour(self.robot.model, detector, st.last, decision,
                                     self.config.refractory_mm)
        loop = ControlLoop(self.robot, behaviour, camera=self.camera, period=self.period,
                           clock=self.clock, open_drivers=False, features=self.config.features)
        loop.observers += [*self.observers, _StopAt(behaviour, loop)]
        summary = await loop.run(duration=self.config.max_segment_s)
        if behaviour.event is None:
            raise BranchingTimeout(
                f"no branching point within {self.config.max_segment_s:.0f} s of "
                f"{behaviour.mode} ({summary.steps} steps, {summary.distance_mm:.0f} mm)")
        kind, colour, s, dist = behaviour.event
        event = BPEvent(kind, colour, s, dist, min(1.0, dist / self.config.d_max_mm),
                        summary.steps)
        detector.disarm(colour)
        self.state = AgentState(event, set(detector.disarmed))
        return event


class _StopAt:
    """Ends the loop once the segment behaviour has found its BP."""

    def __init__(self, behaviour: SegmentBehaviour, loop: ControlLoop) -> None:
        self.behaviour, self.loop = behaviour, loop

    def on_step(self, record: object) -> None:
        if self.behaviour.event is not None:
            self.loop.request_stop()

    def on_end(self, summary: object) -> None:
        return None
