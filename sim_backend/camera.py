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
radius 20 mm, height 60 mm), object straight ahead, pixels of the object's colour as the
controller classifies them (`controller.features.colour_mask`, default thresholds; the simulator
does not import the controller, so the calibration is the test that uses both,
`tests/sim/test_world_camera.py`): about 100 pixels
("observed") when the robot centre is about 340 mm from the object centre, about 600 pixels
("reached") at about 145 mm, i.e. ~90 mm of free floor between the robot's front and the object.
`OBSERVED_DISTANCE_MM` and `REACHED_DISTANCE_MM` record these numbers.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from protocol.robot_model import CameraModel
from sim_backend import kernels
from sim_backend.arena import Arena
from sim_backend.raycast import FloatArray, Geometry, RayHits
from sim_backend.sensors import RayFan

Frame = npt.NDArray[np.uint8]

OBSERVED_DISTANCE_MM = 340.0  # efsm landmark ahead → about 100 pixels of its colour
REACHED_DISTANCE_MM = 145.0  # efsm landmark ahead → about 600 pixels of its colour
NOISE_BANK = 1 << 18
SHADES = 32
BACKGROUND, FLOOR, WALL, OBJECT = range(4)  # palette blocks of one entry per column


@lru_cache(maxsize=8)
def _column_tables(width: int, height: int) -> tuple[npt.NDArray[np.uint16], ...]:
    """Label columns by the rows where things start, indexed by a·(H + 1) + b, a, b in 0..H.

    walls[a, b]: background above row a, wall from a, floor from b (the floor wins);
    spans[a, b]: the object's block on rows a..b−1, 0 elsewhere. Values are palette blocks
    times `width`, so adding the column number gives the palette index."""
    rows = np.arange(height)
    a = np.arange(height + 1)[:, None, None]
    b = np.arange(height + 1)[None, :, None]
    walls = np.where(rows >= b, FLOOR, np.where(rows >= a, WALL, BACKGROUND)) * width
    spans = np.where((rows >= a) & (rows < b), OBJECT, BACKGROUND) * width
    return (walls.reshape(-1, height).astype(np.uint16),
            spans.reshape(-1, height).astype(np.uint16))


