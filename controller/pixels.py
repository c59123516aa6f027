"""Compiled (numba) passes of `extract_features`: every colour's pixel count and coordinate sums
in one loop over the frame.

Why: the numpy classifier (`features.colour_mask`, three masks of a handful of whole-frame
operations each, then a boolean gather per colour) costs more per control step than the
simulator's whole step. Why bit for bit: counts and coordinate sums are integers, so the
centroid `sum / count` is the float64 mean numpy takes of the same coordinates (its float
sum of integers below 2**53 is exact in any order). Two passes: `colour_sums` for red, green
and blue by the integer dominance rule (`ratio` 0), and `hue_sums` for any number of colours
by hue rules (`features.HueThreshold`); a float32 ratio rule, or dominance and hue rules
mixed, go through the numpy classifier. Both compute in uint8 / uint16 lanes so that LLVM
vectorises them, `hue_sums` with one exact float32 quotient a pixel (their comments say why
each stays exact).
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


#: pixels of one pass of `hue_sums`: a multiple of 32 (its loops take 16 or 32 pixels a
#: vector step, so whole rows of the 80-wide camera frame, four a pass, leave no remainder), at
#: most 2**16 − 1 (a pass counts a colour in uint16), and small enough that the greys around a
#: landmark skip (`_hue_any`); 320 measured best on simulated camera frames (160 to 960 tried)
_HUE_PASS = 320
#: `hue_sums`' gated code of a pixel its group's level or margin refuses: the hue code (< 720)
#: plus bit 14, so that less any window start (< 720), and plus 720, it is still far above every
#: window's width (<= 360): no window takes it
_HUE_GREY = 0x4000


@njit(cache=True, nogil=True)
def hue_sums(frame: npt.NDArray[np.uint8], min_level: npt.NDArray[np.int64],
             margin: npt.NDArray[np.int64], hue: npt.NDArray[np.int64],
             half_width: npt.NDArray[np.int64], out: npt.NDArray[np.int64]) -> None:
    """out[k] = (count, Σx, Σy) of the pixels that colour k's hue rule takes
    (`features.HueThreshold`: max channel >= min_level[k], chroma >= margin[k], hue within
    half_width[k] degrees of hue[k], in integers), for k = 0 .. len(hue) − 1. Rules within
    `HueThreshold`'s ranges (min_level 0..255, margin 1..255, hue 0..359, half_width 1..90),
    one per row of `out`, else `ValueError`."""
    # Why so fast (on the simulator's 80×60 frames about 2.5 µs a call, most of it numba's
    # call and the grey test, against 11 to 17 µs of the int64 loop before; a random frame,
    # every pixel coloured, 10 µs against 150): per pixel one hue code, computed once for
    # every colour, so that a colour's test is one uint16 subtraction and compare, vectorised
    # 16 pixels a step; no data-dependent branch inside a pass (noise puts pixels on either
    # side of a threshold at random); and a pass without one bright, chromatic pixel (most of
    # a frame: walls, floor, background) skips after a uint8 test.
    #
    # Exactly. With C = chroma >= 1 and the rule's numerator N (`HueThreshold`), the hue is
    # H = N / C, in [−60, 300) (red's sector −60..60, green's 60..180, blue's 180..300; a
    # tie takes the first of red, green, blue as the rule does), a fraction of denominator
    # C <= 255. The code is h = floor(H) + ceil(H) + 120, in [0, 720): 2H for a whole H, else
    # the odd number between, so that for every integer L, H >= L iff h − 120 >= 2L and
    # H <= L iff h − 120 <= 2L. The rule, |N − hue·C| <= half_width·C once brought within
    # ±180·C by ±360·C, is: H within half_width of hue round the circle (half_width <= 90,
    # so one turn at most matches), i.e. (h − a) mod 720 <= 4·half_width with
    # a = (2·(hue − half_width) + 120) mod 720. floor and ceil are of the float32 quotient
    # 60·n / C (n the channel difference, |n| <= C, exact in float32): correctly rounded, it
    # is a whole H exactly, and off a fractional one by < 60·2**-24, far less than the 1/C
    # >= 1/255 that separates it from a whole number, so floor and ceil are H's.
    #
    # Accumulators: a pass counts a colour in uint16 (<= _HUE_PASS pixels); a pixel adds 1
    # to its colour's tally of its place in the band (`colour_sums`' tally-and-fold: no
    # coordinate in the loops; uint16, the codes' width, so the compare's mask adds without
    # packing), folded after at most 255 bands by `_hue_fold` in int32
    # partial sums (255 · (0 + … + 2047) < 2**31, as `_fold`); counts and sums in int64
    # (Σx <= 1919 · 1080 · 1920 < 2**32 at 1080p: any frame numpy holds is far within).
    k_n = hue.shape[0]
    if min_level.shape[0] != k_n or margin.shape[0] != k_n or half_width.shape[0] != k_n \
            or out.shape[0] != k_n:
        raise ValueError("hue_sums: one min_level, margin, hue, half_width and out row a colour")
    for k in range(k_n):
        if not (0 <= min_level[k] <= 255 and 1 <= margin[k] <= 255 and 0 <= hue[k] <= 359
                and 1 <= half_width[k] <= 90):
            raise ValueError("hue_sums: min_level 0..255, margin 1..255, hue 0..359 and "
                             "half_width 1..90 (HueThreshold's ranges)")
    out[:] = 0
    height, width = frame.shape[0], frame.shape[1]
    if height == 0 or width == 0 or k_n == 0:
        return
    px_all = np.ascontiguousarray(frame).reshape(height * width * 3)  # a view when C order
    # One array of the per-colour values: the colours in the order taken, grouped by
    # (min_level, margin) so that a group's pixels are gated once (the palette's rules are one
    # group), and 1 where a group starts; a colour's window start and width in codes,
    # whether it wraps past code 719, and whether its tallies hold pixels not yet folded.
    per = np.zeros((6, k_n), dtype=np.int64)
    order, starts, window_a, window_w, wraps, pending = per[0], per[1], per[2], per[3], \
        per[4], per[5]
    least_level, least_margin = 255, 255  # a pixel below both is no colour's
    j = 0
    for k in range(k_n):
        least_level, least_margin = min(least_level, min_level[k]), min(least_margin, margin[k])
        a = (2 * (hue[k] - half_width[k]) + 120) % 720
        window_a[k], window_w[k] = a, 4 * half_width[k]
        wraps[k] = a + 4 * half_width[k] >= 720
        first = True
        for e in range(k):
            first = first and not (min_level[e] == min_level[k] and margin[e] == margin[k])
        if first:
            for e in range(k, k_n):
                if min_level[e] == min_level[k] and margin[e] == margin[k]:
                    order[j], starts[j] = e, e == k
                    j += 1
    rows = max(1, min(_HUE_PASS // width, height))
    # k_n rows of tallies (a band each), then a pass's codes, gated codes, max and chroma
    work = np.zeros((k_n + 4, rows * width), dtype=np.uint16)
    code, gated, top, chroma = work[k_n], work[k_n + 1], work[k_n + 2], work[k_n + 3]
    bands = 0
    for y in range(0, height, rows):
        if bands == 255:  # a band adds at most 1 to a tally: fold before one passes 255
            _hue_fold(work, rows, width, pending, out)
            bands = 0
        bands += 1
        start, stop = y * width, min(y + rows, height) * width
        for p0 in range(start, stop, _HUE_PASS):
            p1 = min(p0 + _HUE_PASS, stop)
            m = p1 - p0
            px = px_all[3 * p0:3 * p1]
            if not _hue_any(px, m, least_level, least_margin):
                continue
            _hue_codes(px, m, code, top, chroma)
            lo = hi = 0
            for j in range(k_n):
                k = order[j]
                if starts[j]:
                    lo_g, hi_g = _hue_gate(code, top, chroma, m, min_level[k], margin[k], gated)
                    lo, hi = int(lo_g), int(hi_g) - _HUE_GREY
                # skip a colour whose window misses every code the pass's group took (lo..hi;
                # none when lo > hi): a landmark's pixels are of one colour
                a, w = window_a[k], window_w[k]
                if lo > hi or (hi < a and lo > a + w - 720 if wraps[k] else hi < a or lo > a + w):
                    continue
                tally = work[k, p0 - start:p1 - start]
                if wraps[k]:
                    n = _hue_window_wrap(gated, m, np.uint16(a), np.uint16(w), tally)
                else:
                    n = _hue_window(gated, m, np.uint16(a), np.uint16(w), tally)
                out[k, 0] += n
                out[k, 2] += y * n
                pending[k] += n
    _hue_fold(work, rows, width, pending, out)


@njit(cache=True, nogil=True)
def _hue_any(px: npt.NDArray[np.uint8], m: int, level: int, margin: int) -> bool:
    """Whether one of the m pixels of `px` (RGB interleaved) has max channel >= level and
    chroma >= margin."""
    # uint8, so that LLVM vectorises it 32 pixels a step; an OR, since a uint8 count of a
    # 320-pixel pass could wrap to 0
    lv, mg = np.uint8(level), np.uint8(margin)
    seen = np.uint8(0)
    for i in range(m):
        r, g, b = px[3 * i], px[3 * i + 1], px[3 * i + 2]
        top = max(r, g, b)
        seen = np.uint8(seen | ((top >= lv) & (np.uint8(top - min(r, g, b)) >= mg)))
    return bool(seen)


@njit(cache=True, nogil=True)
def _hue_codes(px: npt.NDArray[np.uint8], m: int, code: npt.NDArray[np.uint16],
               top: npt.NDArray[np.uint16], chroma: npt.NDArray[np.uint16]) -> None:
    """The hue code (`hue_sums`: floor(H) + ceil(H) + 120), max channel and chroma of each of
    the m pixels of `px`."""
    # Branch-free selects (LLVM vectorises the loop 16 pixels a step, one vdivps per 8):
    # the numerator's channel pair and sector by the rule's order (red, then green, then
    # blue on a tie); 60·n in int16 (|60·n| <= 15300); a grey's divisor 1 (its code is
    # never taken, chroma 0 < margin), so no division by zero.
    for i in range(m):
        r, g, b = px[3 * i], px[3 * i + 1], px[3 * i + 2]
        hi = max(r, g, b)
        c = np.uint8(hi - min(r, g, b))
        is_r, is_g = hi == r, hi == g
        plus = g if is_r else (b if is_g else r)
        minus = b if is_r else (r if is_g else g)
        sector = np.int16(120) if is_r else (np.int16(360) if is_g else np.int16(600))
        n60 = np.int16(np.int16(np.int16(plus) - np.int16(minus)) * np.int16(60))
        q = np.float32(n60) / np.float32(max(c, np.uint8(1)))
        code[i] = np.uint16(np.int16(np.int32(np.floor(q)) + np.int32(np.ceil(q))) + sector)
        top[i] = hi
        chroma[i] = c


@njit(cache=True, nogil=True)
def _hue_gate(code: npt.NDArray[np.uint16], top: npt.NDArray[np.uint16],
              chroma: npt.NDArray[np.uint16], m: int, level: int, margin: int,
              gated: npt.NDArray[np.uint16]) -> tuple[np.uint16, np.uint16]:
    """gated = code where max >= level and chroma >= margin, else code + _HUE_GREY; returns
    the least gated value (the least code kept, if any is) and _HUE_GREY + the largest code
    kept (below _HUE_GREY if none is)."""
    # v ^ _HUE_GREY puts the kept codes above the refused ones for the max
    lv, mg = np.uint16(level), np.uint16(margin)
    lo, hi = np.uint16(0xFFFF), np.uint16(0)
    for i in range(m):
        refused = (top[i] < lv) | (chroma[i] < mg)
        v = np.uint16(code[i] | (np.uint16(refused) << np.uint16(14)))
        gated[i] = v
        lo = min(lo, v)
        hi = max(hi, np.uint16(v ^ np.uint16(_HUE_GREY)))
    return lo, hi


@njit(cache=True, nogil=True)
def _hue_window(gated: npt.NDArray[np.uint16], m: int, a: np.uint16, w: np.uint16,
                tally: npt.NDArray[np.uint16]) -> np.uint16:
    """Count the m gated codes within a .. a + w (a + w < 720), adding 1 to their tallies."""
    # uint16(code − a) > w below a too (it wraps above 2**16 − 720), and for gated codes
    n = np.uint16(0)
    for i in range(m):
        ok = np.uint16(gated[i] - a) <= w
        n = np.uint16(n + ok)
        tally[i] = np.uint16(tally[i] + ok)
    return n


@njit(cache=True, nogil=True)
def _hue_window_wrap(gated: npt.NDArray[np.uint16], m: int, a: np.uint16, w: np.uint16,
                     tally: npt.NDArray[np.uint16]) -> np.uint16:
    """`_hue_window` for a window past code 719: (code − a) mod 720 <= w."""
    # for a code in 0..719, the smaller of uint16(code − a) and that + 720 is (code − a) mod
    # 720; for a gated code both exceed 15000
    n = np.uint16(0)
    for i in range(m):
        d = np.uint16(gated[i] - a)
        ok = min(d, np.uint16(d + 720)) <= w
        n = np.uint16(n + ok)
        tally[i] = np.uint16(tally[i] + ok)
    return n


@njit(cache=True, nogil=True)
def _hue_fold(work: npt.NDArray[np.uint16], rows: int, width: int,
              pending: npt.NDArray[np.int64], out: npt.NDArray[np.int64]) -> None:
    """Add the tallies of `hue_sums` (work[k], a band of `rows` × `width`, row-major) of the
    colours with pixels pending into out[k]'s Σx and Σy (the row within the band), and clear
    them."""
    # only the colours seen since the last fold: a frame shows a few of the palette
    # int32 partial sums over at most _FOLD columns, as `_fold` (tallies <= 255)
    for k in range(pending.shape[0]):
        if pending[k] == 0:
            continue
        pending[k] = 0
        band = work[k]
        for yl in range(rows):
            for x0 in range(0, width, _FOLD):
                p0 = yl * width + x0
                t = band[p0:p0 + min(_FOLD, width - x0)]
                n = xs = np.int32(0)
                for x in range(t.shape[0]):
                    n = np.int32(n + t[x])
                    xs = np.int32(xs + np.int32(x) * t[x])
                out[k, 1] += xs + x0 * n
                out[k, 2] += yl * n
        band[:] = 0
