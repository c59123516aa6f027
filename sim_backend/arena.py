"""Arenas as data: walls, coloured cylinders, lamps and a start pose, validated by pydantic.

Units are the robot preset's (mm for `khepera2`/`khepera1`, the chapter's "units" for
`chapter-rl`). Angles in files are degrees, counter-clockwise, 0 = +x. Shipped arenas live in
`sim_backend/arenas/NAME.json`; `load_arena` also reads a file a user wrote, and every error names
the offending field (e.g. ``objects[1].radius: Input should be greater than 0``).

Every number must be finite and within a sane range: coordinates within ±`MAX_COORD` (100 m),
sizes (radius, height, wall height) at most `MAX_SIZE` (10 m), the heading within ±360°. The start
pose must leave the robot's body free: inside the walls' bounding box, off every wall and post
(checked with the body radius of the arena's robot preset; `check_start` for another robot).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from protocol.datafiles import read_named_json, validation_message
from protocol.errors import KheperaError
from protocol.palette import PALETTE
from protocol.robot_model import PRESETS, RobotModelError, load_robot_model

ARENA_VERSION = 1
SHIPPED_ARENAS = ("default", "e1", "e2", "efsm", "chapter")
MAX_COORD = 100_000.0  # 100 m in mm: far beyond any table a Khepera drives on
MAX_SIZE = 10_000.0

RGB = tuple[int, int, int]
#: the ten landmark colours (`protocol.palette`: red, orange, yellow, …, magenta), then greys
NAMED_COLOURS: dict[str, RGB] = {
    **{c.name: c.rgb for c in PALETTE},
    "white": (240, 240, 240),
    "grey": (140, 140, 140),
    "black": (30, 30, 30),
}


def _colour(value: object) -> object:
    """Accept a colour name from NAMED_COLOURS or an [r, g, b] list of 0..255."""
    if isinstance(value, str):
        if value.lower() not in NAMED_COLOURS:
            raise ValueError(f"unknown colour name {value!r}; use one of "
                             f"{', '.join(NAMED_COLOURS)} or [r, g, b]")
        return NAMED_COLOURS[value.lower()]
    return value


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _coord() -> float:
    return Field(ge=-MAX_COORD, le=MAX_COORD)  # type: ignore[no-any-return]


class Wall(_Strict):
    """A wall segment from (x1, y1) to (x2, y2)."""

    x1: float = _coord()
    y1: float = _coord()
    x2: float = _coord()
    y2: float = _coord()
    reflectivity: float = Field(default=1.0, ge=0, le=2, description="IR factor, white = 1")

    @model_validator(mode="after")
    def _not_a_point(self) -> Wall:
        if math.hypot(self.x2 - self.x1, self.y2 - self.y1) <= 0:
            raise ValueError("wall has zero length")
        return self


class ArenaObject(_Strict):
    """A coloured cylinder standing on the floor."""

    id: int = Field(ge=0)
    name: str = ""
    x: float = _coord()
    y: float = _coord()
    radius: float = Field(gt=0, le=MAX_SIZE)
    height: float = Field(gt=0, le=MAX_SIZE)
    colour: tuple[int, int, int]
    reflectivity: float = Field(default=1.0, ge=0, le=2, description="IR factor, white = 1")

    @field_validator("colour", mode="before")
    @classmethod
    def _named(cls, value: object) -> object:
        return _colour(value)

    @field_validator("colour")
    @classmethod
    def _rgb_range(cls, value: RGB) -> RGB:
        if any(not 0 <= c <= 255 for c in value):
            raise ValueError("colour components must be within 0..255")
        return value

    @property
    def is_red(self) -> bool:
        """What the chapter's colour range sensors respond to."""
        r, g, b = self.colour
        return r >= 128 and r >= 2 * max(g, b)


class Lamp(_Strict):
    """A light source: ambient readings facing it drop by up to `strength` (0..500)."""

    x: float = _coord()
    y: float = _coord()
    strength: float = Field(default=400.0, gt=0, le=500)
    reach: float = Field(default=150.0, gt=0, le=MAX_COORD,
                         description="distance at which the drop halves")


class StartPose(_Strict):
    x: float = _coord()
    y: float = _coord()
    theta_deg: float = Field(default=0.0, ge=-360, le=360)

    @property
    def theta(self) -> float:
        return math.radians(self.theta_deg)


