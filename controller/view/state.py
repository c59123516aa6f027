"""What the page is sent: the scene once per connection, then one snapshot per update (JSON).

The scene is what does not change during a run: the arena's walls and objects with their
colours, the robot's body radius and IR sensor poses, which pose the page shows ("true" in
simulation, "odometry" on hardware) and whether the simulator takes controls. A snapshot is
built from the control loop's own per-step record (`controller.loop.StepRecord`, the same one
the recording and the MQTT telemetry use), plus what hooks add: the EFSM's branching points and
plan (`EfsmPanel`), an RL behaviour's Q-values, the simulator's clock and pause state.

Building a snapshot costs a few dict entries; the camera frame is encoded only when a page
asks for the snapshot, and then once for all pages (`Hub`).
"""

from __future__ import annotations

import base64
import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from controller.loop import StepRecord
    from protocol.robot_model import RobotModel
    from sim_backend.arena import Arena

Json = dict[str, Any]
MAX_BPS_SHOWN = 40  # branching points listed on the page (the newest)


def scene(model: RobotModel, arena: Arena | None, source: str, pose_kind: str,
          controls: bool = False, robot_id: str | None = None) -> Json:
    """The static part of the page. `arena` None (hardware): the page scales to the trail."""
    out: Json = {
        "type": "scene", "source": source, "pose_kind": pose_kind, "controls": controls,
        "robot_id": robot_id,
        "robot": {"name": model.name, "radius": model.body_radius_mm,
                  "period": model.control_period_s,
                  "ir": [[s.x_mm, s.y_mm, s.angle_deg] for s in model.ir_sensors]},
        "arena": None,
    }
    if arena is not None:
        out["arena"] = {
            "name": arena.name, "bounds": list(arena.bounds()),
            "walls": [[w.x1, w.y1, w.x2, w.y2] for w in arena.walls],
            "objects": [{"x": o.x, "y": o.y, "r": o.radius, "colour": list(o.colour),
                         "name": o.name or str(o.id)} for o in arena.objects],
        }
    return out


def frame_json(frame: np.ndarray[Any, Any] | None) -> Json | None:
    """An RGB frame as base64 of its raw bytes; the page copies it into an ImageData."""
    if frame is None:
        return None
    rgb = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
    return {"w": int(rgb.shape[1]), "h": int(rgb.shape[0]),
            "rgb": base64.b64encode(rgb.tobytes()).decode("ascii")}


def step_json(record: StepRecord, pose: tuple[float, float, float] | None,
              pose_kind: str = "true") -> Json:
    """One control step. `pose` (the simulator's, of `pose_kind`) is drawn; without it, the
    record's odometry is."""
    obs = record.obs
    odo = [obs.pose.x, obs.pose.y, obs.pose.theta]
    out: Json = {
        "type": "step", "t": obs.time, "step": obs.step,
        "pose": list(pose) if pose is not None else odo,
        "pose_kind": pose_kind if pose is not None else "odometry", "odometry": odo,
        "ir": list(obs.proximity), "encoders": list(obs.encoders),
        "command": [record.command.left, record.command.right],
        "behaviour": record.behaviour, "phase": record.phase, "missed": record.missed,
        "failed": record.failed, "distance_mm": obs.distance_mm,
    }
    if obs.camera is not None:
        out["blobs"] = {c: {"count": b.count, "cx": _finite(b.cx), "cy": _finite(b.cy)}
                        for c, b in obs.camera.blobs.items()}
    return out


def rl_json(decision: Any) -> Json | None:
    """An RL behaviour's last decision (`controller.rl.policy.Decision`), duck-typed so the
    view does not import the RL policy (only its action names)."""
    if decision is None or not hasattr(decision, "q"):
        return None
    from controller.rl.actions import Action  # the page names the actions in their order

    return {"action": int(decision.action), "actions": [a.name.lower() for a in Action],
            "q": _floats(decision.q),
            "q_c": _floats(decision.q_c), "q_a": _floats(decision.q_a),
            "act_c": float(decision.act_c), "act_a": float(decision.act_a)}


@dataclass
class EfsmPanel:
    """The EFSM side of the page: branching points so far with their symbols and decisions,
    the current plan with its predicted outputs, mispredictions and re-plans."""

    bps: deque[Json] = field(default_factory=lambda: deque(maxlen=MAX_BPS_SHOWN))
    count: int = 0
    program: list[int] = field(default_factory=list)
    predicted: list[Json] = field(default_factory=list)
    goal: str | None = None
    replans: int = 0
    mispredictions: int = 0
    plans: int = 0

    def bp(self, kind: str, symbol: str, d: float, decision: int | None = None,
           predicted: Json | None = None, mispredicted: bool | None = None) -> None:
        """A branching point reached; its decision comes later (`decided`)."""
        self.count += 1
        entry: Json = {"n": self.count, "kind": kind, "symbol": symbol, "d": round(d, 4),
                       "decision": decision}
        if predicted is not None:
            entry["predicted"] = predicted
        if mispredicted is not None:
            entry["mispredicted"] = mispredicted
            self.mispredictions += int(mispredicted)
        self.bps.append(entry)

    def decided(self, decision: int) -> None:
        if self.bps:
            self.bps[-1]["decision"] = decision

    def plan(self, program: list[int], predicted: list[Json]) -> None:
        if self.plans:
            self.replans += 1
        self.plans += 1
        self.program, self.predicted = list(program), list(predicted)

    def as_json(self) -> Json:
        return {"bps": list(self.bps), "count": self.count, "program": self.program,
                "predicted": self.predicted, "goal": self.goal, "replans": self.replans,
                "mispredictions": self.mispredictions}


def _floats(values: Any) -> list[float]:
    return [round(float(v), 5) for v in np.asarray(values).ravel()]


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
