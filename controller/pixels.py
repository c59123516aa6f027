"""Compiled (numba) pass of `extract_features`: every colour's pixel count and coordinate sums
in one loop over the frame.

Why: the numpy classifier (`features.colour_mask`, three masks of a handful of whole-frame
operations each, then a boolean gather per colour) costs more per control step than the
simulator's whole step. Why bit for bit: counts and coordinate sums are integers, so the
centroid `sum / count` is the float64 mean numpy takes of the same coordinates (its float
sum of integers below 2**53 is exact in any order). Only the integer rule (`ratio` 0) is
compiled; a float32 ratio rule goes through the numpy classifier.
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