class Arena(_Strict):
    version: Literal[1]
    name: str
    robot: str = Field(description="default robot preset name (or preset file)")
    wall_height: float = Field(default=50.0, gt=0, le=MAX_SIZE)
    wall_colour: tuple[int, int, int] = (150, 150, 150)
    floor_colour: tuple[int, int, int] = (90, 90, 90)
    background_colour: tuple[int, int, int] = (200, 200, 200)
    walls: list[Wall] = Field(min_length=1)
    objects: list[ArenaObject] = []
    lamps: list[Lamp] = []
    start: StartPose

    @field_validator("wall_colour", "floor_colour", "background_colour", mode="before")
    @classmethod
    def _named(cls, value: object) -> object:
        return _colour(value)

    @model_validator(mode="after")
    def _unique_ids(self) -> Arena:
        ids = [o.id for o in self.objects]
        if len(set(ids)) != len(ids):
            raise ValueError(f"objects: duplicate ids in {ids}")
        return self

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the walls."""
        xs = [w.x1 for w in self.walls] + [w.x2 for w in self.walls]
        ys = [w.y1 for w in self.walls] + [w.y2 for w in self.walls]
        return min(xs), min(ys), max(xs), max(ys)


class ArenaError(KheperaError, ValueError):
    """An arena name that is not shipped, or a file that is unreadable or does not validate."""


def _segment_distance(px: float, py: float, w: Wall) -> float:
    dx, dy = w.x2 - w.x1, w.y2 - w.y1
    t = max(0.0, min(1.0, ((px - w.x1) * dx + (py - w.y1) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - (w.x1 + t * dx), py - (w.y1 + t * dy))


def start_problem(arena: Arena, body_radius: float) -> str | None:
    """Why a robot of `body_radius` cannot start at `arena.start`, or None when it can."""
    s = arena.start
    xmin, ymin, xmax, ymax = arena.bounds()
    if not (xmin + body_radius <= s.x <= xmax - body_radius
            and ymin + body_radius <= s.y <= ymax - body_radius):
        return (f"start: ({s.x:g}, {s.y:g}) is outside the arena (walls span x {xmin:g}..{xmax:g},"
                f" y {ymin:g}..{ymax:g}; body radius {body_radius:g})")
    for i, w in enumerate(arena.walls):
        if (d := _segment_distance(s.x, s.y, w)) < max(body_radius, 1e-9):
            return (f"start: ({s.x:g}, {s.y:g}) puts the robot inside walls[{i}] "
                    f"({d:.3g} from it, body radius {body_radius:g})")
    for i, o in enumerate(arena.objects):
        if (d := math.hypot(s.x - o.x, s.y - o.y)) < o.radius + body_radius:
            return (f"start: ({s.x:g}, {s.y:g}) puts the robot inside objects[{i}] (id {o.id}, "
                    f"centre {d:.3g} away, radius {o.radius:g} + body radius {body_radius:g})")
    return None


def check_start(arena: Arena, body_radius: float, source: str = "arena") -> None:
    """`ArenaError` when a robot of `body_radius` cannot start where the arena says."""
    if (problem := start_problem(arena, body_radius)) is not None:
        raise ArenaError(f"{source}: {problem}")


def load_arena(name_or_path: str | Path) -> Arena:
    """A shipped arena by name (`default`, `e1`, `e2`, `efsm`) or a JSON file a user wrote."""
    data, source = read_named_json(name_or_path, package="sim_backend", folder="arenas",
                                   shipped=SHIPPED_ARENAS, what="arena", error=ArenaError)
    return parse_arena(data, source)


def parse_arena(data: object, source: str = "arena") -> Arena:
    """A validated arena whose start pose is free for its own robot preset's body."""
    if isinstance(data, dict) and data.get("version", ARENA_VERSION) != ARENA_VERSION:
        raise ArenaError(f"{source}: version: {data.get('version')!r} is not supported "
                         f"(this program reads version {ARENA_VERSION})")
    try:
        arena = Arena.model_validate(data)
    except ValidationError as exc:
        raise ArenaError(validation_message(exc, source)) from None
    check_start(arena, _body_radius(arena.robot), source)
    return arena


def _body_radius(robot: str) -> float:
    # A preset file named relative to somewhere else is the caller's to load; the start pose is
    # then checked as a point (a robot of any size must at least not start inside a wall).
    if robot not in PRESETS and not Path(robot).is_file():
        return 0.0
    try:
        return load_robot_model(robot).body_radius_mm
    except RobotModelError:
        return 0.0
