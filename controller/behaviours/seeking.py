"""Camera behaviours: approach a coloured object, find another object, find the wall.

Pixel thresholds are the chapter's, given for its 80×60 image (about 100 pixels: an object is
observed; about 600: it is reached) and applied as fractions of the frame so other resolutions
behave alike.
"""

from __future__ import annotations

import math
from collections import deque

from controller.behaviours.base import STOP, Behaviour, WheelCommand
from controller.behaviours.ir import IRGeometry
from controller.behaviours.reactive import Braitenberg, WallFollow, cruise_speed_mm_s
from controller.features import CameraFeatures, Observation
from protocol.palette import PALETTE_NAMES
from protocol.robot_model import RobotModel

CHAPTER_PIXELS = 80 * 60
OBSERVED_FRACTION = 100 / CHAPTER_PIXELS
REACHED_FRACTION = 600 / CHAPTER_PIXELS


def _need_camera(obs: Observation, who: str) -> CameraFeatures:
    if obs.camera is None:
        raise RuntimeError(f"behaviour {who!r} needs a camera; run it with one")
    return obs.camera


def _spin(model: RobotModel, rad_s: float) -> WheelCommand:
    """Turn in place; rad_s > 0 turns left (counter-clockwise)."""
    wheel = rad_s * model.wheel_base_mm / 2.0
    return WheelCommand.from_mm_s(model, -wheel, wheel)


class Approach(Behaviour):
    """Steer to the colour's centroid; stop and report done once it fills `reached` of the frame.
    While the colour is out of sight it turns left on the spot to look for it, whatever the IR
    sees. In sight, an obstacle closer than `avoid_mm` to a forward sensor hands the wheels to
    Braitenberg avoidance (the target is still far when it is reached, so what the IR sees is
    in the way), for at least `avoid_steps` control steps while the target, in full view, is
    farther than observed.

    Handing back at the threshold livelocked next to a post with the target beyond it
    (generated arena N = 3, bench/RESULTS.md, issue 15 round 6): avoidance turned the robot on
    the spot until the post left the sensors' threshold and the target the frame on the right,
    the search turned left a full turn back to the target with the post ahead, and so on for
    8,000 steps without moving. Committed for a while, avoidance has the time to move the
    robot on. (Searching towards the side the target was last seen instead livelocked too:
    a far target at the frame's edge beyond an obstacle, avoidance turning left and the
    search right, in two generated arenas the old search passed.)

    A search that turns a full turn (by odometry) without the target in sight hands the wheels
    to avoidance for `relocate_steps` steps, then searches again: turning on the spot cannot
    change what hides the target. (Generated arena N = 5, seed 2: the robot stood 17 mm from a
    post that covered the red target 800 mm beyond it, and turned on the spot for 8,000
    steps; bench/RESULTS.md, issue 15, round 8.)"""

    name = "approach"

    def __init__(self, model: RobotModel, colour: str = "red", cruise_mm_s: float | None = None,
                 reached: float = REACHED_FRACTION, gain_rad_s: float = 2.0,
                 search_rad_s: float = 1.0, avoid_mm: float | None = None,
                 avoid_steps: int = 20, relocate_steps: int = 40) -> None:
        super().__init__(model)
        self.ir = IRGeometry(model)
        self.avoid_steps, self.relocate_steps = avoid_steps, relocate_steps
        self.avoid_mm = avoid_mm if avoid_mm is not None else 0.5 * model.ir.range_mm
        self.avoid = Braitenberg(model, cruise_mm_s)
        if colour not in PALETTE_NAMES:
            raise ValueError(f"unknown colour {colour!r}; colours: {', '.join(PALETTE_NAMES)}")
        self.colour = colour
        self.cruise = cruise_mm_s if cruise_mm_s is not None else cruise_speed_mm_s(model)
        self.reached, self.gain, self.search = reached, gain_rad_s, search_rad_s
        self.visible = 2 / CHAPTER_PIXELS  # a couple of pixels: enough to steer by
        self.reset()

    def reset(self) -> None:
        self._reached = False
        self._avoiding = 0  # avoidance steps still committed
        self._search_from: float | None = None  # heading (odometry) where the search began

    @property
    def done(self) -> bool:
        return self._reached

    @property
    def phase(self) -> str:
        return "reached" if self._reached else f"approach-{self.colour}"

    def step(self, obs: Observation) -> WheelCommand:
        cam = _need_camera(obs, self.name)
        blob = cam.blobs.get(self.colour)
        if blob is None:
            raise ValueError(f"approach-{self.colour}: the camera features have no "
                             f"{self.colour} (colours: {', '.join(cam.colours)}); configure "
                             f"the features with it")
        if self._reached or blob.fraction >= self.reached:
            self._reached = True
            return STOP
        if self._avoiding > 0:
            self._avoiding -= 1
            return self.avoid.step(obs)
        if blob.fraction < self.visible:
            # Before avoidance: turning on the spot cannot hit anything, and avoiding an
            # obstacle that is the target itself, out of view beside the robot, kept the robot
            # circling it for the whole segment (efsm arena, held-out seed 5010).
            if self._search_from is None:
                self._search_from = obs.pose.theta
            elif abs(obs.pose.theta - self._search_from) >= 2 * math.pi:
                self._search_from = None  # a full turn saw nothing: move, then look again
                self._avoiding = self.relocate_steps - 1
                return self.avoid.step(obs)
            return _spin(self.model, self.search)
        self._search_from = None
        ahead = self.ir.nearest_ahead(obs.proximity)
        side = self.ir.nearest_side(obs.proximity)
        if (ahead is not None and ahead < self.avoid_mm) or \
                (side is not None and side < 0.4 * self.avoid_mm):
            # Only for a target far and in full view: one cut by the frame's edge looks small
            # however near it is, and avoiding a near target commits to circling it.
            if blob.fraction < OBSERVED_FRACTION and abs(blob.cx) < 0.8:
                self._avoiding = self.avoid_steps - 1
            return self.avoid.step(obs)
        turn = self.gain * blob.cx  # cx > 0: object on the right, turn clockwise
        speed = self.cruise * max(0.0, 1.0 - abs(blob.cx))
        half = turn * self.model.wheel_base_mm / 2.0
        return WheelCommand.from_mm_s(self.model, speed + half, speed - half)


