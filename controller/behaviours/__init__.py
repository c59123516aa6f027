"""Reactive behaviours and a registry by name (`khepera run --behaviour NAME`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path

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
from protocol.errors import KheperaError
from protocol.palette import PALETTE_NAMES
from protocol.robot_model import RobotModel

BehaviourFactory = Callable[[RobotModel], Behaviour]
LearnedFactory = Callable[[RobotModel, Path], Behaviour]  # (robot model, trained model file)

BEHAVIOURS: dict[str, BehaviourFactory] = {
    "braitenberg": Braitenberg,
    "wall-follow": WallFollow,
    "approach": Approach,  # red
    # every landmark colour (beyond red, green, blue the camera must be configured with it:
    # `khepera run --sim ARENA` takes the arena's colours)
    **{f"approach-{c}": partial(Approach, colour=c) for c in PALETTE_NAMES},
    "find-another": FindAnother,
    "find-wall": FindWall,
    "idle": Idle,
}



def _rl(model: RobotModel, path: Path) -> Behaviour:
    # Imported on use: controller.rl builds on this package, so a top-level import is a cycle.
    from controller.rl.behaviour import RLBehaviour

    return RLBehaviour.from_file(model, path)


# Behaviours that run a trained model: they need its file (`--model`, `models.<name>`).
LEARNED_BEHAVIOURS: dict[str, LearnedFactory] = {"rl": _rl}

CAMERA_BEHAVIOURS = frozenset(
    {"approach", *(f"approach-{c}" for c in PALETTE_NAMES), "find-another", "rl"})


class UnknownBehaviour(KheperaError, ValueError):
    pass


class MissingModelFile(KheperaError, ValueError):
    """A learned behaviour was asked for without the file of its trained model."""


def behaviour_names() -> list[str]:
    return sorted({*BEHAVIOURS, *LEARNED_BEHAVIOURS})


def make_behaviour(name: str, model: RobotModel,
                   model_files: Mapping[str, str | Path | None] | None = None) -> Behaviour:
    """The behaviour called `name`. A learned one loads `model_files[name]` (a
    `controller.rl.ModelFileError`, a ValueError, if that file is damaged)."""
    if name in LEARNED_BEHAVIOURS:
        path = (model_files or {}).get(name)
        if path is None:
            raise MissingModelFile(f"behaviour {name!r} needs a trained model file "
                                   f"(--model PATH, or models.{name} in the config)")
        return LEARNED_BEHAVIOURS[name](model, Path(path))
    try:
        factory = BEHAVIOURS[name]
    except KeyError:
        raise UnknownBehaviour(f"unknown behaviour {name!r}; behaviours: "
                               f"{', '.join(behaviour_names())}") from None
    return factory(model)


__all__ = [
    "BEHAVIOURS", "CAMERA_BEHAVIOURS", "LEARNED_BEHAVIOURS", "OBSERVED_FRACTION",
    "REACHED_FRACTION", "STOP", "Approach", "Behaviour", "BehaviourFactory", "Braitenberg",
    "ConstantSpeed", "FindAnother", "FindWall", "Idle", "LearnedFactory", "MissingModelFile",
    "UnknownBehaviour", "WallFollow", "WheelCommand", "behaviour_names", "cruise_speed_mm_s",
    "make_behaviour",
]
