"""The behaviour interface: `step(observation) -> WheelCommand`, units from the `RobotModel`."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from controller.features import Observation
from protocol.robot_model import RobotModel


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Wheel speeds in protocol units (pulses per 10 ms)."""

    left: int
    right: int

    @classmethod
    def from_mm_s(cls, model: RobotModel, left: float, right: float) -> WheelCommand:
        """Rounded and clipped to ±model.max_speed."""
        return cls(model.mm_s_to_speed(left), model.mm_s_to_speed(right))


STOP = WheelCommand(0, 0)


class Behaviour(ABC):
    """A reactive behaviour. `done` turns true when a behaviour with phases has handed over to
    its last phase (it keeps driving that phase); a composer may then switch to its own."""

    name: ClassVar[str]

    def __init__(self, model: RobotModel) -> None:
        self.model = model

    @property
    def done(self) -> bool:
        return False

    @property
    def phase(self) -> str:
        return self.name

    def reset(self) -> None:
        """Forget any internal state, as if freshly built."""
        return None

    @abstractmethod
    def step(self, obs: Observation) -> WheelCommand: ...


class Idle(Behaviour):
    """Motors stopped (the `stop` command)."""

    name = "idle"

    def step(self, obs: Observation) -> WheelCommand:
        return STOP


class ConstantSpeed(Behaviour):
    """Fixed wheel speeds (the `set speed` command)."""

    name = "speed"

    def __init__(self, model: RobotModel, left: int, right: int) -> None:
        super().__init__(model)
        limit = model.max_speed
        if not (-limit <= left <= limit and -limit <= right <= limit):
            raise ValueError(f"wheel speeds ({left}, {right}) outside ±{limit}")
        self.command = WheelCommand(left, right)

    def step(self, obs: Observation) -> WheelCommand:
        return self.command
