"""`render_mode="rgb_array"` of the RL environment: the arena from above beside the camera frame.

Drawn with OpenCV on a NumPy canvas (a frame costs well under a millisecond, so a video of
every step stays cheap; matplotlib per frame would not). The top view shows the walls and the
coloured objects of a `Scene`, the robot (body in `ROBOT_RGB`, a dark stroke for its heading) and
its 8 IR rays, each as long as the distance its reading stands for (the robot model's response
table read backwards), so the same picture comes from a simulated or a physical robot. The
camera frame, scaled up, sits to the right.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from protocol.robot_model import RobotModel

RGB = tuple[int, int, int]
Image = npt.NDArray[np.uint8]

#: the robot's body: a colour no shipped arena uses, so a test can find the robot by it
ROBOT_RGB: RGB = (0, 190, 255)
RAY_RGB: RGB = (255, 0, 200)
RAY_SILENT_RGB: RGB = (235, 170, 225)  # a sensor that sees nothing: its ray at full range
WALL_RGB: RGB = (40, 40, 40)
BACKGROUND_RGB: RGB = (255, 255, 255)
TOP_VIEW_PX = 480  # the longer side of the arena's drawing
CAMERA_SCALE = 3
MARGIN_PX = 10


@dataclass(frozen=True)
class Disc:
    x: float
    y: float
    radius: float
    rgb: RGB


@dataclass(frozen=True)
class Scene:
    """What the top view draws besides the robot, in the robot's units (y up)."""

    walls: Sequence[tuple[float, float, float, float]]
    discs: Sequence[Disc] = ()
    floor_rgb: RGB = (215, 215, 215)
    bounds: tuple[float, float, float, float] = field(default=(0.0, 0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        if self.bounds == (0.0, 0.0, 0.0, 0.0) and self.walls:
            xs = [v for w in self.walls for v in (w[0], w[2])]
            ys = [v for w in self.walls for v in (w[1], w[3])]
            object.__setattr__(self, "bounds", (min(xs), min(ys), max(xs), max(ys)))
        x0, y0, x1, y1 = self.bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"a scene needs walls or bounds with an area, got {self.bounds}")


#: the top view around a robot in no known arena: ±1 m from where its odometry started
NO_ARENA = Scene(walls=(), bounds=(-1000.0, -1000.0, 1000.0, 1000.0))


def ray_lengths(model: RobotModel, proximity: Sequence[int]) -> npt.NDArray[np.float64]:
    """Distance (mm) each reading stands for: the IR table read backwards, `range_mm` when 0."""
    table = np.array(model.ir.table, dtype=np.float64)
    d, r = table[:, 0], table[:, 1]
    # np.interp needs increasing x: the readings fall with distance, so reverse both
    out = np.interp(np.asarray(proximity, dtype=np.float64), r[::-1], d[::-1])
    return np.where(np.asarray(proximity) <= r.min(), model.ir.range_mm,
                    np.minimum(out, model.ir.range_mm))


class TopView:
    """Draws one frame; the arena's part is drawn once and copied for every frame."""

    def __init__(self, scene: Scene, model: RobotModel) -> None:
        self.scene = scene
        self.model = model
        x0, y0, x1, y1 = scene.bounds
        span = max(x1 - x0, y1 - y0)
        self.px_per_unit = (TOP_VIEW_PX - 2 * MARGIN_PX) / span
        self.width = round((x1 - x0) * self.px_per_unit) + 2 * MARGIN_PX
        self.height = round((y1 - y0) * self.px_per_unit) + 2 * MARGIN_PX
        self._arena = self._draw_arena()

    def pixel(self, x: float, y: float) -> tuple[int, int]:
        """(column, row) of the world point (x, y) in the frame (y points up in the world)."""
        x0, _, _, y1 = self.scene.bounds
        return (round(MARGIN_PX + (x - x0) * self.px_per_unit),
                round(MARGIN_PX + (y1 - y) * self.px_per_unit))

    def _draw_arena(self) -> Image:
        img = np.full((self.height, self.width, 3), BACKGROUND_RGB, dtype=np.uint8)
        x0, y0, x1, y1 = self.scene.bounds
        cv2.rectangle(img, self.pixel(x0, y1), self.pixel(x1, y0), self.scene.floor_rgb, -1)
        thick = max(2, round(self.px_per_unit * 2))
        for wx0, wy0, wx1, wy1 in self.scene.walls:
            cv2.line(img, self.pixel(wx0, wy0), self.pixel(wx1, wy1), WALL_RGB, thick,
                     cv2.LINE_AA)
        for d in self.scene.discs:
            r = max(1, round(d.radius * self.px_per_unit))
            cv2.circle(img, self.pixel(d.x, d.y), r, d.rgb, -1, cv2.LINE_AA)
            cv2.circle(img, self.pixel(d.x, d.y), r, WALL_RGB, 1, cv2.LINE_AA)
        return img

    def draw(self, pose: tuple[float, float, float], proximity: Sequence[int],
             frame: Image | None) -> Image:
        """The arena with the robot at `pose` (x, y, θ) and its rays, the camera `frame` beside."""
        img = self._arena.copy()
        x, y, theta = pose
        c, s = math.cos(theta), math.sin(theta)
        for sensor, length, reading in zip(self.model.ir_sensors,
                                           ray_lengths(self.model, proximity), proximity,
                                           strict=True):
            sx = x + sensor.x_mm * c - sensor.y_mm * s
            sy = y + sensor.x_mm * s + sensor.y_mm * c
            a = theta + math.radians(sensor.angle_deg)
            ex, ey = sx + length * math.cos(a), sy + length * math.sin(a)
            colour = RAY_RGB if reading > 0 else RAY_SILENT_RGB
            cv2.line(img, self.pixel(sx, sy), self.pixel(ex, ey), colour, 1, cv2.LINE_AA)
        r = max(2, round(self.model.body_radius_mm * self.px_per_unit))
        cv2.circle(img, self.pixel(x, y), r, ROBOT_RGB, -1, cv2.LINE_AA)
        # the heading from half the radius out, so the centre pixel keeps the body's colour
        body = self.model.body_radius_mm
        cv2.line(img, self.pixel(x + 0.5 * body * c, y + 0.5 * body * s),
                 self.pixel(x + body * c, y + body * s), WALL_RGB, max(1, r // 4), cv2.LINE_AA)
        return self._beside(img, frame)

    def _beside(self, top: Image, frame: Image | None) -> Image:
        cam = self.model.camera
        cw, ch = cam.width * CAMERA_SCALE, cam.height * CAMERA_SCALE
        out = np.full((max(self.height, ch + 2 * MARGIN_PX), self.width + cw + MARGIN_PX, 3),
                      BACKGROUND_RGB, dtype=np.uint8)
        out[:self.height, :self.width] = top
        if frame is not None:
            big = cv2.resize(frame, (cw, ch), interpolation=cv2.INTER_NEAREST)
            out[MARGIN_PX:MARGIN_PX + ch, self.width:self.width + cw] = big
        return out
