"""Generated arenas for scaling the internal map up: N landmarks of K colours in R rooms.

The layout follows the shipped `efsm` arena, which the EFSM agent is known to work in: a
rectangular room (3:2), landmarks standing `INSET_MM` (± a little) in from the outer walls where
the wall-following robot passes them, kept away from corners and from each other along the
wall. Rooms are made by partitions across the room with a doorway, so one wall-following loop
visits every room. With K < N colours repeat, so the same output stands at different places and
only context can tell them apart.

This module only draws the geometry (seeded, deterministic). Whether the robot really observes
and reaches every landmark is a question for the simulated robot:
`controller.experiments.arenas.generate_validated` answers it.
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.arena import ARENA_VERSION, Arena, ArenaError, parse_arena

#: the landmark colours (`protocol.palette`) in the order a K-colour arena takes them: the
#: first K. Red, green and blue first (the camera's default classes, and the arenas K <= 3
#: always gave); then each next colour as far in hue from those before as the palette allows.
LANDMARK_COLOURS = ("red", "green", "blue", "yellow", "cyan", "magenta", "orange", "azure",
                    "violet", "lime")
INSET_MM = 220.0  # the efsm arena's landmarks stand 220 mm in from their walls
INSET_JITTER_MM = 30.0
SPACING_MM = 450.0  # along the wall, between two landmarks
CORNER_MM = 380.0  # along the wall, from a corner (the robot turns there)
DOOR_MM = 320.0  # doorway width: 4.5 body diameters of a Khepera II
RADIUS_MM, HEIGHT_MM = 20.0, 60.0
MAX_LANDMARKS = 40
MAX_ROOMS = 4


def room_size(landmarks: int, rooms: int) -> tuple[float, float]:
    """(width, height) mm: the efsm arena's 1500 × 1000 for 3 landmarks in one room, the
    perimeter grown with N so landmarks keep their spacing, wider for more rooms."""
    # random sequential placement jams near 75 % density: leave it room
    perimeter_needed = 1.45 * landmarks * SPACING_MM + 8 * CORNER_MM
    scale = max(1.0, perimeter_needed / 5000.0)
    width = 1500.0 * scale * (1 + 0.5 * (rooms - 1))
    height = 1000.0 * scale
    return 50.0 * round(width / 50.0), 50.0 * round(height / 50.0)


def generate_arena(landmarks: int, colours: int, rooms: int = 1, seed: int = 0,
                   name: str | None = None) -> Arena:
    """A seeded layout; `ArenaError` for numbers this generator cannot honour."""
    if not 1 <= landmarks <= MAX_LANDMARKS:
        raise ArenaError(f"--landmarks {landmarks}: expected 1..{MAX_LANDMARKS}")
    if not 2 <= colours <= len(LANDMARK_COLOURS):
        raise ArenaError(
            f"--colours {colours}: expected 2..{len(LANDMARK_COLOURS)} (the landmark "
            f"palette has {len(LANDMARK_COLOURS)} colours, and the agent's find-another "
            f"needs two)")
    if colours > landmarks:
        raise ArenaError(f"--colours {colours} is more than --landmarks {landmarks}")
    if not 1 <= rooms <= MAX_ROOMS:
        raise ArenaError(f"--rooms {rooms}: expected 1..{MAX_ROOMS}")
    rng = np.random.default_rng(seed)
    width, height = room_size(landmarks, rooms)
    walls = [(0.0, 0.0, width, 0.0), (width, 0.0, width, height),
             (width, height, 0.0, height), (0.0, height, 0.0, 0.0)]
    partitions = [width * k / rooms for k in range(1, rooms)]
    for x in partitions:
        centre = float(rng.uniform(0.35, 0.65)) * height
        walls += [(x, 0.0, x, centre - DOOR_MM / 2), (x, centre + DOOR_MM / 2, x, height)]
    places = _places(rng, landmarks, width, height, partitions)
    palette = list(LANDMARK_COLOURS[:colours])
    # every colour at least once, the rest drawn; then shuffled so ids say nothing of colour
    names = palette + [palette[int(i)] for i in rng.integers(0, colours, landmarks - colours)]
    order = rng.permutation(landmarks)
    objects = [{"id": i + 1, "name": f"{i + 1} {names[order[i]]}", "x": round(x, 1),
                "y": round(y, 1), "radius": RADIUS_MM, "height": HEIGHT_MM,
                "colour": names[order[i]]} for i, (x, y) in enumerate(places)]
    data = {
        "version": ARENA_VERSION,
        "name": name or f"generated-n{landmarks}-k{colours}-r{rooms}-s{seed}",
        "robot": "khepera2", "wall_height": 50,
        "walls": [{"x1": a, "y1": b, "x2": c, "y2": d} for a, b, c, d in walls],
        "objects": objects,
        "start": {"x": 150, "y": 75, "theta_deg": 0},  # as in efsm: along the first wall
    }
    return parse_arena(data, f"generated arena (seed {seed})")


def _places(rng: np.random.Generator, n: int, width: float, height: float,
            partitions: list[float], restarts: int = 50, draws: int = 200
            ) -> list[tuple[float, float]]:
    """n points inset from the outer walls, spaced along the perimeter and in the plane (two
    sides meet at a corner), clear of corners and of the partitions."""
    sides = [(0.0, 0.0, 1.0, 0.0, width), (width, 0.0, 0.0, 1.0, height),
             (width, height, -1.0, 0.0, width), (0.0, height, 0.0, -1.0, height)]
    perimeter = 2 * (width + height)
    chosen: list[tuple[float, float, float]] = []  # (perimeter position, x, y)
    for draw in range(restarts * draws * n):
        if len(chosen) == n:
            break
        if draw % (draws * n) == draws * n - 1:  # jammed: start this layout afresh
            chosen = []
        s = float(rng.uniform(0.0, perimeter))
        inset = INSET_MM + float(rng.uniform(-INSET_JITTER_MM, INSET_JITTER_MM))
        along, side = s, 0
        while along > sides[side][4]:
            along -= sides[side][4]
            side += 1
        x0, y0, dx, dy, length = sides[side]
        if not CORNER_MM <= along <= length - CORNER_MM:
            continue
        # the inward normal of a counter-clockwise boundary is the direction turned left
        x, y = x0 + dx * along - dy * inset, y0 + dy * along + dx * inset
        if side in (0, 2) and any(abs(x - p) < CORNER_MM for p in partitions):
            continue
        if any(min(abs(s - c), perimeter - abs(s - c)) < SPACING_MM or
               math.hypot(x - cx, y - cy) < SPACING_MM for c, cx, cy in chosen):
            continue
        chosen.append((s, x, y))
    if len(chosen) < n:
        raise ArenaError(f"cannot place {n} landmarks {SPACING_MM:g} mm apart in "
                         f"{width:g} × {height:g} mm")
    return [(x, y) for _, x, y in chosen]
