"""Rays answered by pymunk's spatial index, one `segment_query_first` per ray.

It is the benchmark's baseline, and the World's caster for arenas so large (more than
`VECTOR_LIMIT` segments + objects) that the O(rays × items) numpy cast costs more than the
index. Static shapes carry their arena index in `collision_type` so the mapping survives the
space copies of snapshot/restore.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pymunk

from sim_backend.raycast import FloatArray, IntArray, RayHits

# numpy's cast costs about 1 µs per item for a step's 128 rays, pymunk's index about 550 µs
# whatever the arena (`bench/sim.py` prints both by arena size); they cross near 600 items
VECTOR_LIMIT = 500
WALLS, OBJECTS, ROBOT = 0b001, 0b010, 0b100
WALL_TYPE_BASE = 1 << 20
OBJECT_TYPE_BASE = 1 << 21


def tag_static_shapes(space: pymunk.Space, n_walls: int) -> None:
    """Label the arena's shapes (walls were added first, then objects) and set query filters."""
    statics = [s for s in space.shapes if s.body is not None
               and s.body.body_type == pymunk.Body.STATIC]
    for i, shape in enumerate(statics):
        if i < n_walls:
            shape.collision_type = WALL_TYPE_BASE + i
            shape.filter = pymunk.ShapeFilter(categories=WALLS)
        else:
            shape.collision_type = OBJECT_TYPE_BASE + i - n_walls
            shape.filter = pymunk.ShapeFilter(categories=OBJECTS)


class PymunkCaster:
    """Casts rays in `space_of()` (the World's current space), skipping the robot's body."""

    def __init__(self, space_of: Callable[[], pymunk.Space], max_length: float,
                 camera_from: int, wall_normal: FloatArray) -> None:
        self.space_of = space_of
        self.wall_normal = wall_normal.reshape(-1, 2)  # unit normals, (walls, 2)
        self.length = max_length
        self.camera_from = camera_from  # rays from here on also need the wall behind an object
        self.any_static = pymunk.ShapeFilter(mask=WALLS | OBJECTS)
        self.walls_only = pymunk.ShapeFilter(mask=WALLS)

    def __call__(self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray) -> RayHits:
        n = len(ox)
        wall_t, object_t = np.full(n, math.inf), np.full(n, math.inf)
        wall_i: IntArray = np.full(n, -1, dtype=np.intp)
        object_i: IntArray = np.full(n, -1, dtype=np.intp)
        query = self.space_of().segment_query_first
        length = self.length
        for k in range(n):
            start = (float(ox[k]), float(oy[k]))
            end = (start[0] + float(dx[k]) * length, start[1] + float(dy[k]) * length)
            hit = query(start, end, 0.0, self.any_static)
            if hit is None or hit.shape is None:
                continue
            kind = hit.shape.collision_type
            if kind < OBJECT_TYPE_BASE:
                wall_t[k], wall_i[k] = hit.alpha * length, kind - WALL_TYPE_BASE
                continue
            object_t[k], object_i[k] = hit.alpha * length, kind - OBJECT_TYPE_BASE
            if k >= self.camera_from:  # the camera draws the wall behind a short object
                behind = query(start, end, 0.0, self.walls_only)
                if behind is not None and behind.shape is not None:
                    wall_t[k] = behind.alpha * length
                    wall_i[k] = behind.shape.collision_type - WALL_TYPE_BASE
        # the incidence cosine from the wall's normal, as the numpy cast has it
        incidence = np.zeros(n)
        if len(self.wall_normal):
            normal = self.wall_normal[wall_i]
            incidence = np.where(wall_i >= 0, np.abs(normal[:, 0] * dx + normal[:, 1] * dy), 0.0)
        return RayHits.of(wall_t, wall_i, object_t, object_i, incidence)