class FindAnother(Behaviour):
    """Turn left until an object of another colour than the one in view at the start is observed
    (`observed` of the frame), then approach it. If a full turn shows none that large (a big
    room), approach the largest other colour the turn saw. `done` once the approach has begun."""

    name = "find-another"

    def __init__(self, model: RobotModel, exclude: str | None = None,
                 observed: float = OBSERVED_FRACTION, turn_rad_s: float = 1.0,
                 cruise_mm_s: float | None = None) -> None:
        super().__init__(model)
        self.given_exclude, self.observed, self.turn = exclude, observed, turn_rad_s
        self.cruise = cruise_mm_s
        self.reset()

    def reset(self) -> None:
        self.exclude: str | None = self.given_exclude
        self.approach: Approach | None = None
        self._start_theta: float | None = None
        self._best: tuple[float, str] | None = None  # largest other colour seen while turning

    @property
    def done(self) -> bool:
        return self.approach is not None

    @property
    def phase(self) -> str:
        return "turn-left" if self.approach is None else self.approach.phase

    def step(self, obs: Observation) -> WheelCommand:
        cam = _need_camera(obs, self.name)
        if self._start_theta is None:
            self._start_theta = obs.pose.theta
            if self.exclude is None:
                self.exclude = cam.dominant()
        if self.approach is None:
            target = self._target(cam, obs.pose.theta - self._start_theta)
            if target is None:
                return _spin(self.model, self.turn)
            self.approach = Approach(self.model, target, cruise_mm_s=self.cruise)
        return self.approach.step(obs)

    def _target(self, cam: CameraFeatures, turned: float) -> str | None:
        seen = cam.dominant(exclude=frozenset({self.exclude}) if self.exclude else frozenset())
        if seen is not None:
            fraction = cam.blobs[seen].fraction
            if fraction >= self.observed:
                return seen
            if self._best is None or fraction > self._best[0]:
                self._best = (fraction, seen)
        if turned >= 2 * math.pi and self._best is not None:
            return self._best[1]
        return None


