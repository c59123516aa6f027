"""What the learned policy perceives, computed identically on hardware and in simulation.

- Proximity: the 8 raw readings (0..1023) divided by 1023.
- Colour sectors cs: a real Khepera has no "colour range sensor", so cs comes from the camera.
  The image's columns are grouped into the 8 angular sectors of the chapter's colour rays
  (160°, leftmost first); the red pixels of each sector, weighted as `ColourSectors` explains,
  are scaled by `cs_per_pixel`. A column of an object at distance d shows a number of pixels of
  its colour proportional to 1/d, which is what the chapter's cs = 25/3 · Σ_{3 rays} 1/d sums.
  The scale is fitted against the simulator's colour range values (`fit_cs_scale`); it depends
  on the objects' height, so a different arena or a real room may need its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
N_PROXIMITY = 8
N_SECTORS = 8
MAX_READING = 1023.0


@dataclass(frozen=True)
class Observation:
    proximity: FloatArray  # (8,) normalised 0..1, PROTOCOL.md order
    cs: FloatArray  # (8,) colour sectors, the chapter's units, left to right

    @property
    def sum_cs(self) -> float:
        return float(self.cs.sum())


def normalise_proximity(raw: tuple[int, ...] | npt.ArrayLike) -> FloatArray:
    values = np.asarray(raw, dtype=np.float64)
    if values.shape != (N_PROXIMITY,):
        raise ValueError(f"expected {N_PROXIMITY} proximity readings, got shape {values.shape}")
    if np.any(values < 0) or np.any(values > MAX_READING):
        raise ValueError(f"proximity readings must be within 0..1023, got {values.tolist()}")
    return values / MAX_READING


def red_mask(frame: npt.NDArray[np.uint8], red_min: int, red_ratio: float) -> npt.NDArray[np.bool_]:
    """Pixels whose red channel is bright and dominates green and blue."""
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"expected an H×W×3 RGB frame, got shape {frame.shape}")
    rgb = frame.astype(np.float32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r >= red_min) & (r > red_ratio * g) & (r > red_ratio * b)


class ColourSectors:
    """cs from camera frames: the red pixels of the columns in each of 8 angular sectors.

    A pinhole camera (focal length f = (W/2)/tan(fov/2) px) sees column i along
    α_i = −atan((i + ½ − W/2)/f); an object at distance d fills about f·h / (d cos α_i) rows
    of that column. Column i is assigned to the sector of the chapter's arc (`arc_deg`, 8 × 3
    rays, leftmost first) that contains α_i and weighted by cos α_i / n_k, n_k the number of
    columns in its sector, so `cs_per_pixel` · Σ weighted red pixels estimates 25/3 · Σ_3 1/d.
    Columns outside the arc are ignored; the camera needs a field of view of at least the arc.
    """

    def __init__(self, width: int, fov_deg: float, arc_deg: float = 160.0,
                 n_sectors: int = N_SECTORS) -> None:
        if width < n_sectors:
            raise ValueError(f"image width {width} is smaller than {n_sectors} sectors")
        if not 0 < fov_deg < 180:
            raise ValueError(f"camera field of view must be within (0, 180) deg, got {fov_deg}")
        focal = (width / 2.0) / np.tan(np.radians(fov_deg) / 2.0)
        angles = -np.degrees(np.arctan((np.arange(width) + 0.5 - width / 2.0) / focal))
        sector = np.floor((arc_deg / 2.0 - angles) / (arc_deg / n_sectors)).astype(int)
        inside = (sector >= 0) & (sector < n_sectors)
        counts = np.bincount(sector[inside], minlength=n_sectors)
        if np.any(counts == 0):
            raise ValueError(f"a {width}-column camera with a {fov_deg}° field of view leaves "
                             f"colour sectors of the {arc_deg}° arc without columns")
        self.width = width
        self.n_sectors = n_sectors
        self.sector = np.where(inside, sector, 0)
        self.weight = np.where(inside, np.cos(np.radians(angles)) / counts[self.sector], 0.0)

    def weighted_pixels(self, mask: npt.NDArray[np.bool_]) -> FloatArray:
        if mask.shape[1] != self.width:
            raise ValueError(f"frame is {mask.shape[1]} columns wide, expected {self.width}")
        per_column = mask.sum(axis=0) * self.weight
        return np.bincount(self.sector, weights=per_column,
                           minlength=self.n_sectors).astype(np.float64)


def fit_cs_scale(pixels: FloatArray, cs_true: FloatArray) -> float:
    """Least-squares scale κ (through the origin) with cs_true ≈ κ · pixels."""
    p = np.asarray(pixels, dtype=np.float64).ravel()
    c = np.asarray(cs_true, dtype=np.float64).ravel()
    if p.shape != c.shape or not np.any(p > 0):
        raise ValueError("need matching pixel counts and cs values, with some red pixels")
    return float(p @ c / (p @ p))


def colour_sectors(frame: npt.NDArray[np.uint8], sectors: ColourSectors, red_min: int,
                   red_ratio: float, cs_per_pixel: float) -> FloatArray:
    """The 8 cs values of one frame."""
    return cs_per_pixel * sectors.weighted_pixels(red_mask(frame, red_min, red_ratio))
