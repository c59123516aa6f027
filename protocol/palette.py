"""The landmark colours: names, initials, RGB and hue, shared by the simulator and the controller.

Like `RobotModel`, this is data both sides need and neither owns: the simulator paints objects
named by these colours (`sim_backend.arena.NAMED_COLOURS`, `sim_backend.generate`), and the
controller's pixel classifier (`controller.features`) tells them apart by hue. Imports point
one way (`controller → drivers → protocol`, `sim_backend → protocol`), so it lives here.

Red, green and blue keep the RGB the simulator always gave them, and yellow its RGB too; the
other six are chosen so that the ten hues are at least 26° apart (red–orange–yellow are the
tightest), every colour saturated (chroma ≥ 170) and bright (max channel ≥ 200), so that the
simulated camera's noise (σ 4, cut at ±16 per channel) moves a pixel's hue by a few degrees
only. `hue` is the colour's hue in whole degrees, as the classifier's rule takes it
(`hue_of(rgb)` rounded). Each initial is the colour's letter in the EFSM's output symbols
("Ro" red observed, "O" orange reached); none is "E", the unclear symbol.
"""

from __future__ import annotations

from dataclasses import dataclass

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class LandmarkColour:
    name: str
    initial: str  # its letter in output symbols: unique, never "E"
    rgb: RGB  # as the simulator paints it
    hue: int  # degrees, 0..359: the hue of `rgb`, rounded


#: in hue order
PALETTE: tuple[LandmarkColour, ...] = (
    LandmarkColour("red", "R", (220, 30, 30), 0),
    LandmarkColour("orange", "O", (230, 120, 30), 27),
    LandmarkColour("yellow", "Y", (230, 210, 40), 54),
    LandmarkColour("lime", "L", (130, 230, 30), 90),
    LandmarkColour("green", "G", (30, 200, 40), 124),
    LandmarkColour("cyan", "C", (30, 210, 180), 170),
    LandmarkColour("azure", "A", (30, 150, 210), 200),
    LandmarkColour("blue", "B", (30, 60, 220), 231),
    LandmarkColour("violet", "V", (140, 30, 220), 275),
    LandmarkColour("magenta", "M", (220, 30, 157), 320),
)
BY_NAME: dict[str, LandmarkColour] = {c.name: c for c in PALETTE}
PALETTE_NAMES: tuple[str, ...] = tuple(BY_NAME)


def landmark_colour(name: str) -> LandmarkColour:
    """The palette entry of `name`; `ValueError` naming the known ones otherwise."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown landmark colour {name!r}; known: "
                         f"{', '.join(PALETTE_NAMES)}") from None


def initial(name: str) -> str:
    """A channel's letter in output symbols: its palette initial, else its first letter."""
    known = BY_NAME.get(name)
    return known.initial if known is not None else name[:1].upper()


def hue_of(rgb: RGB) -> float:
    """The hue of an RGB colour in degrees, [0, 360) (0 for a grey)."""
    r, g, b = rgb
    top, chroma = max(rgb), max(rgb) - min(rgb)
    if chroma == 0:
        return 0.0
    if top == r:
        h = 60.0 * (g - b) / chroma
    elif top == g:
        h = 60.0 * (b - r) / chroma + 120.0
    else:
        h = 60.0 * (r - g) / chroma + 240.0
    return h % 360.0
