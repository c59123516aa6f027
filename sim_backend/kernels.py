"""Compiled (numba) kernels for the per-step element-wise work: the nearest hit of every ray,
the camera's pixels, the IR depths, the noisy readings and the colour range.

Why compiled: the numpy versions (`Geometry.hits_reference`, `CameraRenderer.render_reference`
and the `World` code under `if self.reference`, kept as the reference the tests compare with)
are up to twenty whole-array calls each, and at a step's sizes each call costs about a
microsecond whatever its length, plus the temporaries. One loop over the same numbers does the
work of all of them.

Why bit for bit: the kernels do exactly the reference's IEEE operations on the same inputs, in
the same order, with numpy's error model (x / 0 is ±inf or NaN, no exception) and without
fastmath (no reassociation, no fused multiply-add). The matrix products that feed them stay in
numpy, whose BLAS sums in an order the kernels could not reproduce.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: numpy's error model (x / 0 gives inf or NaN), compiled once and cached on disk
jit = njit(cache=True, error_model="numpy", nogil=True)


@jit
def nearest(y: FloatArray, w1: int, o1: int, circle_r2: FloatArray, depth: FloatArray,
            index: IntArray, front: BoolArray, incidence: FloatArray) -> None:
    """Fills depth (2, R), index (2, R), front and incidence (R) as `Geometry.hits_reference`
    has them, from the (M, R) products `y` (see it for the row layout). The outputs are
    passed in: a numba function returning arrays costs a microsecond more per array."""
    n = y.shape[1]
    depth[:] = np.inf
    index[:] = 0
    # walls: t = nt / den, valid where t >= 0 and |ns' / den| <= ½ (NaN and ±inf fail)
    for k in range(w1):
        for r in range(n):
            den = y[k, r]
            t = y[w1 + k, r] / den
            if t >= 0.0 and abs(y[2 * w1 + k, r] / den) <= 0.5 and t < depth[0, r]:
                depth[0, r] = t
                index[0, r] = k
    # circles: entry b − root (0 from inside), valid where b + root >= 0; a miss has NaN root
    base = 4 * w1
    for k in range(o1):
        r2 = circle_r2[k]
        for r in range(n):
            b, perp = y[base + k, r], y[base + o1 + k, r]
            root = math.sqrt(r2 - perp * perp) if r2 - perp * perp >= 0.0 else np.nan
            if b + root >= 0.0:
                d = b - root
                d = d if d >= 0.0 else 0.0  # np.maximum(d, 0.0): d is not NaN here
                if d < depth[1, r]:
                    depth[1, r] = d
                    index[1, r] = k
    for r in range(n):
        incidence[r] = abs(y[3 * w1 + index[0, r], r])
        index[0, r] -= 1  # the zero rows: −1, nothing hit
        index[1, r] -= 1
        front[r] = depth[1, r] < depth[0, r]


@jit
def _fill(frame: np.ndarray, c: int, start: int, stop: int, colours: np.ndarray, k: int
          ) -> None:
    """Rows start..stop−1 of column c in colour k (scalars: an array view per pixel would
    cost reference counting)."""
    r, g, b = colours[k, 0], colours[k, 1], colours[k, 2]
    for row in range(start, stop):
        frame[row, c, 0] = r
        frame[row, c, 1] = g
        frame[row, c, 2] = b


@jit
def draw_frame(depth: FloatArray, index: IntArray, incidence: FloatArray, first: int,
               cos_col: FloatArray, edges: FloatArray, object_top_edge: FloatArray,
               colours: np.ndarray, n_shades: int, noise: np.ndarray, offset: int,
               frame: np.ndarray) -> None:
    """Draws into `frame` (H, W, 3) what `CameraRenderer.render_reference` draws from the
    hits of rays first, first + 1, … (one per column); noise from `noise[offset:]` unless
    `noise` is empty.

    edges: the wall's top edge and the floor edge (times the focal length), then H/2 − ½.
    colours (k, 3): background, floor, the wall's `n_shades` shades, the objects' (index −1,
    no object: the last)."""
    height, width = frame.shape[0], frame.shape[1]
    rows = np.empty(4, dtype=np.intp)  # wall top, floor, object top, object bottom
    objects = 2 + n_shades
    for c in range(width):
        ray = first + c
        for kind in range(2):
            z = depth[kind, ray] * cos_col[c]
            z = z if z >= 1e-6 or z != z else 1e-6  # np.maximum(z, 1e-6)
            top = edges[0] if kind == 0 else object_top_edge[index[1, ray]]
            rows[2 * kind] = min(max(math.ceil(top / z + edges[2]), 0), height)
            rows[2 * kind + 1] = min(max(math.ceil(edges[1] / z + edges[2]), 0), height)
        # down the column: background, wall, floor (the floor wins), then the object on top
        shade = 2 + int(incidence[ray] * (n_shades - 1))
        _fill(frame, c, 0, min(rows[0], rows[1]), colours, 0)
        _fill(frame, c, rows[0], rows[1], colours, shade)
        _fill(frame, c, rows[1], height, colours, 1)
        if depth[1, ray] < depth[0, ray]:
            _fill(frame, c, rows[2], rows[3], colours, objects + index[1, ray])
    if noise.shape[0] > 0:  # wrapping uint8 addition: the palette leaves room for it
        flat = frame.reshape(-1)
        flat += noise[offset:offset + flat.shape[0]]


@jit
def readings(value: FloatArray, noise: FloatArray, sigma: float, top: float,
             out: IntArray) -> None:
    """`World._noisy_reading_reference` into `out`: value (+ sigma · noise unless `noise` is
    empty), clamped to 0..top, rounded half to even."""
    for i in range(value.shape[0]):
        v = value[i] + sigma * noise[i] if noise.shape[0] > 0 else value[i]
        v = 0.0 if v < 0.0 else top if v > top else v
        out[i] = np.int64(np.rint(v))


@jit
def ir_depths(depth: FloatArray, start: int, back: FloatArray, axial: FloatArray,
              out: FloatArray) -> None:
    """Axial depth from each IR sensor of what its rays (`start`…) hit first."""
    for i in range(back.shape[0]):
        wall, obj = depth[0, start + i], depth[1, start + i]
        out[i] = ((wall if wall <= obj else obj) - back[i]) * axial[i]


@jit
def red_inverse(depth: FloatArray, index: IntArray, start: int, red_by_index: BoolArray,
                out: FloatArray) -> None:
    """1 / distance for each colour ray (`start`…) whose nearest hit is a red object, else 0."""
    for i in range(out.shape[0]):
        r = start + i
        red = red_by_index[index[1, r]] and depth[1, r] < depth[0, r]
        t = depth[1, r]
        out[i] = (1.0 if red else 0.0) / (t if t >= 1e-9 or t != t else 1e-9)


_warm = False


def warm_up() -> None:
    """Load (or compile) every kernel once per process, on arrays of the types the World
    passes: the first call costs about half a second (numba starts up), which must not fall
    into a real-time control loop's first step (the emulator builds its World first)."""
    global _warm
    if _warm:
        return
    y = np.zeros((8, 1))
    depth, index = np.full((2, 1), np.inf), np.zeros((2, 1), dtype=np.intp)
    nearest(y, 1, 2, np.full(2, -1.0), depth, index, np.zeros(1, dtype=bool), np.zeros(1))
    draw_frame(depth, index, np.zeros(1), 0, np.ones(1), np.array([-1.0, 1.0, 0.5]),
               np.zeros(1), np.zeros((3, 3), dtype=np.uint8), 1, np.zeros(3, dtype=np.uint8),
               0, np.empty((1, 1, 3), dtype=np.uint8))
    readings(np.zeros(1), np.zeros(1), 1.0, 1.0, np.empty(1, dtype=np.int64))
    ir_depths(depth, 0, np.zeros(1), np.ones(1), np.empty(1))
    red_inverse(depth, index, 0, np.zeros(1, dtype=bool), np.empty(1))
    _warm = True
