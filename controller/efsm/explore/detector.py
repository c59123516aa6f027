"""The branching-point detector: camera features only, the same on hardware and in simulation.

Pixel counts are given at the chapter's 80×60 image (about 100 pixels of a colour: the object
is *observed*; about 600: it is *reached*) and scaled to the frame's real size. A colour that
has produced a branching point is *disarmed* until its count falls under `release_px`, so
driving past an object gives one branching point, not one per frame.

The recorded sensory vector maps each colour's count piecewise linearly so that the observed
threshold lands on 0.5 and the reached threshold on 1.0 (capped): the levels of the
`SymbolScheme`, whatever the camera's resolution.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from controller.features import CameraFeatures

CHAPTER_PIXELS = 80 * 60
OBSERVED_LEVEL = 0.5
REACHED_LEVEL = 1.0


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds in pixels of an 80×60 frame (scaled for other sizes)."""

    observed_px: float = 100.0
    reached_px: float = 600.0
    release_px: float = 30.0

    def __post_init__(self) -> None:
        if not 0 < self.release_px < self.observed_px < self.reached_px <= CHAPTER_PIXELS:
            raise ValueError(f"detector thresholds must satisfy 0 < release ({self.release_px})"
                             f" < observed ({self.observed_px}) < reached ({self.reached_px})"
                             f" <= {CHAPTER_PIXELS}")


def _scaled(cam: CameraFeatures, px: float) -> float:
    return px * cam.width * cam.height / CHAPTER_PIXELS


def intensity(cam: CameraFeatures, config: DetectorConfig) -> tuple[float, ...]:
    """One value per camera colour (`cam.colours`: red, green, blue by default), each in
    [0, 1]: 0.5 at the observed threshold, 1 at the reached one."""
    obs, reach = _scaled(cam, config.observed_px), _scaled(cam, config.reached_px)
    out = []
    for blob in cam.blobs.values():
        n = blob.count
        v = OBSERVED_LEVEL * n / obs if n < obs else \
            OBSERVED_LEVEL + (REACHED_LEVEL - OBSERVED_LEVEL) * (n - obs) / (reach - obs)
        out.append(min(1.0, v))
    return tuple(out)


@dataclass
class BranchingDetector:
    """Which colours may fire, and the two tests. `disarmed` colours wait for release."""

    config: DetectorConfig = field(default_factory=DetectorConfig)
    disarmed: set[str] = field(default_factory=set)

    def update(self, cam: CameraFeatures) -> None:
        """Re-arm every colour whose count has fallen under the release threshold."""
        release = _scaled(cam, self.config.release_px)
        self.disarmed = {c for c in self.disarmed if cam.blobs[c].count >= release}

    def observed(self, cam: CameraFeatures) -> str | None:
        """The armed colour with most pixels at or above the observed threshold, if any."""
        level = _scaled(cam, self.config.observed_px)
        best = [c for c, b in cam.blobs.items() if c not in self.disarmed and b.count >= level]
        return max(best, key=lambda c: cam.blobs[c].count) if best else None

    def reached(self, cam: CameraFeatures, colours: frozenset[str] | None = None) -> str | None:
        """A colour (among `colours`, default all) at or above the reached threshold."""
        level = _scaled(cam, self.config.reached_px)
        pool = cam.colours if colours is None else tuple(c for c in cam.blobs if c in colours)
        best = [c for c in pool if cam.blobs[c].count >= level]
        return max(best, key=lambda c: cam.blobs[c].count) if best else None

    def disarm(self, colour: str) -> None:
        self.disarmed.add(colour)
