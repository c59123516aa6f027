"""Sensor models: the IR response curve, ray fans in the body frame, ambient light, colour range.

IR (`interpolation="fit"`): r(d) = min(r_max, a + b / (d + c)^p), fitted to the preset's table by
a grid over (c, p) with a minimax (Lawson-reweighted) relative least-squares fit of (a, b). On the
Khepera white-paper table every point is within 2.3 %. Below the first table distance the reading
saturates at r_max; between the last table point and `range_mm` it tapers linearly to 0; beyond
`range_mm` it is 0. `"linear"` is piecewise linear through the points (the chapter's ps(d)·1023).
A sensor's noise-free reading is the mean over its rays of r(d_ray) · reflectivity of the surface
the ray hits, d measured from the sensor position; Gaussian noise is then added in reading space.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from protocol.robot_model import IRResponse
from sim_backend.raycast import FloatArray

READING_MAX = 1023


@lru_cache(maxsize=16)
def fit_ir_table(table: tuple[tuple[float, float], ...]) -> tuple[float, float, float, float]:
    """(a, b, c, p) of r(d) = min(r_max, a + b / (d + c)^p), minimising the worst relative error."""
    x = np.array([d for d, _ in table], dtype=np.float64)
    y = np.array([r for _, r in table], dtype=np.float64)
    cs = np.linspace(-0.95 * x[0], 2.0 * x[-1], 96)
    ps = np.linspace(0.3, 4.0, 38)
    cg, pg = (g.ravel() for g in np.meshgrid(cs, ps))
    f = (x[None, :] + cg[:, None]) ** -pg[:, None]  # (grid, points)
    u = 1.0 / y[None, :]
    v = f / y[None, :]
    w = np.full(f.shape, 1.0 / len(x))
    a = b = err = np.zeros(len(cg))
    for _ in range(30):
        suu, suv, svv = (w * u * u).sum(1), (w * u * v).sum(1), (w * v * v).sum(1)
        su, sv = (w * u).sum(1), (w * v).sum(1)
        det = suu * svv - suv * suv
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (su * svv - sv * suv) / det
            b = (suu * sv - suv * su) / det
        pred = np.minimum(y.max(), a[:, None] + b[:, None] * f)
        e = np.abs(pred / y[None, :] - 1.0)
        err = np.where(np.isfinite(e).all(1) & (b > 0), e.max(1), np.inf)
        w = w * (e + 1e-9)
        w /= w.sum(1, keepdims=True)
    best = int(np.argmin(err))
    return float(a[best]), float(b[best]), float(cg[best]), float(pg[best])


class IRCurve:
    """Noise-free reading of one ray against a white surface, as a function of distance.

    Evaluated through a dense lookup table (0.05 mm steps) so a step's rays cost one np.interp.
    """

    def __init__(self, ir: IRResponse) -> None:
        self.interpolation = ir.interpolation
        self.xs = np.array([d for d, _ in ir.table], dtype=np.float64)
        self.ys = np.array([r for _, r in ir.table], dtype=np.float64)
        self.range = ir.range_mm
        self.r_max = float(self.ys.max())
        if ir.interpolation == "linear":
            grid, values = self.xs, self.ys
        else:
            self.params = fit_ir_table(tuple((float(d), float(r)) for d, r in ir.table))
            grid = np.arange(0.0, self.range + 0.05, 0.05)
            values = self.exact(grid)
        keep = grid <= self.range
        self.grid = np.append(grid[keep], self.range)
        self.values = np.append(values[keep], np.interp(self.range, grid, values))

    def exact(self, d: FloatArray) -> FloatArray:
        """The fitted curve with its saturation and tail, without the lookup table."""
        a, b, c, p = self.params
        near = np.minimum(self.r_max, a + b * (np.maximum(d, self.xs[0]) + c) ** -p)
        r_last = float(np.minimum(self.r_max, a + b * (self.xs[-1] + c) ** -p))
        if self.range > self.xs[-1]:
            tail = r_last * (self.range - d) / (self.range - self.xs[-1])
        else:
            tail = np.zeros_like(d)
        out: FloatArray = np.where(d <= self.xs[-1], near, np.where(d <= self.range, tail, 0.0))
        return out

    def __call__(self, d: FloatArray) -> FloatArray:
        out: FloatArray = np.interp(d, self.grid, self.values, right=0.0)
        return out


class RayFan:
    """Rays fixed to the body: origins (x forward, y left) and directions, in body frame."""

    def __init__(self, x: list[float], y: list[float], angles_rad: list[float]) -> None:
        self.x = np.array(x, dtype=np.float64)
        self.y = np.array(y, dtype=np.float64)
        self.angle = np.array(angles_rad, dtype=np.float64)
        self.cos = np.cos(self.angle)
        self.sin = np.sin(self.angle)

    def __len__(self) -> int:
        return len(self.angle)

    def in_world(self, px: float, py: float, theta: float
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(ox, oy, dx, dy) in the world for a robot at (px, py) heading theta."""
        c, s = math.cos(theta), math.sin(theta)
        ox = px + c * self.x - s * self.y
        oy = py + s * self.x + c * self.y
        dx = c * self.cos - s * self.sin
        dy = s * self.cos + c * self.sin
        return ox, oy, dx, dy


def ir_fan(poses: list[tuple[float, float, float]], rays: int, spread_deg: float) -> RayFan:
    """`rays` rays per sensor pose (x, y, facing deg), spread evenly over ±spread_deg."""
    offsets = np.linspace(-spread_deg, spread_deg, rays) if rays > 1 else np.zeros(1)
    xs, ys, angles = [], [], []
    for x, y, facing in poses:
        for off in offsets:
            xs.append(x)
            ys.append(y)
            angles.append(math.radians(facing + float(off)))
    return RayFan(xs, ys, angles)


def colour_range_fan(rays: int, arc_deg: float) -> RayFan:
    """Rays from the robot centre, leftmost (+arc/2) first, to the rightmost (−arc/2)."""
    angles = np.radians(np.linspace(arc_deg / 2.0, -arc_deg / 2.0, rays))
    zeros = [0.0] * rays
    return RayFan(zeros, zeros, [float(a) for a in angles])


def colour_range_values(t: FloatArray, red: np.ndarray, groups: int, scale: float) -> FloatArray:
    """cs_k = scale · Σ 1/d over the k-th group of adjacent rays; only rays ending on red count."""
    inv = np.where(red, 1.0 / np.maximum(t, 1e-9), 0.0)
    out: FloatArray = scale * inv.reshape(groups, -1).sum(axis=1)
    return out


def ambient_light(sensor_x: FloatArray, sensor_y: FloatArray, facing: FloatArray,
                  lamps: FloatArray, dark: float) -> FloatArray:
    """Noise-free ambient readings: `dark` minus each lamp's drop, which falls with the
    angle between the sensor's facing and the lamp (cosine, 0 behind) and with distance
    (halved at `reach`). Lamps are rows (x, y, strength, reach); occlusion is ignored."""
    if lamps.shape[0] == 0:
        return np.full(sensor_x.shape, dark)
    vx = lamps[None, :, 0] - sensor_x[:, None]
    vy = lamps[None, :, 1] - sensor_y[:, None]
    dist = np.hypot(vx, vy)
    cos = (vx * np.cos(facing)[:, None] + vy * np.sin(facing)[:, None]) / np.maximum(dist, 1e-9)
    drop = lamps[None, :, 2] * np.maximum(cos, 0.0) / (1.0 + (dist / lamps[None, :, 3]) ** 2)
    out: FloatArray = dark - drop.sum(axis=1)
    return out