class CameraRenderer:
    """Renders frames from the hits of its column rays (`fan`), cast by the World: by a
    compiled kernel (`kernels.draw_frame`, run by run down each column), or, with
    `reference`, by the numpy rendering below, which the kernel is held to bit for bit.

    Each column is a run of background, wall and floor rows with perhaps an object's rows on
    top, so a frame is the column label patterns looked up by where each run starts
    (`_column_tables`), a per-column palette, one `take`, and a window of a noise bank: a
    handful of whole-array operations instead of several per pixel mask."""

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
        self.geometry = geometry
        self.wall_top = arena.wall_height - self.mount
        self.object_top = geometry.object_height - self.mount
        # Row r (centre r + ½) shows a surface edge at row coordinate e iff r + ½ >= e, i.e.
        # r >= ceil(e − ½); the edges are e = H/2 ∓ f·height/z, computed as ∓f·height / z +
        # (H/2 − ½), the fewest calls (tests/sim/test_world_fastpath.py holds it to a
        # per-pixel rendering).
        self._half = h / 2.0
        # edges[0] = the wall's top and floor edges, edges[1] = the object's, per column, over
        # z; the object's top row is filled in per frame (index −1, no object: the pad entry)
        self._edges = np.empty((2, 2, w))
        self._edges[0, 0] = -(self.focal * self.wall_top)
        self._edges[:, 1] = self.focal * self.mount
        self._object_top_edge = np.append(-(self.focal * self.object_top), 0.0)
        self._wall_table, self._span_table = _column_tables(w, h)
        self._columns = np.arange(w, dtype=np.uint16)[:, None]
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
        # The palette holds RGB + a pad byte per entry, viewed as uint32, so the frame's
        # gather moves 4-byte words; OpenCV then drops the pad channel.
        self.palette = np.zeros((4 * w, 4), dtype=np.uint8)
        fixed = np.array([arena.background_colour, arena.floor_colour], dtype=np.float64)
        rgb = self._palette_colours(fixed)
        self.palette[BACKGROUND * w:(BACKGROUND + 1) * w, :3] = rgb[0]
        self.palette[FLOOR * w:(FLOOR + 1) * w, :3] = rgb[1]
        self.palette32 = self.palette.view(np.uint32).reshape(-1)
        self.object_colours32 = self._packed(self._palette_colours(
            np.concatenate([geometry.object_colour, [[0.0, 0.0, 0.0]]])))  # pad entry: −1
        # walls are shaded 0.7..1.0 by the angle of incidence, in SHADES levels
        levels = 0.7 + 0.3 * np.linspace(0.0, 1.0, SHADES)
        wall_rgb = np.array(arena.wall_colour, dtype=np.float64)
        self.wall_shades32 = self._packed(
            self._palette_colours(wall_rgb[None, :] * levels[:, None]))
        # the compiled kernel's view of the same tables: (k, 3) colours, the fixed edges
        self.reference = False
        self._colours = np.concatenate([self.palette.reshape(4, w, 4)[:2, 0, :3],
                                        self._rgb(self.wall_shades32),
                                        self._rgb(self.object_colours32)])
        self._kernel_edges = np.array([self._edges[0, 0, 0], self._edges[0, 1, 0],
                                       self._half - 0.5])
        self._no_noise = np.zeros(0, dtype=np.uint8)

    @staticmethod
    def _rgb(packed: npt.NDArray[np.uint32]) -> npt.NDArray[np.uint8]:
        return np.ascontiguousarray(packed.view(np.uint8).reshape(-1, 4)[:, :3])

    def _palette_colours(self, rgb: FloatArray) -> npt.NDArray[np.uint8]:
        packed: npt.NDArray[np.uint8] = np.clip(np.rint(rgb), self.cut, 255 - self.cut).astype(
            np.uint8)
        return packed

    @staticmethod
    def _packed(rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint32]:
        out = np.zeros((rgb.shape[0], 4), dtype=np.uint8)
        out[:, :3] = rgb
        packed: npt.NDArray[np.uint32] = out.view(np.uint32).reshape(-1)
        return packed

    def render(self, hits: RayHits, rng: np.random.Generator, first: int = 0) -> Frame:
        """The frame of the hits of rays `first`, `first` + 1, … (one per column), by the
        compiled kernel (`kernels.draw_frame`), or by `render_reference` if `reference` is
        set; both draw the same noise offset."""
        if self.reference:
            return self.render_reference(hits.part(slice(first, first + self.width)), rng)
        offset = int(rng.integers(0, NOISE_BANK)) if self.noise is not None else 0
        frame: Frame = np.empty((self.height, self.width, 3), dtype=np.uint8)
        kernels.draw_frame(
            hits.depth, hits.item_index, hits.wall_incidence, first, self.cos_col,
            self._kernel_edges, self._object_top_edge, self._colours, SHADES,
            self.noise if self.noise is not None else self._no_noise, offset, frame)
        return frame

    def render_reference(self, hits: RayHits, rng: np.random.Generator) -> Frame:
        """`render` in numpy: the reference the compiled kernel is held to, bit for bit."""
        w, h1 = self.width, self.height + 1
        front = hits.hits_object
        # walls, and objects if one is in front anywhere, in one pass: rows[i] = (first row at
        # or below the top edge, first at or below the floor edge) for i = wall, object
        n = 2 if np.count_nonzero(front) else 1
        edges = self._edges[:n]
        if n == 2:
            idx = hits.object_index
            edges[1, 0] = self._object_top_edge[idx]
            self.palette32[OBJECT * w:(OBJECT + 1) * w] = self.object_colours32[idx]
        z = np.maximum(hits.depth[:n] * self.cos_col, 1e-6)  # (n, W)
        rows = np.ceil(edges / z[:, None, :] + (self._half - 0.5))
        rows = np.minimum(np.maximum(rows, 0.0), self.height).astype(np.intp)
        starts = rows[:, 0] * h1 + rows[:, 1]  # (n, W): rows of the column tables
        labels = self._wall_table.take(starts[0], axis=0)  # (W, H)
        if n == 2:
            starts[1] *= front  # no object in front: the empty span
            np.maximum(labels, self._span_table.take(starts[1], axis=0), out=labels)
        shade = (hits.wall_incidence * (SHADES - 1)).astype(np.intp)
        self.palette32[WALL * w:(WALL + 1) * w] = self.wall_shades32[shade]
        labels += self._columns
        # gather column-major (contiguous indices gather faster), then OpenCV transposes
        columns = self.palette32.take(labels).view(np.int32)  # (W, H)
        rgba = cv2.transpose(columns).view(np.uint8).reshape(self.height, w, 4)
        frame: Frame = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        if self.noise is not None:
            offset = int(rng.integers(0, NOISE_BANK))
            frame += self.noise[offset:offset + frame.size].reshape(frame.shape)
        return frame

