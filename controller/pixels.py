"""Compiled (numba) passes of `extract_features`: every colour's pixel count and coordinate sums
in one loop over the frame.

Why: the numpy classifier (`features.colour_mask`, three masks of a handful of whole-frame
operations each, then a boolean gather per colour) costs more per control step than the
simulator's whole step. Why bit for bit: counts and coordinate sums are integers, so the
centroid `sum / count` is the float64 mean numpy takes of the same coordinates (its float
sum of integers below 2**53 is exact in any order). Two passes: `colour_sums` for red, green
and blue by the integer dominance rule (`ratio` 0), and `hue_sums` for any number of colours
by hue rules (`features.HueThreshold`, integer arithmetic too); a float32 ratio rule, or
dominance and hue rules mixed, go through the numpy classifier.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit


@njit(cache=True, nogil=True)
def colour_sums(frame: npt.NDArray[np.uint8], min_level: npt.NDArray[np.int64],
                margin: npt.NDArray[np.int64], out: npt.NDArray[np.int64]) -> None:
    """out[c] = (count, Σx, Σy) of the pixels whose channel c is >= min_level[c] and beats
    both other channels by >= margin[c] (integer difference), for c = red, green, blue."""
    # Branch-free: a frame's camera noise puts pixels on either side of the thresholds at
    # random, and a mispredicted branch per test cost more than the tests themselves (about
    # half the pass); the sums stay in registers, y is multiplied in once per row.
    lr, lg, lb = np.int64(min_level[0]), np.int64(min_level[1]), np.int64(min_level[2])
    mr, mg, mb = np.int64(margin[0]), np.int64(margin[1]), np.int64(margin[2])
    nr = xr = yr = ng = xg = yg = nb = xb = yb = np.int64(0)
    for y in range(frame.shape[0]):
        row_nr = row_xr = row_ng = row_xg = row_nb = row_xb = np.int64(0)
        for x in range(frame.shape[1]):
            r, g, b = np.int64(frame[y, x, 0]), np.int64(frame[y, x, 1]), np.int64(frame[y, x, 2])
            is_r = (r >= lr) & (r - max(g, b) >= mr)
            is_g = (g >= lg) & (g - max(b, r) >= mg)
            is_b = (b >= lb) & (b - max(r, g) >= mb)
            row_nr += is_r
            row_xr += x if is_r else 0
            row_ng += is_g
            row_xg += x if is_g else 0
            row_nb += is_b
            row_xb += x if is_b else 0
        nr, xr, yr = nr + row_nr, xr + row_xr, yr + y * row_nr
        ng, xg, yg = ng + row_ng, xg + row_xg, yg + y * row_ng
        nb, xb, yb = nb + row_nb, xb + row_xb, yb + y * row_nb
    out[0, 0], out[0, 1], out[0, 2] = nr, xr, yr
    out[1, 0], out[1, 1], out[1, 2] = ng, xg, yg
    out[2, 0], out[2, 1], out[2, 2] = nb, xb, yb


@njit(cache=True, nogil=True)
def hue_sums(frame: npt.NDArray[np.uint8], min_level: npt.NDArray[np.int64],
             margin: npt.NDArray[np.int64], hue: npt.NDArray[np.int64],
             half_width: npt.NDArray[np.int64], out: npt.NDArray[np.int64]) -> None:
    """out[k] = (count, Σx, Σy) of the pixels that colour k's hue rule takes
    (`features.HueThreshold`: max channel >= min_level[k], chroma >= margin[k], hue within
    half_width[k] degrees of hue[k], in integers), for k = 0 .. len(hue) − 1."""
    k_n = hue.shape[0]
    least = margin[0]  # a pixel of less chroma than every rule asks for is no colour's
    for k in range(k_n):
        least = min(least, margin[k])
    counts = np.zeros(k_n, dtype=np.int64)
    xs = np.zeros(k_n, dtype=np.int64)
    ys = np.zeros(k_n, dtype=np.int64)
    row_n = np.zeros(k_n, dtype=np.int64)
    row_x = np.zeros(k_n, dtype=np.int64)
    for y in range(frame.shape[0]):
        row_n[:] = 0
        row_x[:] = 0
        for x in range(frame.shape[1]):
            r, g, b = np.int64(frame[y, x, 0]), np.int64(frame[y, x, 1]), np.int64(frame[y, x, 2])
            top, low = max(r, g, b), min(r, g, b)
            chroma = top - low
            if chroma < least:  # greys (walls, floor, background): most of a frame
                continue
            if top == r:
                num = 60 * (g - b)
            elif top == g:
                num = 60 * (b - r) + 120 * chroma
            else:
                num = 60 * (r - g) + 240 * chroma
            for k in range(k_n):
                d = num - hue[k] * chroma
                if d > 180 * chroma:
                    d -= 360 * chroma
                if d < -180 * chroma:
                    d += 360 * chroma
                if top >= min_level[k] and chroma >= margin[k] and \
                        abs(d) <= half_width[k] * chroma:
                    row_n[k] += 1
                    row_x[k] += x
        for k in range(k_n):
            counts[k] += row_n[k]
            xs[k] += row_x[k]
            ys[k] += y * row_n[k]
    for k in range(k_n):
        out[k, 0], out[k, 1], out[k, 2] = counts[k], xs[k], ys[k]
