"""The hot path: cast many rays at once against every wall segment and object circle.

All rays of a step (IR fans, colour range, camera columns) go through one cast working on
(rays × items) numpy arrays; pymunk is used only for bodies and collisions. Distances are in
world units along unit direction vectors.

Why it is arranged this way: at this size each numpy call costs about a microsecond whatever
its length, so the cast is written as few whole-array operations as possible. Every quantity the
intersection tests need (denominators and numerators of the segment tests, closest approach and
miss distance of the circle tests, the wall's incidence cosine) is bilinear in a per-ray feature
row (dx, dy, ox, oy, 1, ox·dy − oy·dx, ox·dx + oy·dy) and a per-item column. For rays fixed to
the robot (`FanCaster`) the feature rows are constant in the body frame and the item columns are
linear in the pose terms (1, cos θ, sin θ, …), so one step's cast starts with two small matrix
products, then about twenty element-wise operations: in numpy (`Geometry.hits_reference`), or
in one compiled loop that does the same operations (`kernels.nearest`, the default).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sim_backend import kernels
from sim_backend.arena import Arena

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

N_FEATURES = 7  # dx, dy, ox, oy, 1, L = ox·dy − oy·dx, P = ox·dx + oy·dy
N_POSE = 7  # 1, c, s, X = c·x + s·y, Y = −s·x + c·y, x, y  (c, s = cos θ, sin θ)
# OpenBLAS spreads a product over threads above a size (here from about 350 items × 128 rays),
# which on a shared 2-core machine costs 5-10× the CPU time; products of at most this many
# item rows stay on one thread.
PRODUCT_ROWS = 512


class RayHits(NamedTuple):
    """Nearest wall and nearest object along each ray (inf and -1 where nothing is hit).

    `depth` and `item_index` hold the wall (row 0) and the object (row 1) of each ray side by side,
    so that the consumers (the camera's row edges, the IR curve) treat both in one operation.
    `wall_incidence` is |cos| of the angle between the ray and the nearest wall's normal (1
    square on, 0 grazing or where no wall is hit). A named tuple: it is built every step."""

    depth: FloatArray  # (2, R): distance to the nearest wall, to the nearest object
    item_index: IntArray  # (2, R): arena index of that wall, of that object
    hits_object: npt.NDArray[np.bool_]  # the object is nearer than the wall
    wall_incidence: FloatArray

    @classmethod
    def of(cls, wall_t: FloatArray, wall_index: IntArray, object_t: FloatArray,
           object_index: IntArray, wall_incidence: FloatArray) -> RayHits:
        return cls(np.stack([wall_t, object_t]), np.stack([wall_index, object_index]),
                   object_t < wall_t, wall_incidence)

    def part(self, sl: slice) -> RayHits:
        return RayHits(self.depth[:, sl], self.item_index[:, sl], self.hits_object[sl],
                       self.wall_incidence[sl])

    @property
    def wall_t(self) -> FloatArray:
        row: FloatArray = self.depth[0]
        return row

    @property
    def object_t(self) -> FloatArray:
        row: FloatArray = self.depth[1]
        return row

    @property
    def wall_index(self) -> IntArray:
        row: IntArray = self.item_index[0]
        return row

    @property
    def object_index(self) -> IntArray:
        row: IntArray = self.item_index[1]
        return row

    @property
    def t(self) -> FloatArray:
        """Distance to the first thing hit, wall or object."""
        out: FloatArray = self.depth.min(0)
        return out


def ray_features(ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray) -> FloatArray:
    """(R, N_FEATURES) rows for rays from (ox, oy) along unit (dx, dy)."""
    return np.stack([dx, dy, ox, oy, np.ones_like(ox), ox * dy - oy * dx, ox * dx + oy * dy],
                    axis=1)


def _pose_terms(x: float, y: float, theta: float) -> FloatArray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([1.0, c, s, c * x + s * y, -s * x + c * y, x, y])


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
        #: reflectivity by `hit_index` (walls, then objects, then 0 for "nothing": index -1)
        self.hit_reflectivity = np.concatenate(
            [self.wall_reflectivity, self.object_reflectivity, [0.0]])
        self._basis = self._item_basis()
        self._circle_r2 = np.concatenate([[-1.0], self.circ_r2])[:, None]  # the zero row misses
        self._circle_r2_flat = np.ascontiguousarray(self._circle_r2[:, 0])
        self._identity = _pose_terms(0.0, 0.0, 0.0)
        self._scratch: tuple[tuple[int, int, int], FloatArray, npt.NDArray[np.bool_]] | None = None
        #: cast with the numpy reference instead of the compiled kernel (tests, bench --reference)
        self.reference = False

    def _item_basis(self) -> FloatArray:
        """B of shape (N_POSE, M · N_FEATURES): item rows = (pose terms @ B).reshape(M, F).

        Rows, in blocks of nw + 1 per wall quantity and no + 1 per object quantity: den, nt,
        ns' (the segment test's denominator and the numerators of t and of s − ½), the
        incidence cosine, then b and perp (distance along the ray to the closest approach of a
        circle, and the miss distance there). Each block starts with a zero row, an item that no
        ray hits, so that `argmin` lands on it (index 0, hence −1 after the shift) exactly when
        a ray hits nothing. Everything is in the body frame: p ↦ R(−θ)(p − (x, y))."""
        nw, no = self.n_walls, self.n_objects
        w1, o1 = nw + 1, no + 1
        basis = np.zeros((N_POSE, 4 * w1 + 2 * o1, N_FEATURES))
        one, c, s, big_x, big_y, px, py = range(N_POSE)

        def vec(vx: FloatArray, vy: FloatArray) -> tuple[FloatArray, FloatArray]:
            """Pose coefficients of a world vector's body-frame components (x', y')."""
            cx, cy = np.zeros((N_POSE, len(vx))), np.zeros((N_POSE, len(vx)))
            cx[c], cx[s] = vx, vy
            cy[c], cy[s] = vy, -vx
            return cx, cy

        def point(vx: FloatArray, vy: FloatArray) -> tuple[FloatArray, FloatArray]:
            cx, cy = vec(vx, vy)
            cx[big_x] = cy[big_y] = -1.0
            return cx, cy

        dx, dy, ox, oy, unit, lf, pf = range(N_FEATURES)
        minus_one = -(np.arange(N_POSE) == one).astype(np.float64)[:, None]  # the constant −1
        ax, ay = point(self.seg_a[:, 0], self.seg_a[:, 1])
        ex, ey = vec(self.seg_e[:, 0], self.seg_e[:, 1])
        nx, ny = vec(self.wall_normal[:, 0], self.wall_normal[:, 1])
        k = np.zeros((N_POSE, nw))  # cross(a − pose, e), rotation invariant
        k[one] = self.seg_a[:, 0] * self.seg_e[:, 1] - self.seg_a[:, 1] * self.seg_e[:, 0]
        k[px], k[py] = -self.seg_e[:, 1], self.seg_e[:, 0]
        den, nt, ns, inc = (slice(i * w1 + 1, (i + 1) * w1) for i in range(4))
        basis[:, den, dx], basis[:, den, dy] = ey, -ex  # d × e'
        basis[:, nt, unit], basis[:, nt, ox], basis[:, nt, oy] = k, -ey, ex  # (a'−o) × e'
        basis[:, ns, dy], basis[:, ns, dx], basis[:, ns, lf] = ax, -ay, minus_one  # (a'−o) × d
        basis[:, ns] -= 0.5 * basis[:, den]
        basis[:, inc, dx], basis[:, inc, dy] = nx, ny
        cx, cy = point(self.circ_c[:, 0], self.circ_c[:, 1])
        b = slice(4 * w1 + 1, 4 * w1 + o1)
        perp = slice(4 * w1 + o1 + 1, 4 * w1 + 2 * o1)
        basis[:, b, dx], basis[:, b, dy], basis[:, b, pf] = cx, cy, minus_one  # (c'−o)·d
        basis[:, perp, dy], basis[:, perp, dx], basis[:, perp, lf] = cx, -cy, minus_one
        return basis.reshape(N_POSE, -1)

    def items_at(self, terms: FloatArray) -> FloatArray:
        """(M, N_FEATURES) item rows for pose terms (see `_pose_terms`)."""
        out: FloatArray = (terms @ self._basis).reshape(-1, N_FEATURES)
        return out

    def cast(self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray) -> RayHits:
        """Rays in the world frame from (ox, oy) along unit (dx, dy); all arguments shape (R,)."""
        features = np.ascontiguousarray(ray_features(ox, oy, dx, dy).T)
        return self.hits(product(self.items_at(self._identity), features), np.arange(len(ox)))

    def hits(self, y: FloatArray, ar: IntArray) -> RayHits:
        """Nearest hits from the (M, R) products of item rows and ray feature columns, by the
        compiled kernel (`kernels.nearest`), or by `hits_reference` if `reference` is set."""
        if self.reference:
            return self.hits_reference(y, ar)
        w1, n = self.n_walls + 1, y.shape[1]
        hits = RayHits(np.empty((2, n)), np.empty((2, n), dtype=np.intp),
                       np.empty(n, dtype=bool), np.empty(n))
        kernels.nearest(y, w1, (y.shape[0] - 4 * w1) // 2, self._circle_r2_flat, *hits)
        return hits

    def hits_reference(self, y: FloatArray, ar: IntArray) -> RayHits:
        """`hits` in numpy: the reference the compiled kernel is held to, bit for bit.

        The wall and the circle distances go into one (2, K, R) array (K rows per kind, the
        shorter block padded with rows that never hit), so that one `where`, one `argmin` and
        one `min` pick both nearest items: at ~1 µs a call, fewer calls is what is faster."""
        w1 = self.n_walls + 1
        o1 = (y.shape[0] - 4 * w1) // 2
        n = len(ar)
        dist, valid = self._buffers(w1, o1, n)
        with np.errstate(divide="ignore", invalid="ignore"):
            # |s − ½| <= ½ is 0 <= s <= 1, and NaN and ±inf
            # (parallel rays, the zero rows) compare false
            den = y[:w1]
            t = np.divide(y[w1:2 * w1], den, out=dist[0, :w1])
            np.logical_and(t >= 0.0, np.abs(y[2 * w1:3 * w1] / den) <= 0.5, out=valid[0, :w1])
            b, perp = y[4 * w1:4 * w1 + o1], y[4 * w1 + o1:]
            root = np.sqrt(self._circle_r2 - perp * perp)  # NaN where the ray misses
            # entry point, or 0 when the ray starts inside (its exit is still ahead)
            np.greater_equal(b + root, 0.0, out=valid[1, :o1])
            np.maximum(b - root, 0.0, out=dist[1, :o1])
            nearest = np.where(valid, dist, np.inf)
        index = nearest.argmin(1)  # (2, R); the zero rows (index 0) where nothing is hit
        depth = nearest.min(1)
        incidence = np.abs(y[3 * w1:4 * w1][index[0], ar])
        index -= 1  # the zero rows: −1, nothing hit
        return RayHits(depth, index, depth[1] < depth[0], incidence)

    def _buffers(self, w1: int, o1: int, n: int) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Scratch (2, K, R) arrays of distances and validity, reused from call to call (their
        padding rows stay invalid); the hits returned never share memory with them."""
        key = (w1, o1, n)
        if self._scratch is None or self._scratch[0] != key:
            dist = np.zeros((2, max(w1, o1), n))
            self._scratch = (key, dist, np.zeros(dist.shape, dtype=bool))
        return self._scratch[1], self._scratch[2]


def product(items: FloatArray, features: FloatArray) -> FloatArray:
    """items (M, F) @ features (F, R), single-threaded (in blocks of `PRODUCT_ROWS` rows)."""
    if items.shape[0] <= PRODUCT_ROWS:
        small: FloatArray = items @ features
        return small
    out = np.empty((items.shape[0], features.shape[1]))
    for i in range(0, items.shape[0], PRODUCT_ROWS):
        np.matmul(items[i:i + PRODUCT_ROWS], features, out=out[i:i + PRODUCT_ROWS])
    return out


class FanCaster:
    """Casts a fixed set of rays given in the body frame, for a robot at any pose."""

    def __init__(self, geometry: Geometry, ox: FloatArray, oy: FloatArray, dx: FloatArray,
                 dy: FloatArray) -> None:
        self.geometry = geometry
        self.features = np.ascontiguousarray(ray_features(ox, oy, dx, dy).T)  # (F, R)
        self.ar = np.arange(len(ox))

    def __call__(self, x: float, y: float, theta: float) -> RayHits:
        geo = self.geometry
        return geo.hits(product(geo.items_at(_pose_terms(x, y, theta)), self.features), self.ar)
