"""The landmark palette: ten colours the simulator paints and the classifier tells apart."""

from __future__ import annotations

import itertools

import pytest

from controller.features import HueThreshold
from protocol.palette import BY_NAME, PALETTE, hue_of, landmark_colour
from sim_backend.arena import NAMED_COLOURS


def test_ten_colours_with_their_hues_and_unique_initials() -> None:
    assert len(PALETTE) == 10
    initials = [c.initial for c in PALETTE]
    assert len(set(initials)) == 10 and "E" not in initials  # "E" is the unclear symbol
    assert [c.initial for c in PALETTE] == [c.name[0].upper() for c in PALETTE]
    for c in PALETTE:
        assert abs(hue_of(c.rgb) - c.hue) <= 0.5, c.name
        assert max(c.rgb) - min(c.rgb) >= 170 and max(c.rgb) >= 200  # saturated and bright
        assert NAMED_COLOURS[c.name] == c.rgb
    # red, green and blue are the simulator's colours of before the palette
    assert [BY_NAME[c].rgb for c in ("red", "green", "blue")] == [
        (220, 30, 30), (30, 200, 40), (30, 60, 220)]


def test_default_hue_windows_do_not_overlap() -> None:
    width = HueThreshold(hue=0).half_width
    for a, b in itertools.combinations(PALETTE, 2):
        gap = abs((a.hue - b.hue + 180) % 360 - 180)
        assert gap > 2 * width, (a.name, b.name)


def test_an_unknown_name_is_named() -> None:
    with pytest.raises(ValueError, match="unknown landmark colour 'teal'; known: red, orange"):
        landmark_colour("teal")
