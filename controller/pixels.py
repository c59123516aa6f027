"""Compiled (numba) passes of `extract_features`: every colour's pixel count and coordinate sums
in one loop over the frame.

Why: the numpy classifier (`features.colour_mask`, three masks of a handful of whole-frame
operations each, then a boolean gather per colour) costs more per control step than the
simulator's whole step. Why bit for bit: counts and coordinate sums are integers, so the
centroid `sum / count` is the float64 mean numpy takes of the same coordinates (its float
sum of integers below 2**53 is exact in any order). Two passes: `colour_sums` for red, green
and blue by the integer dominance rule (`ratio` 0), and `hue_sums` for any number of colours
by hue rules (`features.HueThreshold`, integer arithmetic too); a float32 ratio rule, or
dominance and hue rules mixed, go through the numpy classifier. `colour_sums` computes in uint8
so that LLVM vectorises it (its comments say why that stays exact).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

#: pixels of one inner pass of `colour_sums`: at most 255, so that a pass's count of a colour
#: fits a uint8, and a multiple of 32 (an AVX2 register of uint8), so that of the passes a long
#: row splits into only the last leaves the vector loop a remainder
_PASS = 224
#: columns of one int32 partial sum in `_fold`: 255 · (0 + 1 + … + 2047) < 2**31
_FOLD = 2048


@njit(cache=True, nogil=True)
def colour_sums(frame: npt.NDArray[np.uint8], min_level: npt.NDArray[np.int64],
                margin: npt.NDArray[np.int64], out: npt.NDArray[np.int64]) -> None:
    """out[c] = (count, Σx, Σy) of the pixels whose channel c is >= min_level[c] and beats
    both other channels by >= margin[c] (integer difference), for c = red, green, blue.
    Thresholds within 0..255 (`ColourThreshold`'s range), else `ValueError`."""
    # Why so fast (about 0.3 ns a pixel, 2 µs a call on the 80×60 camera frame of which 0.5
    # are numba's call; the int64 loop before took 4.4 ns a pixel): every operation of the
    # inner loop is on uint8, so LLVM vectorises it 32 pixels to an AVX2 register (the
    # interleaved RGB loads become shuffles), and it is branch-free (camera noise puts
    # pixels on either side of the thresholds at random, mispredicted branches cost more
    # than the tests). Exactly, in uint8:
    # - the test: c - max(others) >= margin implies c >= margin, so it is c >= max(min_level,
    #   margin) and uint8(c - margin) >= max(others), a difference that cannot wrap then;
    # - a pass counts at most 255 pixels in uint8 (lanes may wrap, their sum modulo 256 is
    #   the count);
    # - no coordinate in the loop: a pixel of a colour adds 1 to that colour's uint8 tally
    #   of its place in the band (`rows` rows, or one row when a row is longer than a pass,
    #   since a pass is contiguous pixels); after at most 255 bands `_fold` turns the tallies
    #   into Σx and the row-within-band part of Σy, the band's first row times the pass's
    #   count is the rest of Σy.
    for c in range(3):
        if not (0 <= min_level[c] <= 255 and 0 <= margin[c] <= 255):
            raise ValueError("colour_sums: min_level and margin must be within 0..255")
    height, width = frame.shape[0], frame.shape[1]
    if height == 0 or width == 0:
        out[:] = 0
        return
    px_all = np.ascontiguousarray(frame).reshape(height * width * 3)  # a view when C order
    lr = np.uint8(max(min_level[0], margin[0]))
    lg = np.uint8(max(min_level[1], margin[1]))
    lb = np.uint8(max(min_level[2], margin[2]))
    mr, mg, mb = np.uint8(margin[0]), np.uint8(margin[1]), np.uint8(margin[2])
    rows = max(1, _PASS // width)
    # three arrays, not three rows of one: the loop LLVM made of the latter was slower
    tally_r = np.zeros(rows * width, dtype=np.uint8)
    tally_g = np.zeros(rows * width, dtype=np.uint8)
    tally_b = np.zeros(rows * width, dtype=np.uint8)
    sums = np.zeros(9, dtype=np.int64)  # (count, Σx, Σy) of red, green, blue
    bands = 0
    for y in range(0, height, rows):
        if bands == 255:  # a band adds at most 1 to a tally: fold before one can wrap
            _fold(tally_r, tally_g, tally_b, rows, width, sums)
            bands = 0
        bands += 1
        start, stop = y * width, min(y + rows, height) * width
        for p0 in range(start, stop, _PASS):
            p1 = min(p0 + _PASS, stop)
            px = px_all[3 * p0:3 * p1]
            tr = tally_r[p0 - start:p1 - start]
            tg = tally_g[p0 - start:p1 - start]
            tb = tally_b[p0 - start:p1 - start]
            nr = ng = nb = np.uint8(0)
            for i in range(p1 - p0):
                r, g, b = px[3 * i], px[3 * i + 1], px[3 * i + 2]
                is_r = (r >= lr) & (np.uint8(r - mr) >= max(g, b))
                is_g = (g >= lg) & (np.uint8(g - mg) >= max(b, r))
                is_b = (b >= lb) & (np.uint8(b - mb) >= max(r, g))
                nr, ng, nb = np.uint8(nr + is_r), np.uint8(ng + is_g), np.uint8(nb + is_b)
                tr[i] = np.uint8(tr[i] + is_r)
                tg[i] = np.uint8(tg[i] + is_g)
                tb[i] = np.uint8(tb[i] + is_b)
            sums[0] += nr
            sums[2] += y * nr
            sums[3] += ng
            sums[5] += y * ng
            sums[6] += nb
            sums[8] += y * nb
    _fold(tally_r, tally_g, tally_b, rows, width, sums)
    for c in range(3):
        out[c, 0], out[c, 1], out[c, 2] = sums[3 * c], sums[3 * c + 1], sums[3 * c + 2]


@njit(cache=True, nogil=True)
def _fold(tally_r: npt.NDArray[np.uint8], tally_g: npt.NDArray[np.uint8],
          tally_b: npt.NDArray[np.uint8], rows: int, width: int,
          sums: npt.NDArray[np.int64]) -> None:
    """Add `colour_sums`' tallies (a band of `rows` × `width`, row-major) into `sums`' Σx and
    Σy (the row within the band), and clear them."""
    # int32 partial sums over at most _FOLD columns (they vectorise, int64 products do not
    # on AVX2); the column offset and the row are added in int64
    for yl in range(rows):
        for x0 in range(0, width, _FOLD):
            p0 = yl * width + x0
            n = min(_FOLD, width - x0)
            tr, tg, tb = tally_r[p0:p0 + n], tally_g[p0:p0 + n], tally_b[p0:p0 + n]
            nr = xr = ng = xg = nb = xb = np.int32(0)
            for x in range(n):
                xi = np.int32(x)
                nr, xr = np.int32(nr + tr[x]), np.int32(xr + xi * tr[x])
                ng, xg = np.int32(ng + tg[x]), np.int32(xg + xi * tg[x])
                nb, xb = np.int32(nb + tb[x]), np.int32(xb + xi * tb[x])
            sums[1] += xr + x0 * nr
            sums[2] += yl * nr
            sums[4] += xg + x0 * ng
            sums[5] += yl * ng
            sums[7] += xb + x0 * nb
            sums[8] += yl * nb
    tally_r[:] = 0
    tally_g[:] = 0
    tally_b[:] = 0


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
