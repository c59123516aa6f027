"""The RL task's perception and cost for N robots at once, the same numbers as one at a time.

`colour_sectors_batch` is `sensing.colour_sectors` of N frames: one compiled pass counts each
column's red pixels (`red_columns`, by a table of `features.colour_mask`'s own decisions with
`red_threshold`'s rule for every (R, max(G, B)) pair), then each sector sums its columns'
weighted counts in column order, as `np.bincount` does for one frame, so every cs is the
single function's bit for bit.
`colour_sectors_batch_reference` gets the same from `colour_mask` itself (tests hold the
compiled pass to it). `step_costs` and `observations` are `KheperaRLEnv.cost` and `.vector`
of N steps (stacked dot products, computed as numpy computes the single one).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import numpy.typing as npt
from numba import njit

from controller.features import MAX_READING, FloatArray, colour_mask
from controller.rl.actions import Action
from controller.rl.config import RLConfig
from controller.rl.costs import RED_WEIGHTS
from controller.rl.sensing import ColourSectors, red_threshold

Frames = npt.NDArray[np.uint8]  # (N, H, W, 3) RGB
_FORWARD = int(Action.FORWARD)  # an enum member's lookup costs more than the comparison


@lru_cache(maxsize=16)
def red_table(red_min: int, red_ratio: float) -> npt.NDArray[np.uint8]:
    """(256 · 256,) 1 where `colour_mask` with `red_threshold(red_min, red_ratio)` calls a
    pixel red, indexed by R · 256 + max(G, B): the rule looks at nothing else, so the table,
    filled by colour_mask itself on every (R, max(G, B)) pair, is that rule."""
    r, other = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    frame = np.stack([r, other, other], axis=-1).astype(np.uint8)  # (256, 256, 3)
    table = colour_mask(frame, "red", red_threshold(red_min, red_ratio)).astype(np.uint8)
    table.setflags(write=False)
    return table.reshape(-1)


@njit(cache=True, nogil=True)
def red_columns(frames: Frames, table: npt.NDArray[np.uint8],
                out: npt.NDArray[np.int64]) -> None:
    """out (N, W): per frame and column, the pixels `table` (`red_table`) calls red."""
    for n in range(frames.shape[0]):
        for c in range(frames.shape[2]):
            out[n, c] = 0
        for row in range(frames.shape[1]):
            for c in range(frames.shape[2]):
                other = max(frames[n, row, c, 1], frames[n, row, c, 2])
                out[n, c] += table[np.intp(frames[n, row, c, 0]) * 256 + np.intp(other)]


@njit(cache=True, nogil=True)
def _sector_sums(counts: npt.NDArray[np.int64], weight: FloatArray,
                 sector: npt.NDArray[np.int64], scale: float, out: FloatArray) -> None:
    for n in range(counts.shape[0]):
        for k in range(out.shape[1]):
            out[n, k] = 0.0
        for c in range(counts.shape[1]):
            out[n, sector[c]] += counts[n, c] * weight[c]
        for k in range(out.shape[1]):
            out[n, k] = scale * out[n, k]


def colour_sectors_batch(frames: Frames, sectors: ColourSectors, red_min: int,
                         red_ratio: float, cs_per_pixel: float) -> FloatArray:
    """(N, 8) `sensing.colour_sectors` of each of frames (N, H, W, 3)."""
    if frames.ndim != 4 or frames.shape[2] != sectors.width or frames.shape[3] != 3:
        raise ValueError(f"frames must be N×H×{sectors.width}×3, got shape {frames.shape}")
    counts = np.empty((frames.shape[0], frames.shape[2]), dtype=np.int64)
    red_columns(np.ascontiguousarray(frames), red_table(red_min, red_ratio), counts)
    return _weighted(counts, sectors, cs_per_pixel)


def colour_sectors_batch_reference(frames: Frames, sectors: ColourSectors, red_min: int,
                                   red_ratio: float, cs_per_pixel: float) -> FloatArray:
    """`colour_sectors_batch` by `features.colour_mask` over all frames at once."""
    n, h, w = frames.shape[:3]
    mask = colour_mask(np.ascontiguousarray(frames).reshape(n * h, w, 3), "red",
                       red_threshold(red_min, red_ratio))
    return _weighted(mask.reshape(n, h, w).sum(axis=1), sectors, cs_per_pixel)


def _weighted(counts: npt.NDArray[np.int64], sectors: ColourSectors, scale: float
              ) -> FloatArray:
    weighted = np.empty((counts.shape[0], sectors.n_sectors))
    _sector_sums(counts.astype(np.int64), sectors.weight, sectors.sector.astype(np.int64),
                 scale, weighted)
    return weighted


def observations(readings: npt.NDArray[np.int64], cs: FloatArray, cs_high: float
                 ) -> npt.NDArray[np.float32]:
    """(N, 16) `KheperaRLEnv.vector`: normalised proximity, then cs capped at `cs_high`."""
    norm = readings / MAX_READING  # as normalise_proximity with no floor
    return np.concatenate([norm, np.minimum(cs, cs_high)], axis=1).astype(np.float32)


def step_costs(actions: npt.NDArray[np.int64], proximity_norm: FloatArray, cs: FloatArray,
               config: RLConfig) -> FloatArray:
    """(N,) `KheperaRLEnv.cost` of each step: collision (`costs.bumped`) + turn + red term."""
    forward = actions == _FORWARD
    near = proximity_norm[:, config.collision_sensors].max(axis=1)
    hit = np.where(forward & (near >= config.collision_threshold), config.collision_cost, 0.0)
    turn = np.where(forward, 0.0, config.turn_cost)
    red = -np.matmul(cs[:, None, :], RED_WEIGHTS[:, None])[:, 0, 0]  # costs.red_cost
    out: FloatArray = hit + turn + red
    return out