class FindWall(Behaviour):
    """Turn right `turn_deg` (by odometry), then Braitenberg until a wall is on the right within
    the wall follower's reach or anything is ahead, then right-wall following (which turns left
    until a wall met ahead is on the right). `done` once following.

    Handing over only for a wall on the right let Braitenberg turn away from a wall met at a
    slant with it on the left; the leg then crossed the room, and which of the two happened
    depended on a few degrees. With a camera, a coloured object near and ahead during the leg
    is passed on the left by an arc (`_veer`) instead of being met; anything the IR sensors
    see ahead or close on the right is handed to the wall follower first, arc or not.

    A small post on the right looks like a wall to the IR sensors, and following it goes round
    and round. So while following, the heading from the encoders is watched: a full clockwise
    circle within the path length of a lap round a post of `post_radius_mm` (default two body
    radii) means it is a post, not a wall; the robot then turns left `breakaway_deg` (the post
    behind it) and goes back to Braitenberg. A wall of the room is followed counter-clockwise,
    and a box larger than a post needs a longer path for its lap, so neither triggers this."""

    name = "find-wall"

    def __init__(self, model: RobotModel, turn_deg: float = 90.0, turn_rad_s: float = 1.5,
                 cruise_mm_s: float | None = None, post_radius_mm: float | None = None,
                 breakaway_deg: float = 100.0) -> None:
        super().__init__(model)
        self.turn_rad = math.radians(turn_deg)
        self.turn_rate = turn_rad_s
        self.ir = IRGeometry(model)
        self.braitenberg = Braitenberg(model, cruise_mm_s)
        self.follow = WallFollow(model, cruise_mm_s)
        self.catch = 0.6 * model.ir.range_mm
        post = post_radius_mm if post_radius_mm is not None else 2.0 * model.body_radius_mm
        self.lap_mm = 2.0 * math.pi * (post + model.body_radius_mm + self.follow.gap)
        self.breakaway_rad = math.radians(breakaway_deg)
        self.breakaways = 0  # posts left so far
        # An object fills ~2 % of the frame when it is observed (the detector's 100 of 80×60
        # pixels); at half that it is ~0.5 m away, far enough to pass it by a small arc.
        self.landmark_fraction, self.landmark_cx, self.veer_rad_s = 0.01, 0.5, 1.0
        self.reset()

    def reset(self) -> None:
        self._phase = "turn-right"
        self._start_theta: float | None = None
        self._trail: deque[tuple[float, float]] = deque()  # (path mm, heading rad) following
        self.follow.reset()

    @property
    def done(self) -> bool:
        return self._phase == "wall-follow"

    @property
    def phase(self) -> str:
        return self._phase

    def step(self, obs: Observation) -> WheelCommand:
        if self._start_theta is None:
            self._start_theta = obs.pose.theta
        if self._phase == "turn-right":
            # The last step of the turn is slowed to what remains: at full rate a step turns
            # ~4°, and that scatter of the leg's heading moved where the leg met a wall by
            # ~100 mm between visits of one state, so one decision led to different places.
            left = self.turn_rad - (self._start_theta - obs.pose.theta)
            wheels = _spin(self.model, -min(self.turn_rate, left / self.model.control_period_s))
            if left > 0 and wheels != STOP:
                return wheels
            self._phase = "braitenberg"
        if self._phase == "break-away":
            if obs.pose.theta - self._start_theta < self.breakaway_rad:
                return _spin(self.model, self.turn_rate)
            self._phase = "braitenberg"
        if self._phase == "braitenberg":
            gap = self.ir.right_clearance(obs.proximity)
            ahead = self.ir.nearest_ahead(obs.proximity)
            if (gap is None or gap > self.catch) and ahead is None:
                # The arc is open loop: only where the IR sensors see nothing to hand over.
                if (veer := self._veer(obs)) is not None:
                    return veer
                return self.braitenberg.step(obs)
            self._phase = "wall-follow"
            self._trail.clear()
            self.follow.reset()
        if self._circling(obs):
            self.breakaways += 1
            self._phase, self._start_theta = "break-away", obs.pose.theta
            return _spin(self.model, self.turn_rate)
        return self.follow.step(obs)

    def _veer(self, obs: Observation) -> WheelCommand | None:
        """An arc to the right while a coloured object is near and ahead, else None.

        A leg aimed at an object met it instead of a wall, and whether the object was then in
        the camera's view at the hand-off decided the next BP: one decision from one place
        led to two. Passing the object on the left keeps the leg for walls."""
        cam = obs.camera
        if cam is None:
            return None
        if not any(b.fraction >= self.landmark_fraction and abs(b.cx) < self.landmark_cx
                   for b in cam.blobs.values()):
            return None
        half = self.veer_rad_s * self.model.wheel_base_mm / 2.0
        v = self.braitenberg.cruise
        return WheelCommand.from_mm_s(self.model, v + half, v - half)

    def _circling(self, obs: Observation) -> bool:
        """A full clockwise turn within the last `lap_mm` of path."""
        trail = self._trail
        trail.append((obs.distance_mm, obs.pose.theta))
        while obs.distance_mm - trail[0][0] > self.lap_mm:
            trail.popleft()
        return max(theta for _, theta in trail) - obs.pose.theta >= 2.0 * math.pi
