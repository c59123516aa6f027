"""The sensors of N robots at once, by the single `World`'s own functions.

Every ray of every robot (IR fans, colour range, camera columns, in `World`'s order) is cast
in one stacked product per step and one compiled loop (`cast`) that runs `kernels.nearest`
world by world; the IR depths, readings, colour range and camera frames then go through the
same kernels and the same `IRCurve`, `CameraRenderer` and matrices as `World`. Products are
stacked (`np.matmul` over a leading world axis), which numpy computes slice by slice with
the same BLAS call as `World`'s single product: readings, rays and frames for a pose are the
single simulator's bit for bit (`tests/sim/batch/test_batch_sensors.py`). A flat product over
all worlds would be faster and differ in the last bits. (Arenas of more than
`raycast_pymunk.VECTOR_LIMIT` items, where `World` casts through pymunk's index instead, get
the vectorised cast here: there the last bits may differ.)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from protocol.robot_model import RobotModel
from sim_backend import kernels
from sim_backend.arena import Arena
from sim_backend.camera import NOISE_BANK, SHADES, CameraRenderer, Frame
from sim_backend.raycast import N_FEATURES, FloatArray, Geometry, IntArray, RayHits, ray_features
from sim_backend.sensors import READING_MAX, IRCurve, RayFan, colour_range_fan, ir_fan

CAST_CHUNK = 8  # worlds per product and kernel call (measured: 8–16 fastest at 256 worlds)


class BatchHits(NamedTuple):
    """`RayHits` of N worlds, world first: depth (N, 2, R) and so on."""

    depth: FloatArray
    item_index: IntArray
    hits_object: npt.NDArray[np.bool_]
    wall_incidence: FloatArray

    def world(self, n: int) -> RayHits:
        return RayHits(self.depth[n], self.item_index[n], self.hits_object[n],
                       self.wall_incidence[n])


@kernels.jit
def cast(y: FloatArray, w1: int, o1: int, circle_r2: FloatArray, depth: FloatArray,
         index: IntArray, front: np.ndarray, incidence: FloatArray) -> None:
    """`kernels.nearest` of each world's (M, R) products y[n] into the (N, …) outputs."""
    for n in range(y.shape[0]):
        kernels.nearest(y[n], w1, o1, circle_r2, depth[n], index[n], front[n], incidence[n])


@kernels.jit
def ir_depths(depth: FloatArray, back: FloatArray, axial: FloatArray, out: FloatArray) -> None:
    """`kernels.ir_depths` of each world (the IR rays come first) into out (N, IR rays)."""
    for n in range(depth.shape[0]):
        kernels.ir_depths(depth[n], 0, back, axial, out[n])


@kernels.jit
def red_inverse(depth: FloatArray, index: IntArray, start: int, red_by_index: np.ndarray,
                out: FloatArray) -> None:
    """`kernels.red_inverse` of each world's colour rays (from `start`) into out (N, rays)."""
    for n in range(depth.shape[0]):
        kernels.red_inverse(depth[n], index[n], start, red_by_index, out[n])


@kernels.jit
def draw_frames(depth: FloatArray, index: IntArray, incidence: FloatArray, first: int,
                cos_col: FloatArray, edges: FloatArray, object_top_edge: FloatArray,
                colours: np.ndarray, n_shades: int, noise: np.ndarray, offsets: IntArray,
                frames: np.ndarray) -> None:
    """`kernels.draw_frame` of each world into frames[n], its noise at offsets[n]."""
    for n in range(frames.shape[0]):
        kernels.draw_frame(depth[n], index[n], incidence[n], first, cos_col, edges,
                           object_top_edge, colours, n_shades, noise, offsets[n], frames[n])


@kernels.jit
def pose_terms(poses: FloatArray, out: FloatArray) -> None:
    """out (N, 1, 7): `raycast._pose_terms` of each pose (N, 3), the same operations."""
    for n in range(poses.shape[0]):
        x, y, theta = poses[n, 0], poses[n, 1], poses[n, 2]
        c, s = math.cos(theta), math.sin(theta)
        out[n, 0, 0], out[n, 0, 1], out[n, 0, 2] = 1.0, c, s
        out[n, 0, 3], out[n, 0, 4] = c * x + s * y, -s * x + c * y
        out[n, 0, 5], out[n, 0, 6] = x, y


