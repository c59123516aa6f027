"""The simulated world: one robot in an arena, pymunk for bodies and contacts, numpy rays for
sensors. Units: mm (the chapter's units for `chapter-rl`), s, rad; wheel speeds in protocol units
(pulses per 10 ms).

Physics runs at a fixed dt: 10 ms divided by the smallest k that keeps the robot's travel per
physics step within 30 % of its body radius at `max_speed` (k = 1, dt = 10 ms for a Khepera II:
≤ 10.2 mm per step at 127 units ≈ 1 m/s against a 35 mm radius; k = 9 for chapter-rl). At 127
units into a wall the body penetrates < 10 mm for one step, is pushed back out and stays
(`tests/sim/test_world_motion.py`). The wheels drive the body through force-limited velocity
constraints; every physics step each wheel's speed is multiplied by an independent uniform
±`wheel_speed_noise` factor. After each `step` call the encoders add what each wheel rolled given
the body's actual motion (a wheel pushing against a wall stalls). Contacts are counted by pymunk
callbacks: `collisions` counts onsets (free → touching), `in_contact` says touching now.

Sensors cast every ray of a step (IR fans, colour range, camera columns) in one vectorised batch
(`sim_backend.raycast.FanCaster`: body-frame rays, precomputed), the first time any sensor is
read after the robot moved; arenas of more than `VECTOR_LIMIT` segments + objects use pymunk's
spatial index instead. The element-wise work of a step (nearest hits, IR depths, readings,
colour range, camera pixels) runs in compiled kernels (`sim_backend.kernels`), the same numbers
bit for bit as the numpy code kept beside them (`reference = True`); the matrix products stay
in numpy. The physics sub-steps call chipmunk directly (pymunk's Python wrappers cost more than
the physics).
Every random number comes from one `numpy.random.Generator(seed)`; `snapshot()` captures it with
the pymunk space, so `restore()` replays the same future bit for bit.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pymunk
from pymunk._chipmunk import lib as chipmunk

from protocol.robot_model import RobotModel, load_robot_model
from sim_backend import kernels
from sim_backend.arena import Arena, check_start
from sim_backend.camera import CameraRenderer, Frame
from sim_backend.raycast import FanCaster, FloatArray, Geometry, RayHits
from sim_backend.raycast_pymunk import ROBOT, VECTOR_LIMIT, PymunkCaster, tag_static_shapes
from sim_backend.sensors import (
    READING_MAX,
    IRCurve,
    RayFan,
    ambient_light,
    colour_range_fan,
    ir_fan,
)

TICK_S = 0.01  # the protocol's speed unit is pulses per 10 ms
# Motor force limit (body mass 1): twice what reaches max speed within one physics step. Much
# more and the iterative solver lets the motors push the body through walls (1e7 does).
MOTOR_FORCE_MARGIN = 2.0
MAX_TRAVEL_FRACTION = 0.3  # of the body radius per physics step, at max speed
CONTACT_FRICTION = 0.0  # a robot touching a wall can still turn in place (the RL room needs it)
ROBOT_COLLISION_TYPE = 1
_INT32 = 2**32
# looked up once at import, not at every step (each cffi attribute lookup is a dict search)
_CHIPMUNK_STEP = (chipmunk.cpBodySetVelocity, chipmunk.cpBodySetAngularVelocity,
                  chipmunk.cpSpaceStep, chipmunk.cpBodyGetAngle)


def _wrap_int32(value: float) -> int:
    return (round(value) + 2**31) % _INT32 - 2**31


@dataclass(frozen=True)
class WorldState:
    """Everything that determines the future of a World (opaque; pass to `World.restore`)."""

    time: float
    pending: float
    wheel_target: tuple[float, float]
    encoder: tuple[float, float]
    speed: tuple[int, int]
    collisions: int
    contacts: int
    rng_state: dict[str, Any]
    space: pymunk.Space


class World:
    def __init__(self, arena: Arena, model: RobotModel | None = None, seed: int = 0) -> None:
        self.arena = arena
        self.model = model if model is not None else load_robot_model(arena.robot)
        if model is not None:
            # The arena checked its start for its own preset; another robot may not fit there.
            check_start(arena, model.body_radius_mm, f"arena with robot {model.name!r}")
        self.rng = np.random.default_rng(seed)
        kernels.warm_up()
        self.geometry = Geometry(arena)
        m = self.model
        radius = m.body_radius_mm
        max_travel = m.speed_to_mm_s(m.max_speed) * TICK_S
        self.substeps_per_tick = max(1, math.ceil(max_travel / (MAX_TRAVEL_FRACTION * radius)))
        self.physics_dt = TICK_S / self.substeps_per_tick
        # the model's numbers `step` uses, looked up once (pydantic properties cost per call)
        self._motion = (m.speed_unit_mm_s, m.wheel_base_mm, m.wheel_speed_noise)
        self._half_base = m.wheel_base_mm / 2.0
        self._per_mm = 1.0 / m.mm_per_pulse

        self.space = pymunk.Space()
        for w in arena.walls:
            seg = pymunk.Segment(self.space.static_body, (w.x1, w.y1), (w.x2, w.y2), 0.0)
            seg.friction = CONTACT_FRICTION
            self.space.add(seg)
        for o in arena.objects:
            circ = pymunk.Circle(self.space.static_body, o.radius, (o.x, o.y))
            circ.friction = CONTACT_FRICTION
            self.space.add(circ)
        self.body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, radius))
        shape = pymunk.Circle(self.body, radius)
        shape.friction = CONTACT_FRICTION
        shape.elasticity = 0.0
        shape.collision_type = ROBOT_COLLISION_TYPE
        shape.filter = pymunk.ShapeFilter(categories=ROBOT)
        # The wheels drive the body through velocity constraints of finite force from a
        # kinematic control body (pymunk's top-down "tank" pattern), so contacts, which have
        # unbounded force, win against the motors instead of being overwritten each step.
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pivot = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        for joint in (pivot, gear):
            joint.max_bias = 0.0
            joint.max_force = MOTOR_FORCE_MARGIN * max_travel / TICK_S / self.physics_dt
        self.space.add(self.body, shape, self.control, pivot, gear)
        tag_static_shapes(self.space, len(arena.walls))
        self._hook()
        self._chipmunk_handles()
        self.set_pose(arena.start.x, arena.start.y, arena.start.theta)

        self.time = 0.0
        self._pending = 0.0
        self._target = (0.0, 0.0)
        self._encoder = [0.0, 0.0]
        self._speed = (0, 0)
        self.collisions = 0
        self._contacts = 0

        self.ir_curve = IRCurve(m.ir)
        poses = [(s.x_mm, s.y_mm, s.angle_deg) for s in m.ir_sensors]
        self.ir_fan: RayFan = ir_fan(poses, m.ir.rays, m.ir.spread_deg)
        # Each ray starts at its point nearest the body centre (inside the body), `back`
        # before the sensor, so that a sensor pressed into a wall still sees it; distances
        # are then measured from the sensor.
        fan = self.ir_fan
        self._ir_back = np.maximum(fan.x * fan.cos + fan.y * fan.sin, 0.0)
        fan.x -= self._ir_back * fan.cos
        fan.y -= self._ir_back * fan.sin
        spread = m.ir.spread_deg if m.ir.rays > 1 else 0.0
        offsets = np.linspace(-spread, spread, m.ir.rays)
        # Each ray reports the depth of what it hits along the sensor's axis, so a flat wall
        # square to the sensor reads the table value whatever the fan's spread.
        self._ir_axial = np.tile(np.cos(np.radians(offsets)), 8)
        self._ir_depth = np.empty(len(fan))
        self._ir_mean = np.kron(np.eye(8), np.full(m.ir.rays, 1.0 / m.ir.rays))  # (8, 8·rays)
        # One reflectivity for every wall and object (the common case) is folded into the
        # mean, sparing a step the per-ray lookup of what each ray hit.
        surfaces = self.geometry.hit_reflectivity[:-1]
        self._ir_mean_uniform = (self._ir_mean * surfaces[0] if len(surfaces)
                                 and np.all(surfaces == surfaces[0]) else None)
        self._dark = np.full(8, float(m.ambient.dark))
        self._reading_range = np.array([0.0, float(READING_MAX)])
        self._no_noise = np.zeros(0)
        self._sensor_x = np.array([p[0] for p in poses])
        self._sensor_y = np.array([p[1] for p in poses])
        self._sensor_facing = np.radians([p[2] for p in poses])
        self._lamps = np.array([[la.x, la.y, la.strength, la.reach] for la in arena.lamps],
                               dtype=np.float64).reshape(-1, 4)
        cr = m.colour_range
        self.colour_fan = colour_range_fan(cr.rays, cr.arc_deg)
        self.renderer = CameraRenderer(m.camera, arena, self.geometry, self.rng.spawn(1)[0])
        # Every ray of a step (IR fans, colour range, camera columns) is cast in one batch the
        # first time any sensor is read after the robot moved.
        fans = (self.ir_fan, self.colour_fan, self.renderer.fan)
        self._all_rays = RayFan(
            [float(v) for fan in fans for v in fan.x], [float(v) for fan in fans for v in fan.y],
            [float(v) for fan in fans for v in fan.angle])
        n_ir, n_cr = len(self.ir_fan), len(self.colour_fan)
        self._ir_part = slice(0, n_ir)
        self._colour_part = slice(n_ir, n_ir + n_cr)
        self._camera_part = slice(n_ir + n_cr, None)
        self._fan_cast = FanCaster(self.geometry, self._all_rays.x, self._all_rays.y,
                                   self._all_rays.cos, self._all_rays.sin)
        self._hits: RayHits | None = None
        # per colour-range ray: is the object it would hit red (index −1, nothing: False)
        self._red_by_index = np.append(self.geometry.object_red, False)
        # the sum over each group of adjacent rays, times the formula's scale
        self._red_inverse = np.empty(len(self.colour_fan))
        self._cr_groups = np.kron(np.eye(cr.groups), np.full(cr.rays // cr.groups, cr.scale))
        xmin, ymin, xmax, ymax = arena.bounds()
        self.pymunk_caster = PymunkCaster(lambda: self.space,
                                          2.0 * math.hypot(xmax - xmin, ymax - ymin),
                                          self._camera_part.start or 0,
                                          self.geometry.wall_normal)
        n_items = len(arena.walls) + len(arena.objects)
        #: casts rays (ox, oy, dx, dy) → RayHits: numpy for all rays at once, or pymunk's
        #: index for very large arenas (bench/sim.py forces either to compare them)
        self.caster: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], RayHits] = (
            self.geometry.cast if n_items <= VECTOR_LIMIT else self.pymunk_caster)

    @property
    def reference(self) -> bool:
        """Cast and draw with the numpy reference implementations instead of the compiled
        kernels (`sim_backend.kernels`); the same numbers bit for bit, only slower."""
        return self.geometry.reference

    @reference.setter
    def reference(self, value: bool) -> None:
        self.geometry.reference = self.renderer.reference = value

    # --- motion ---------------------------------------------------------------------------
    def set_wheel_speeds(self, left: float, right: float) -> None:
        lim = float(self.model.max_speed)
        self._target = (max(-lim, min(lim, float(left))), max(-lim, min(lim, float(right))))

    def step(self, dt: float, times: int = 1) -> None:
        """Run dt seconds, `times` times over: the same numbers as `times` calls of
        `step(dt)`, bit for bit (each call's encoder chord, speed and clock sum), with the
        per-call set-up done once (the firmware's 10 ms ticks cost more in set-up than in
        physics)."""
        if not dt >= 0.0:
            raise ValueError(f"step dt must be >= 0 s, got {dt!r}")
        dt_phys = self.physics_dt
        counts: list[int] = []  # whole physics steps of each call, as each call counts them
        pending = self._pending
        for _ in range(times):
            pending += dt
            n = int((pending + 1e-9) // dt_phys)
            if n:
                pending = max(0.0, pending - n * dt_phys)
                counts.append(n)
        self._pending = pending
        if not counts:
            return
        total = sum(counts)
        unit, base, noise = self._motion
        if noise > 0:
            # the same numbers as 1 + rng.uniform(-noise, noise, (n, 2)) per call, without the
            # array: the generator's doubles come in the same order drawn at once or call by call
            factors = [1.0 + (-noise + 2.0 * noise * u)
                       for u in self.rng.random(2 * total).tolist()]
        else:
            factors = [1.0] * (2 * total)
        tl, tr = self._target[0] * unit, self._target[1] * unit
        # Chipmunk directly: pymunk's property and `Space.step` wrappers cost more than the
        # physics of a step here. The wrappers' extra work (deferred adds and removes, post-step
        # callbacks) is never needed: nothing changes the space while it steps.
        c_space, c_body, c_control = self._c_space, self._c_body, self._c_control
        set_velocity, set_spin, space_step, get_angle = _CHIPMUNK_STEP
        per_mm, half_base = self._per_mm, self._half_base
        start = chipmunk.cpBodyGetPosition(c_body)
        x0, y0 = start.x, start.y
        a = get_angle(c_body)
        enc_l, enc_r = self._encoder
        start_l, start_r = enc_l, enc_r
        clock = self.time
        k = 0  # the first factor of this call
        for n in counts:
            a0 = a
            for i in range(k, k + 2 * n, 2):
                vl, vr = tl * factors[i], tr * factors[i + 1]
                v = 0.5 * (vl + vr)
                set_velocity(c_control, (v * math.cos(a), v * math.sin(a)))
                set_spin(c_control, (vr - vl) / base)
                space_step(c_space, dt_phys)
                a = get_angle(c_body)
            k += 2 * n
            # What each wheel rolled, from the body's actual motion over the call: the chord
            # of an arc points along the mean heading, so this is exact for steady wheel speeds.
            end = chipmunk.cpBodyGetPosition(c_body)
            mid = 0.5 * (a0 + a)
            forward = (end.x - x0) * math.cos(mid) + (end.y - y0) * math.sin(mid)
            turn = (a - a0) * half_base
            start_l, start_r = enc_l, enc_r
            enc_l = start_l + (forward - turn) * per_mm
            enc_r = start_r + (forward + turn) * per_mm
            x0, y0 = end.x, end.y
            clock += n * dt_phys
        self._hits = None
        self._encoder = [enc_l, enc_r]
        ticks = counts[-1] * dt_phys / TICK_S  # the speed the last call measured
        self._speed = (round((enc_l - start_l) / ticks), round((enc_r - start_r) / ticks))
        self.time = clock

    # Contacts are counted by pymunk callbacks, called only when a contact begins or ends
    # (asking for the body's arbiters every physics step would cost more than the step).
    def _hook(self) -> None:
        self.space.on_collision(ROBOT_COLLISION_TYPE, None, begin=self._begin,
                                separate=self._separate)

    def _unhook(self) -> None:
        self.space.on_collision(ROBOT_COLLISION_TYPE, None, begin=pymunk.empty_callback,
                                separate=pymunk.empty_callback)

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self._contacts == 0:
            self.collisions += 1
        self._contacts += 1

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._contacts = max(0, self._contacts - 1)

    @property
    def in_contact(self) -> bool:
        """Touching a wall or an object now."""
        return self._contacts > 0

    @property
    def pose(self) -> tuple[float, float, float]:
        p = chipmunk.cpBodyGetPosition(self._c_body)
        return float(p.x), float(p.y), float(chipmunk.cpBodyGetAngle(self._c_body))

    def set_pose(self, x: float, y: float, theta: float) -> None:
        self.body.position = (x, y)
        self.body.angle = theta
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self.body)
        self._hits = None

    # --- encoders -------------------------------------------------------------------------
    def encoders(self) -> tuple[int, int]:
        return _wrap_int32(self._encoder[0]), _wrap_int32(self._encoder[1])

    def set_encoders(self, left: int, right: int) -> None:
        self._encoder = [float(left), float(right)]

    def measured_speed(self) -> tuple[int, int]:
        return self._speed

    # --- sensors --------------------------------------------------------------------------
    def _cast(self) -> RayHits:
        """Every ray of the step, cast once per pose. `geometry.cast` on the World's own rays
        is answered by `FanCaster`, the same cast with the per-ray work precomputed."""
        if self._hits is None:
            x, y, theta = self.pose
            if self.caster == self.geometry.cast:
                self._hits = self._fan_cast(x, y, theta)
            else:
                self._hits = self.caster(*self._all_rays.in_world(x, y, theta))
        return self._hits

    def ir_noise_free(self) -> FloatArray:
        """The 8 proximity readings before noise and rounding (for calibration and tests)."""
        hits, part = self._cast(), self._ir_part
        if self.reference:
            t = hits.depth[:, part].min(0)
            d = (t - self._ir_back) * self._ir_axial  # < 0 reads as 0: the curve's left end
        else:
            d = self._ir_depth  # scratch: the curve's lookup copies it
            kernels.ir_depths(hits.depth, 0, self._ir_back, self._ir_axial, d)
        if self._ir_mean_uniform is not None:
            uniform: FloatArray = self._ir_mean_uniform @ self.ir_curve(d)
            return uniform
        hit = np.where(hits.hits_object[part], hits.object_index[part] + self.geometry.n_walls,
                       hits.wall_index[part])
        per_ray = self.ir_curve(d) * self.geometry.hit_reflectivity[hit]
        out: FloatArray = self._ir_mean @ per_ray
        return out

    def proximity(self) -> npt.NDArray[np.int64]:
        return self._noisy_reading(self.ir_noise_free(), self.model.ir.noise_sigma)

    def ambient(self) -> npt.NDArray[np.int64]:
        dark = self.model.ambient.dark
        if len(self._lamps):
            x, y, theta = self.pose
            c, s = math.cos(theta), math.sin(theta)
            sx = x + c * self._sensor_x - s * self._sensor_y
            sy = y + s * self._sensor_x + c * self._sensor_y
            value = ambient_light(sx, sy, self._sensor_facing + theta, self._lamps, dark)
        else:
            value = self._dark
        return self._noisy_reading(value, self.model.ambient.noise_sigma)

    def _noisy_reading(self, value: FloatArray, sigma: float) -> npt.NDArray[np.int64]:
        if self.reference:
            return self._noisy_reading_reference(value, sigma)
        noise = (cast(FloatArray, self.rng.standard_normal(value.shape[0])) if sigma > 0
                 else self._no_noise)
        reading = np.empty(value.shape[0], dtype=np.int64)
        kernels.readings(value, noise, sigma, float(READING_MAX), reading)
        return reading

    def _noisy_reading_reference(self, value: FloatArray, sigma: float
                                 ) -> npt.NDArray[np.int64]:
        if sigma > 0:
            value = value + sigma * self.rng.standard_normal(value.shape[0])
        # interp through (0, 0) and (max, max) clamps to 0..max exactly (x ↦ 1.0 · x in
        # between), in one call where np.clip's wrapper or minimum(maximum()) take two
        clamped = np.interp(value, self._reading_range, self._reading_range)
        reading: npt.NDArray[np.int64] = clamped.round().astype(np.int64)
        return reading

    def colour_range(self) -> FloatArray:
        """`colour_range_values` of the colour rays, with the per-arena lookups precomputed."""
        hits, part = self._cast(), self._colour_part
        if self.reference:
            red = self._red_by_index[hits.object_index[part]] & hits.hits_object[part]
            inv = red / np.maximum(hits.object_t[part], 1e-9)  # a red hit is the nearest thing
        else:
            inv = self._red_inverse  # scratch: the product below copies it
            kernels.red_inverse(hits.depth, hits.item_index, part.start, self._red_by_index, inv)
        out: FloatArray = self._cr_groups @ inv
        return out

    def camera(self) -> Frame:
        return self.renderer.render(self._cast(), self.rng, self._camera_part.start or 0)

    # --- state ----------------------------------------------------------------------------
    def snapshot(self) -> WorldState:
        # pymunk's copy does not carry its contact cache bit for bit, so the world itself
        # continues on a copy of the stored space, exactly like every later restore.
        self._unhook()  # a copied handler would drag a copy of this World along
        stored = self.space.copy()
        self._adopt(stored.copy())
        return WorldState(
            time=self.time, pending=self._pending, wheel_target=self._target,
            encoder=(self._encoder[0], self._encoder[1]), speed=self._speed,
            collisions=self.collisions, contacts=self._contacts,
            rng_state=copy.deepcopy(dict(self.rng.bit_generator.state)), space=stored,
        )

    def restore(self, state: WorldState) -> None:
        self._adopt(state.space.copy())
        self.time, self._pending, self._target = state.time, state.pending, state.wheel_target
        self._encoder = [state.encoder[0], state.encoder[1]]
        self._speed = state.speed
        self.collisions, self._contacts = state.collisions, state.contacts
        self.rng.bit_generator.state = copy.deepcopy(state.rng_state)
        self._hits = None

    def _adopt(self, space: pymunk.Space) -> None:
        self.space = space
        self.body = next(b for b in space.bodies if b.body_type == pymunk.Body.DYNAMIC)
        self.control = next(b for b in space.bodies if b.body_type == pymunk.Body.KINEMATIC)
        self._hits = None
        self._hook()
        self._chipmunk_handles()

    def _chipmunk_handles(self) -> None:
        self._c_space = getattr(self.space, "_space")  # noqa: B009 (pymunk's private handles)
        self._c_body = getattr(self.body, "_body")  # noqa: B009
        self._c_control = getattr(self.control, "_body")  # noqa: B009
