"""Reactive behaviours and a registry by name (`khepera run --behaviour NAME`)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from controller.behaviours.base import (
    STOP,
    Behaviour,
    ConstantSpeed,
    Idle,
    WheelCommand,
)
from controller.behaviours.reactive import Braitenberg, WallFollow, cruise_speed_mm_s
from controller.behaviours.seeking import (
    OBSERVED_FRACTION,
    REACHED_FRACTION,
    Approach,
    FindAnother,
    FindWall,
)
from protocol.robot_model import RobotModel

BehaviourFactory = Callable[[RobotModel], Behaviour]

BEHAVIOURS: dict[str, BehaviourFactory] = {
    "braitenberg": Braitenberg,
    "wall-follow": WallFollow,
    "approach": Approach,  # red
    "approach-red": partial(Approach, colour="red"),
    "approach-green": partial(Approach, colour="green"),
    "approach-blue": partial(Approach, colour="blue"),
    "find-another": FindAnother,
    "find-wall": FindWall,
    "idle": Idle,
}

CAMERA_BEHAVIOURS = frozenset(
    {"approach", "approach-red", "approach-green", "approach-blue", "find-another"})


class UnknownBehaviour(ValueError):
    pass


def make_behaviour(name: str, model: RobotModel) -> Behaviour:
    try:
        factory = BEHAVIOURS[name]
    except KeyError:
        raise UnknownBehaviour(f"unknown behaviour {name!r}; behaviours: "
                               f"{', '.join(sorted(BEHAVIOURS))}") from None
    return factory(model)


__all__ = [
    "BEHAVIOURS", "CAMERA_BEHAVIOURS", "OBSERVED_FRACTION", "REACHED_FRACTION", "STOP",
    "Approach", "Behaviour", "BehaviourFactory", "Braitenberg", "ConstantSpeed", "FindAnother",
    "FindWall", "Idle", "UnknownBehaviour", "WallFollow", "WheelCommand", "cruise_speed_mm_s",
    "make_behaviour",
]
