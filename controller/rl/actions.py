"""The chapter's three actions and the wheel commands that realise them on a given robot."""

from __future__ import annotations

from enum import IntEnum

from protocol.robot_model import RobotModel


class Action(IntEnum):
    LEFT = 0
    FORWARD = 1
    RIGHT = 2


N_ACTIONS = len(Action)
WheelCommand = tuple[int, int]


def wheel_commands(model: RobotModel, forward_mm: float, turn_rad: float) -> list[WheelCommand]:
    """(left, right) speeds in protocol units held for one control period, indexed by Action.

    With the `chapter-rl` preset (0.2 mm/pulse, 20 mm wheel base, 50 ms) a forward step of 5
    units and a turn of 0.5 rad are both ±5 per wheel, the chapter's (dl, dr).
    """
    per_step_mm = model.speed_unit_mm_s * model.control_period_s  # mm per unit per step
    forward = round(forward_mm / per_step_mm)
    turn = round(turn_rad * model.wheel_base_mm / 2.0 / per_step_mm)
    for name, value in (("forward", forward), ("turn", turn)):
        if not 1 <= value <= model.max_speed:
            raise ValueError(f"{name} step needs wheel speed {value}, outside 1..{model.max_speed}"
                             f" for robot {model.name!r}")
    return [(-turn, turn), (forward, forward), (turn, -turn)]
