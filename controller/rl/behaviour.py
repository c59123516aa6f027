"""The trained policy as a `Behaviour`, for `khepera run --behaviour rl --model MODEL`.

It needs the camera (cs comes from the frame); the loop must pass frames in the observation.
A chapter-mode model (cs from the simulator's colour range rays) is refused: the loop has no
such sensor, and the camera's cs is not what that model learned on.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from controller.behaviours.base import Behaviour, WheelCommand
from controller.features import Observation, normalise_proximity
from controller.rl.actions import wheel_commands
from controller.rl.model_file import load_model
from controller.rl.policy import Decision, ModularPolicy
from controller.rl.runner import ColourSourceError
from controller.rl.sensing import ColourSectors, colour_sectors
from protocol.robot_model import RobotModel


class RLBehaviour(Behaviour):
    name = "rl"

    def __init__(self, model: RobotModel, policy: ModularPolicy) -> None:
        super().__init__(model)
        self.policy = policy
        cfg = policy.config
        if cfg.cs_source != "camera":
            raise ColourSourceError("the rl behaviour computes cs from the camera; this model "
                                    f"was trained on cs_source {cfg.cs_source!r} (chapter mode): "
                                    "evaluate it with `khepera rl evaluate --sim ARENA`")
        self.commands = wheel_commands(model, cfg.forward_mm, cfg.turn_rad)
        self._sectors: ColourSectors | None = None
        self.last: Decision | None = None

    @classmethod
    def from_file(cls, model: RobotModel, path: str | Path) -> RLBehaviour:
        return cls(model, load_model(path)[0])

    def reset(self) -> None:
        self.policy.reset()
        self.last = None

    def observe(self, obs: Observation) -> Observation:
        if obs.frame is None:
            raise ValueError("the rl behaviour needs camera frames (run it with a camera)")
        cfg = self.policy.config
        width = obs.frame.shape[1]
        if self._sectors is None or self._sectors.width != width:
            self._sectors = ColourSectors(width, self.model.camera.fov_deg, cfg.colour_arc_deg)
        cs = colour_sectors(obs.frame, self._sectors, cfg.red_min, cfg.red_ratio, cfg.cs_per_pixel)
        # the policy was trained on readings / 1023: no noise floor, whatever the loop's is
        return replace(obs, norm=normalise_proximity(obs.proximity), cs=cs)

    def step(self, obs: Observation) -> WheelCommand:
        self.last = self.policy.decide(self.observe(obs))
        return WheelCommand(*self.commands[self.last.action])
