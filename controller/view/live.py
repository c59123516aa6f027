"""A live view attached to a run: the hub, its server and, in simulation, the paced clock.

`LiveView.for_loop` watches a `ControlLoop` (`khepera run`), `LiveView.for_agent` a
`BranchingAgent` (`khepera efsm explore`, `khepera plan`): either way the page is fed by a
`ViewObserver`, a `StepObserver` beside the recording and the MQTT telemetry, so it sees the
loop's own per-step record. In process the simulator's clock is wrapped in a `PacedClock`
(real time by default; the page sets the speed, pauses and steps). Use `async with` around
the run; the URL goes to `announce` (stderr by default) once the server listens.
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from controller.loop import ControlLoop, LoopSummary, StepRecord
from controller.view.hub import Builder, Hub
from controller.view.server import Controls, ViewServer, parse_view
from controller.view.sim import LoopControls, PacedClock
from controller.view.state import EfsmPanel, Json, frame_json, rl_json, scene, step_json

if TYPE_CHECKING:
    from controller.efsm.explore.agent import BranchingAgent
    from drivers.base import Frame
    from protocol.robot_model import RobotModel
    from sim_backend.emulator import Emulator
    from sim_backend.world import World

Pose3 = tuple[float, float, float]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def step_snapshot(record: StepRecord, pose: Pose3 | None, decision: Any = None,
                  frame: Frame | None = None, pose_kind: str = "true") -> Builder:
    """The page's snapshot of one step, built when a page asks: the step with `pose` (of
    `pose_kind`; None: the record's odometry), the camera frame (`frame`, else the
    observation's) and an RL decision's Q-values if there is one."""

    def build() -> Json:
        out = step_json(record, pose, pose_kind)
        out["frame"] = frame_json(frame if frame is not None else record.obs.frame)
        if (rl := rl_json(decision)) is not None:
            out["rl"] = rl
        return out

    return build


class ViewObserver:
    """Publishes each control step to the hub (a reference now, JSON when a page asks)."""

    def __init__(self, hub: Hub, true_pose: Callable[[], Pose3] | None = None,
                 behaviour: Callable[[], Any] | None = None) -> None:
        self.hub, self.true_pose, self.behaviour = hub, true_pose, behaviour
        self.muted = False
        self.ended: str | None = None

    def on_step(self, record: StepRecord) -> None:
        if self.muted:
            return
        pose = self.true_pose() if self.true_pose is not None else None
        decision = getattr(self.behaviour(), "last", None) if self.behaviour else None
        self.ended = None
        self.hub.publish(step_snapshot(record, pose, decision))

    def on_end(self, summary: LoopSummary) -> None:
        if not self.muted:
            self.ended = summary.reason
            self.hub.touch()


class LiveView:
    """One robot's hub served at `address` (HOST:PORT). `async with` around the run."""

    def __init__(self, address: str, model: RobotModel, world: World | None, source: str,
                 announce: Callable[[str], None] = _stderr) -> None:
        host, port = parse_view(address)
        self.world = world
        self.hub = Hub(scene(model, world.arena if world is not None else None, source,
                             "true" if world is not None else "odometry",
                             controls=world is not None))
        self.clock: PacedClock | None = None
        self.observer = ViewObserver(self.hub, (lambda: world.pose) if world else None)
        self.hub.panels["loop"] = lambda: ({"ended": self.observer.ended}
                                           if self.observer.ended else None)
        self.efsm: EfsmPanel | None = None
        self.note: str | None = None  # shown above everything (e.g. what is not shown)
        self.hub.panels["note"] = lambda: self.note
        self.server = ViewServer({"": self.hub}, host, port)
        self.announce = announce

    def _pace(self, inner: Any) -> PacedClock:
        assert self.world is not None
        self.clock = PacedClock(inner)
        self.hub.panels["sim"] = self.clock.state
        controls: Controls = LoopControls(self.clock, self.world)
        self.server.controls = controls
        return self.clock

    @classmethod
    def for_loop(cls, address: str, loop: ControlLoop, world: World | None, source: str,
                 announce: Callable[[str], None] = _stderr) -> LiveView:
        """Watch `loop` (add the observer after the loop's observers are final)."""
        view = cls(address, loop.robot.model, world, source, announce)
        view.observer.behaviour = lambda: loop.behaviour
        loop.observers.append(view.observer)
        if world is not None:
            loop.clock = view._pace(loop.clock)
            assert view.clock is not None
            view.clock.released = lambda: loop.stopping
        return view

    @classmethod
    def for_agent(cls, address: str, agent: BranchingAgent, world: World | None, source: str,
                  announce: Callable[[str], None] = _stderr) -> LiveView:
        view = cls(address, agent.robot.model, world, source, announce)
        agent.observers.append(view.observer)
        if world is not None:
            agent.clock = view._pace(agent.clock or agent.robot.clock)
        view.efsm = EfsmPanel()
        view.hub.panels["efsm"] = view.efsm.as_json
        return view

    @contextmanager
    def muted(self) -> Iterator[None]:
        """Neither shown nor paced: the simulator's "what if" rollouts (they teleport)."""
        self.observer.muted = True
        if self.clock is not None:
            self.clock.muted = True
        self.note = "the simulator is trying what-ifs for the ground truth (not shown)"
        self.hub.touch()
        try:
            yield
        finally:
            self.note = None
            self.observer.muted = False
            if self.clock is not None:
                self.clock.muted = False

    async def __aenter__(self) -> LiveView:
        url = await self.server.start()
        self.announce(f"view: {url}")
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.server.close()


class EmulatorView:
    """The page of `khepera sim`: the emulator's world polled (`sim.emulator_snapshots`),
    with pause, step, speed and placing. Start it after the emulator; `async with`."""

    def __init__(self, address: str, emulator: Emulator, source: str) -> None:
        from controller.view.sim import EmulatorControls

        host, port = parse_view(address)
        world: Any = emulator.firmware.world
        self.emulator = emulator
        self.hub = Hub(scene(emulator.firmware.model, world.arena, source, "true",
                             controls=True))
        # A control publishes the world as it is now: re-sending the last polled snapshot would
        # show "paused" beside a pose from before the pause, and the next poll would move it.
        controls = EmulatorControls(emulator, on_change=self._publish_now)
        self.hub.panels["sim"] = controls.state
        self.server = ViewServer({"": self.hub}, host, port, controls)
        self._task: asyncio.Task[None] | None = None

    def _publish_now(self) -> None:
        from controller.view.sim import emulator_snapshot

        snapshot = emulator_snapshot(self.emulator, self.hub.version + 1)
        self.hub.publish(lambda: snapshot)

    async def start(self) -> str:
        from controller.view.sim import emulator_snapshots

        url = await self.server.start()
        self._task = asyncio.create_task(emulator_snapshots(self.emulator, self.hub))
        return url

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
        await self.server.close()