class BatchSensors:
    """The rays and sensor models of one RobotModel in one arena, for N poses at a time.

    Built as `World.__init__` builds its own from the same model and arena data; the camera's
    noise bank is drawn once from `bank_seed` and shared by all worlds (each frame adds a
    window at an offset drawn from its world's generator, as `World` does)."""

    def __init__(self, arena: Arena, model: RobotModel, bank_seed: int = 0) -> None:
        self.model = model
        self.geometry = geo = Geometry(arena)
        m = model
        self.ir_curve = IRCurve(m.ir)
        poses = [(s.x_mm, s.y_mm, s.angle_deg) for s in m.ir_sensors]
        fan = ir_fan(poses, m.ir.rays, m.ir.spread_deg)
        # as World: each IR ray starts at its point nearest the body centre, `back` before
        # the sensor, and reports the depth of its hit along the sensor's axis
        self.ir_back = np.maximum(fan.x * fan.cos + fan.y * fan.sin, 0.0)
        fan.x -= self.ir_back * fan.cos
        fan.y -= self.ir_back * fan.sin
        spread = m.ir.spread_deg if m.ir.rays > 1 else 0.0
        self.ir_axial = np.tile(np.cos(np.radians(np.linspace(-spread, spread, m.ir.rays))), 8)
        ir_mean = np.kron(np.eye(8), np.full(m.ir.rays, 1.0 / m.ir.rays))
        surfaces = geo.hit_reflectivity[:-1]
        uniform = len(surfaces) and bool(np.all(surfaces == surfaces[0]))
        self.ir_mean = ir_mean * surfaces[0] if uniform else ir_mean
        self.ir_uniform = uniform
        cr = m.colour_range
        colour = colour_range_fan(cr.rays, cr.arc_deg)
        self.renderer = CameraRenderer(m.camera, arena, geo, np.random.default_rng(bank_seed))
        fans = (fan, colour, self.renderer.fan)
        rays = RayFan([float(v) for f in fans for v in f.x], [float(v) for f in fans for v in f.y],
                      [float(v) for f in fans for v in f.angle])
        self.n_ir, self.n_colour = len(fan), len(colour)
        self.camera_start = self.n_ir + self.n_colour
        self.features = np.ascontiguousarray(ray_features(rays.x, rays.y, rays.cos, rays.sin).T)
        self.features_no_camera = np.ascontiguousarray(self.features[:, :self.camera_start])
        self.red_by_index = np.append(geo.object_red, False)
        self.cr_groups = np.kron(np.eye(cr.groups), np.full(cr.rays // cr.groups, cr.scale))
        self._no_noise = np.zeros(0)
        self._no_bytes = np.zeros(0, dtype=np.uint8)

    def cast(self, poses: FloatArray, camera: bool = True) -> BatchHits:
        """Every ray of every pose (N, 3); without `camera` only the IR and colour rays."""
        geo = self.geometry
        n = poses.shape[0]
        features = self.features if camera else self.features_no_camera
        terms = np.empty((n, 1, 7))
        pose_terms(np.ascontiguousarray(poses), terms)
        basis = getattr(geo, "_basis")  # noqa: B009 (the arena's item basis, as FanCaster uses)
        items = np.matmul(terms, basis).reshape(n, -1, N_FEATURES)
        r = features.shape[1]
        hits = BatchHits(np.empty((n, 2, r)), np.empty((n, 2, r), dtype=np.intp),
                         np.empty((n, r), dtype=bool), np.empty((n, r)))
        w1, o1 = geo.n_walls + 1, geo.n_objects + 1
        r2 = getattr(geo, "_circle_r2_flat")  # noqa: B009
        # a few worlds at a time, so that their products stay in cache for the kernel
        for a in range(0, n, CAST_CHUNK):
            part = slice(a, a + CAST_CHUNK)
            y = np.matmul(items[part], features)  # slice by slice as World's product
            cast(y, w1, o1, r2, hits.depth[part], hits.item_index[part],
                 hits.hits_object[part], hits.wall_incidence[part])
        return hits

    def ir_noise_free(self, hits: BatchHits) -> FloatArray:
        """(N, 8) `World.ir_noise_free` of each world."""
        d = np.empty((hits.depth.shape[0], self.n_ir))
        ir_depths(hits.depth, self.ir_back, self.ir_axial, d)
        curve = self.ir_curve(d)
        if not self.ir_uniform:
            part = slice(0, self.n_ir)
            hit = np.where(hits.hits_object[:, part],
                           hits.item_index[:, 1, part] + self.geometry.n_walls,
                           hits.item_index[:, 0, part])
            curve = curve * self.geometry.hit_reflectivity[hit]
        out: FloatArray = np.matmul(self.ir_mean, curve[:, :, None])[:, :, 0]
        return out

    def readings(self, value: FloatArray, noise: FloatArray | None, sigma: float
                 ) -> npt.NDArray[np.int64]:
        """`World._noisy_reading` of (N, 8) values with (N, 8) standard normals (or none)."""
        out = np.empty(value.shape, dtype=np.int64)
        flat_noise = self._no_noise if noise is None else np.ascontiguousarray(noise).ravel()
        kernels.readings(np.ascontiguousarray(value).ravel(), flat_noise, sigma,
                         float(READING_MAX), out.reshape(-1))
        return out

    def colour_range(self, hits: BatchHits) -> FloatArray:
        """(N, groups) `World.colour_range` of each world."""
        inv = np.empty((hits.depth.shape[0], self.n_colour))
        red_inverse(hits.depth, hits.item_index, self.n_ir, self.red_by_index, inv)
        out: FloatArray = np.matmul(self.cr_groups, inv[:, :, None])[:, :, 0]
        return out

    def camera(self, hits: BatchHits, rngs: list[np.random.Generator]) -> Frame:
        """(N, H, W, 3) `World.camera` frames, world n's noise offset from rngs[n] (as
        `CameraRenderer.render` draws it), drawn by its kernel with its tables."""
        r = self.renderer
        frames = np.empty((len(rngs), r.height, r.width, 3), np.uint8)
        offsets = np.zeros(len(rngs), dtype=np.intp)
        if r.noise is not None:
            offsets[:] = [int(rng.integers(0, NOISE_BANK)) for rng in rngs]
        # the renderer's own kernel tables (private to it; tests hold the frames to render's)
        tables = [getattr(r, name) for name in ("_kernel_edges", "_object_top_edge", "_colours")]
        draw_frames(hits.depth, hits.item_index, hits.wall_incidence, self.camera_start,
                    r.cos_col, tables[0], tables[1], tables[2], SHADES,
                    r.noise if r.noise is not None else self._no_bytes, offsets, frames)
        return frames
