"""The hot path: cast many rays at once against every wall segment and object circle.

All rays of a sensor group (IR fans, colour range, camera columns) go through one call of
`Geometry.cast`, which works on (rays × segments) and (rays × circles) numpy arrays; pymunk is
used only for bodies and collisions. Distances are in world units along unit direction vectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim_backend.arena import Arena

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True)
class RayHits:
    """Nearest wall and nearest object along each ray (inf and -1 where nothing is hit)."""

    wall_t: FloatArray
    wall_index: IntArray
    object_t: FloatArray
    object_index: IntArray
    hits_object: npt.NDArray[np.bool_]  # the object is nearer than the wall

    @classmethod
    def of(cls, wall_t: FloatArray, wall_index: IntArray, object_t: FloatArray,
           object_index: IntArray) -> RayHits:
        return cls(wall_t, wall_index, object_t, object_index, object_t < wall_t)

    def part(self, sl: slice) -> RayHits:
        return RayHits(self.wall_t[sl], self.wall_index[sl], self.object_t[sl],
                       self.object_index[sl], self.hits_object[sl])

    @property
    def t(self) -> FloatArray:
        """Distance to the first thing hit, wall or object."""
        return np.minimum(self.wall_t, self.object_t)


class Geometry:
    """The static arena as flat arrays, precomputed once."""

    def __init__(self, arena: Arena) -> None:
        walls = arena.walls
        self.seg_a = np.array([[w.x1, w.y1] for w in walls], dtype=np.float64).reshape(-1, 2)
        seg_b = np.array([[w.x2, w.y2] for w in walls], dtype=np.float64).reshape(-1, 2)
        self.seg_e = seg_b - self.seg_a
        self.wall_reflectivity = np.array([w.reflectivity for w in walls], dtype=np.float64)
        lengths = np.hypot(self.seg_e[:, 0], self.seg_e[:, 1])
        #: unit normals, for shading the camera's walls by incidence
        normal = np.stack([-self.seg_e[:, 1], self.seg_e[:, 0]], axis=1)
        self.wall_normal = normal / lengths[:, None]
        objs = arena.objects
        self.circ_c = np.array([[o.x, o.y] for o in objs], dtype=np.float64).reshape(-1, 2)
        self.circ_r = np.array([o.radius for o in objs], dtype=np.float64)
        self.circ_r2 = self.circ_r**2
        self.object_reflectivity = np.array([o.reflectivity for o in objs], dtype=np.float64)
        self.object_height = np.array([o.height for o in objs], dtype=np.float64)
        self.object_colour = np.array([o.colour for o in objs], dtype=np.float64).reshape(-1, 3)
        self.object_red = np.array([o.is_red for o in objs], dtype=bool)
        self.n_walls, self.n_objects = len(walls), len(objs)
        # rows of shape (1, N): broadcast against (R, 1) ray columns
        self.seg_ax, self.seg_ay = self.seg_a[None, :, 0].copy(), self.seg_a[None, :, 1].copy()
        self.seg_ex, self.seg_ey = self.seg_e[None, :, 0].copy(), self.seg_e[None, :, 1].copy()
        self.circ_x, self.circ_y = self.circ_c[None, :, 0].copy(), self.circ_c[None, :, 1].copy()
        self._arange: dict[int, IntArray] = {}

    def cast(self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray) -> RayHits:
        """Rays from (ox, oy) along unit (dx, dy); all arguments shape (R,).

        Each numpy call here costs about a microsecond whatever the array size, so the
        formulas are arranged for the fewest whole-array operations.
        """
        n_rays = ox.shape[0]
        ar = self._arange.get(n_rays)
        if ar is None:
            ar = self._arange[n_rays] = np.arange(n_rays)
        ox, oy, dx, dy = ox[:, None], oy[:, None], dx[:, None], dy[:, None]
        inf = np.inf
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.n_walls:
                ex, ey = self.seg_ex, self.seg_ey
                wx = self.seg_ax - ox
                wy = self.seg_ay - oy
                den = dx * ey - dy * ex
                t = (wx * ey - wy * ex) / den
                s = (wx * dy - wy * dx) / den
                # 0 <= s <= 1 ⇔ s·(1 − s) >= 0; NaN and ±inf (parallel rays) compare false
                t = np.where((t >= 0.0) & (s * (1.0 - s) >= 0.0), t, inf)
                wall_index = np.argmin(t, axis=1)
                wall_t = t[ar, wall_index]
            else:
                wall_t = np.full(n_rays, inf)
                wall_index = np.zeros(n_rays, dtype=np.intp)
            if self.n_objects:
                px = self.circ_x - ox
                py = self.circ_y - oy
                b = px * dx + py * dy  # distance along the ray to the closest approach
                perp = px * dy - py * dx  # and the miss distance there
                root = np.sqrt(self.circ_r2 - perp * perp)  # NaN where the ray misses
                # entry point, or 0 when the ray starts inside (its exit is still ahead)
                tc = np.where(b + root >= 0.0, np.maximum(b - root, 0.0), inf)
                object_index = np.argmin(tc, axis=1)
                object_t = tc[ar, object_index]
            else:
                object_t = np.full(n_rays, inf)
                object_index = np.zeros(n_rays, dtype=np.intp)
        wall_index = np.where(wall_t < inf, wall_index, -1)
        object_index = np.where(object_t < inf, object_index, -1)
        return RayHits.of(wall_t, wall_index, object_t, object_index)

    def reflectivity(self, hits: RayHits) -> FloatArray:
        """IR reflectivity of whatever each ray hits first (0 where nothing)."""
        wall = np.where(hits.wall_index >= 0, self.wall_reflectivity[hits.wall_index], 0.0)
        if not self.circ_r.shape[0]:
            return wall
        obj = self.object_reflectivity[hits.object_index]
        return np.where(hits.hits_object, obj, wall)
