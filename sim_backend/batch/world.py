"""N worlds of one arena stepped together: `BatchWorld`.

State lives in arrays of shape (N, …): poses and velocities (N, 6), wheel targets (N, 2),
contact flags and onset counts (N,). Physics is `sim_backend.batch.physics` (its own model,
see there); sensors are `BatchSensors` (the single `World`'s functions, the same numbers for
the same pose). Each world has its own `numpy.random.Generator` and draws from it in
`World`'s order (wheel factors per step, then IR noise, then the camera's noise offset), so
a world seeded as a `World` draws the same numbers as that World. Units and speeds as
`World`: mm (the preset's units), s, rad, wheel speeds in pulses per 10 ms. What the RL task
does not read is left out: no encoders, measured speed, ambient light or snapshots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from protocol.robot_model import RobotModel, load_robot_model
from sim_backend.arena import Arena, check_start
from sim_backend.batch import physics
from sim_backend.batch.sensing import BatchHits, BatchSensors
from sim_backend.camera import Frame
from sim_backend.kernels import FloatArray, IntArray, warm_up
from sim_backend.world import MAX_TRAVEL_FRACTION, MOTOR_FORCE_MARGIN, TICK_S


class BatchWorld:
    def __init__(self, arena: Arena, n: int, model: RobotModel | None = None,
                 seeds: Sequence[int] | None = None, bank_seed: int = 0,
                 camera: bool = True) -> None:
        if n < 1:
            raise ValueError(f"a batch needs at least one world, got n={n}")
        self.arena = arena
        self.model = m = model if model is not None else load_robot_model(arena.robot)
        if model is not None:
            check_start(arena, m.body_radius_mm, f"arena with robot {model.name!r}")
        warm_up()
        self.n = n
        seeds = list(range(n)) if seeds is None else list(seeds)
        if len(seeds) != n:
            raise ValueError(f"{len(seeds)} seeds for {n} worlds")
        self.rngs = [np.random.default_rng(s) for s in seeds]
        #: cast the camera's columns with the other rays (off: a step that reads no frame
        #: casts the IR and colour rays only; a frame then casts again)
        self.with_camera = camera
        self.sensors = BatchSensors(arena, m, bank_seed)
        radius = m.body_radius_mm
        max_travel = m.speed_to_mm_s(m.max_speed) * TICK_S
        self.substeps_per_tick = max(1, math.ceil(max_travel / (MAX_TRAVEL_FRACTION * radius)))
        self.physics_dt = TICK_S / self.substeps_per_tick
        # World's joint force limit, times the step: chipmunk's impulse limit per step
        max_force = MOTOR_FORCE_MARGIN * max_travel / TICK_S / self.physics_dt
        self._impulse = max_force * self.physics_dt
        self._inertia = 0.5 * radius * radius  # pymunk.moment_for_circle(1, 0, r)
        geo = self.sensors.geometry
        normal = geo.wall_normal
        self._segments = np.ascontiguousarray(np.hstack([geo.seg_a, geo.seg_e, normal]))
        self._circles = np.ascontiguousarray(np.hstack([geo.circ_c, geo.circ_r[:, None]]))
        self.state = np.zeros((n, 6))
        self.state[:, :3] = (arena.start.x, arena.start.y, arena.start.theta)
        self.target = np.zeros((n, 2))  # protocol units
        self.touching = np.zeros(n, dtype=bool)
        self.collisions = np.zeros(n, dtype=np.int64)
        self.time = 0.0
        self._hits: BatchHits | None = None

    # --- motion ---------------------------------------------------------------------------
    @property
    def poses(self) -> FloatArray:
        """(N, 3) x, y, θ (a copy)."""
        out: FloatArray = self.state[:, :3].copy()
        return out

    def set_pose(self, i: int, x: float, y: float, theta: float) -> None:
        """Place world i at rest (as `World.set_pose`)."""
        self.state[i] = (x, y, theta, 0.0, 0.0, 0.0)
        self.touching[i] = False
        self._hits = None

    def reseed(self, i: int, seed: int) -> None:
        self.rngs[i] = np.random.default_rng(seed)

    def set_wheel_speeds(self, speeds: npt.ArrayLike) -> None:
        """(N, 2) left, right speeds, clamped to the model's maximum as `World` clamps them."""
        lim = float(self.model.max_speed)
        self.target = np.clip(np.asarray(speeds, dtype=np.float64).reshape(self.n, 2), -lim, lim)

    def step_ticks(self, ticks: int, active: npt.NDArray[np.bool_] | None = None) -> None:
        """Run `ticks` 10 ms ticks of every world (`World.step(TICK_S, ticks)`), or of the
        `active` ones only (the others neither move nor draw noise)."""
        substeps = ticks * self.substeps_per_tick
        if substeps <= 0:
            return
        moving = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, bool)
        noise = self.model.wheel_speed_noise
        factors = np.zeros((self.n, 2 * substeps if noise > 0 else 0))
        if noise > 0:
            for i in np.flatnonzero(moving).tolist():
                factors[i] = 1.0 + (-noise + 2.0 * noise * self.rngs[i].random(2 * substeps))
        m = self.model
        physics.advance(self.state, self.target * m.speed_unit_mm_s, factors, substeps,
                        self.physics_dt, m.wheel_base_mm, self._inertia, self._impulse,
                        m.body_radius_mm, self._segments, self._circles, moving,
                        self.touching, self.collisions)
        self.time += substeps * self.physics_dt
        self._hits = None

    # --- sensors --------------------------------------------------------------------------
    def hits(self, camera: bool = True, index: IntArray | None = None) -> BatchHits:
        """The rays of every world (or of worlds `index`) at its pose, cast once per pose
        (with the camera's columns, or, without `camera`, the IR and colour rays only)."""
        camera = camera or self.with_camera
        if index is not None:
            return self.sensors.cast(self.state[index, :3], camera)
        h = self._hits
        if h is None or (camera and h.depth.shape[2] <= self.sensors.camera_start):
            h = self._hits = self.sensors.cast(self.state[:, :3], camera)
        return h

    def _rngs(self, index: IntArray | None) -> list[np.random.Generator]:
        return self.rngs if index is None else [self.rngs[i] for i in index.tolist()]

    def ir_noise_free(self, index: IntArray | None = None) -> FloatArray:
        return self.sensors.ir_noise_free(self.hits(False, index))

    def proximity(self, index: IntArray | None = None) -> npt.NDArray[np.int64]:
        """(N, 8) readings (of worlds `index`), each world's noise from its own generator."""
        sigma = self.model.ir.noise_sigma
        noise = (np.stack([rng.standard_normal(8) for rng in self._rngs(index)]) if sigma > 0
                 else None)
        return self.sensors.readings(self.ir_noise_free(index), noise, sigma)

    def colour_range(self, index: IntArray | None = None) -> FloatArray:
        return self.sensors.colour_range(self.hits(False, index))

    def camera(self, index: IntArray | None = None) -> Frame:
        """(N, H, W, 3) frames (of worlds `index`)."""
        return self.sensors.camera(self.hits(True, index), self._rngs(index))
