"""The colour camera: one ray per image column, a pinhole projection of walls and cylinders.

Column i looks along −atan((i + ½ − W/2) / f) from the heading (column 0 is leftmost), with the
focal length f = (W/2) / tan(fov/2) in pixels, square pixels, the camera at the robot centre at
`mount_height_mm`. A surface at depth z (distance along the ray × cos of the column angle) spans
rows H/2 − f·(top − h_cam)/z to H/2 + f·h_cam/z. Per column the nearest wall is drawn (grey, shaded
by the angle of incidence) with the floor below it and the background above it, then the nearest
object in front of that wall in its flat colour; Gaussian noise is added per channel (from a
bank drawn once from the seed, see `CameraRenderer`). A column that hits no wall shows the
horizon: floor below the centre row, background above.

Pixel counts (khepera2, 80×60, 60° field of view, camera 40 mm high, the `efsm` landmarks:
radius 20 mm, height 60 mm), object straight ahead, pixels within 60 of the object's colour in
every channel (`colour_pixels`), checked by `tests/sim/test_world_camera.py`: about 100 pixels
("observed") when the robot centre is about 340 mm from the object centre, about 600 pixels
("reached") at about 145 mm, i.e. ~90 mm of free floor between the robot's front and the object.
`OBSERVED_DISTANCE_MM` and `REACHED_DISTANCE_MM` record these numbers.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from protocol.robot_model import CameraModel
from sim_backend.arena import Arena
from sim_backend.raycast import FloatArray, Geometry, RayHits
from sim_backend.sensors import RayFan

Frame = npt.NDArray[np.uint8]

OBSERVED_DISTANCE_MM = 340.0  # efsm landmark ahead → about 100 pixels of its colour
REACHED_DISTANCE_MM = 145.0  # efsm landmark ahead → about 600 pixels of its colour
NOISE_BANK = 1 << 18
SHADES = 32


class CameraRenderer:
    """Renders frames from the hits of its column rays (`fan`), cast by the World."""

    def __init__(self, model: CameraModel, arena: Arena, geometry: Geometry,
                 rng: np.random.Generator) -> None:
        w, h = model.width, model.height
        self.width, self.height = w, h
        self.focal = (w / 2.0) / math.tan(math.radians(model.fov_deg) / 2.0)
        self.mount = model.mount_height_mm
        offsets = np.arange(w) + 0.5 - w / 2.0
        angles = -np.arctan(offsets / self.focal)
        zeros = [0.0] * w
        self.fan = RayFan(zeros, zeros, [float(a) for a in angles])
        self.cos_col = np.cos(angles)
        self.rows = (np.arange(h, dtype=np.float64) + 0.5)[:, None]  # (H, 1)
        self.geometry = geometry
        self.wall_top = arena.wall_height - self.mount
        self.object_top = geometry.object_height - self.mount
        # Noise comes from a bank drawn once from the seed (Gaussian, cut at ±4σ); each frame
        # adds a window of it at a random offset. Drawing 14,400 Gaussians per frame would cost
        # more than the rest of a control step; per-pixel statistics are the same. Palette
        # colours are kept within [cut, 255 − cut], so adding the noise as wrapping uint8
        # arithmetic never wraps and needs no clipping.
        self.cut = min(64, math.ceil(4 * model.noise_sigma))
        self.noise: npt.NDArray[np.uint8] | None = None
        if model.noise_sigma > 0:
            bank = np.clip(np.rint(rng.normal(0.0, model.noise_sigma, NOISE_BANK + h * w * 3)),
                           -self.cut, self.cut)
            self.noise = bank.astype(np.int16).astype(np.uint8)  # two's complement wrap
        # Each pixel gets a palette label: 0 background, 1 floor, 2 + column for that column's
        # wall, 2 + W + k for object k; the frame is one `take` from the (labels, 3) palette.
        n_labels = 2 + w + len(arena.objects)
        self.label_dtype = np.uint8 if n_labels <= 256 else np.uint16
        self.wall_label = (2 + np.arange(w)).astype(self.label_dtype)[None, :]
        # wall·wall_label + floor·floor_step, in wrapping unsigned arithmetic, is 1 on the floor
        self.floor_step = (1 - self.wall_label.astype(np.int64)).astype(self.label_dtype)
        self.object_label = (2 + w + np.arange(len(arena.objects))).astype(self.label_dtype)
        self.palette = np.zeros((n_labels, 3), dtype=np.uint8)
        fixed = np.array([arena.background_colour, arena.floor_colour], dtype=np.float64)
        self.palette[:2] = self._palette_colours(fixed)
        self.palette[2 + w:] = self._palette_colours(geometry.object_colour)
        # walls are shaded 0.7..1.0 by the angle of incidence, in SHADES levels
        levels = 0.7 + 0.3 * np.linspace(0.0, 1.0, SHADES)
        wall_rgb = np.array(arena.wall_colour, dtype=np.float64)
        self.wall_shades = self._palette_colours(wall_rgb[None, :] * levels[:, None])

    def _palette_colours(self, rgb: FloatArray) -> npt.NDArray[np.uint8]:
        packed: npt.NDArray[np.uint8] = np.clip(np.rint(rgb), self.cut, 255 - self.cut).astype(
            np.uint8)
        return packed

    def render(self, hits: RayHits, dx: FloatArray, dy: FloatArray,
               rng: np.random.Generator) -> Frame:
        geo, rows, f, half = self.geometry, self.rows, self.focal, self.height / 2.0
        inv_z = 1.0 / np.maximum(hits.wall_t * self.cos_col, 1e-6)
        wall = (rows >= half - f * self.wall_top * inv_z).astype(self.label_dtype)
        floor = (rows >= half + f * self.mount * inv_z).astype(self.label_dtype)
        label = wall * self.wall_label + floor * self.floor_step  # 0, 1 or 2 + column
        front = hits.hits_object
        if front.any():
            idx = np.maximum(hits.object_index, 0)
            inv_zo = 1.0 / np.maximum(hits.object_t * self.cos_col, 1e-6)
            mask = ((rows >= half - f * self.object_top[idx] * inv_zo)
                    & (rows < half + f * self.mount * inv_zo) & front)
            label = np.where(mask, self.object_label[idx], label)
        normal = geo.wall_normal[np.maximum(hits.wall_index, 0)]
        incidence = np.abs(normal[:, 0] * dx + normal[:, 1] * dy)
        shade = (incidence * (SHADES - 1)).astype(np.intp)
        self.palette[2:2 + self.width] = self.wall_shades[shade]
        frame: Frame = self.palette.take(label, axis=0)
        if self.noise is not None:
            start = int(rng.integers(0, NOISE_BANK))
            frame += self.noise[start:start + frame.size].reshape(frame.shape)
        return frame


def colour_pixels(frame: Frame, rgb: tuple[int, int, int], tolerance: int = 60) -> int:
    """Number of pixels within `tolerance` of `rgb` in every channel."""
    diff = np.abs(frame.astype(np.int16) - np.array(rgb, dtype=np.int16))
    return int((diff <= tolerance).all(axis=2).sum())
