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
    out[:] = 0
    for y in range(frame.shape[0]):
        for x in range(frame.shape[1]):
            r, g, b = np.int64(frame[y, x, 0]), np.int64(frame[y, x, 1]), np.int64(frame[y, x, 2])
            if r >= min_level[0] and r - max(g, b) >= margin[0]:
                out[0, 0] += 1
                out[0, 1] += x
                out[0, 2] += y
            if g >= min_level[1] and g - max(b, r) >= margin[1]:
                out[1, 0] += 1
                out[1, 1] += x
                out[1, 2] += y
            if b >= min_level[2] and b - max(r, g) >= margin[2]:
                out[2, 0] += 1
                out[2, 1] += x
                out[2, 2] += y
