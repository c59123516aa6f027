"""The batched physics: differential drive and disc contacts of N robots, one compiled loop.

This is its own model, not pymunk (a pymunk space steps one world at a time). It keeps what
the single `World` does where there is no contact, step for step:
- the same physics step (`World.physics_dt`: 10 ms over the same substep count);
- chipmunk's order within a step: positions move with the velocity the previous step solved,
  then the motors set the velocity for the next one (so a command acts one substep late);
- the motors as `World`'s finite-force velocity constraints: the linear velocity becomes the
  commanded one (its change clamped to the pivot joint's impulse limit, mass 1), the spin
  likewise through the gear joint's limit on the disc's moment of inertia;
- each wheel's speed times its uniform noise factor, per substep.
In free motion the poses agree with `World`'s to rounding (`tests/sim/batch`).

Contacts differ. The robot disc against wall segments and object discs is resolved by
projection: a body that ends a substep overlapping an item is moved out along the contact
normal to exactly touching, and the velocity's component into the item is removed (no
friction, no restitution, like `World`'s contact material), so a robot driving into a wall
stops there and one driving along it slides. pymunk instead lets the body sink in a little
and pushes it out over a few steps; so after a contact the two models' poses part, and only
the no-penetration and sliding properties are shared (tested separately).
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.kernels import FloatArray, IntArray, jit

#: a body within this distance of an item after a substep counts as touching it
CONTACT_EPS = 1e-6
CONTACT_PASSES = 2  # corner contacts: a push out of one item may push into its neighbour

X, Y, THETA, VX, VY, SPIN = range(6)  # columns of the state array


@jit
def _push_out(state: FloatArray, n: int, nx: float, ny: float, depth: float) -> None:
    """Move robot n out by `depth` along unit normal (nx, ny); cancel velocity into the item."""
    state[n, X] += nx * depth
    state[n, Y] += ny * depth
    vn = state[n, VX] * nx + state[n, VY] * ny
    if vn < 0.0:
        state[n, VX] -= vn * nx
        state[n, VY] -= vn * ny


@jit
def _contacts(state: FloatArray, n: int, radius: float, seg: FloatArray, circ: FloatArray
              ) -> bool:
    """Resolve robot n against every wall segment (x1, y1, ex, ey, normal x, normal y) and
    object disc (x, y, r); True when it touches one."""
    touching = False
    near = radius + CONTACT_EPS
    for _ in range(CONTACT_PASSES):
        pushed = False
        for k in range(seg.shape[0]):
            px, py = state[n, X] - seg[k, 0], state[n, Y] - seg[k, 1]
            ex, ey = seg[k, 2], seg[k, 3]
            t = (px * ex + py * ey) / (ex * ex + ey * ey)
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            dx, dy = px - t * ex, py - t * ey
            d2 = dx * dx + dy * dy
            if d2 < near * near:  # the square root only for the few items in reach
                d = math.sqrt(d2)
                touching = True
                if d > 0.0:
                    nx, ny = dx / d, dy / d
                else:  # centre on the segment: out along its normal
                    nx, ny = seg[k, 4], seg[k, 5]
                pushed |= d < radius
                _push_out(state, n, nx, ny, max(radius - d, 0.0))
        for k in range(circ.shape[0]):
            dx, dy = state[n, X] - circ[k, 0], state[n, Y] - circ[k, 1]
            reach = radius + circ[k, 2]
            d2 = dx * dx + dy * dy
            if d2 < (reach + CONTACT_EPS) ** 2:
                d = math.sqrt(d2)
                touching = True
                nx, ny = (dx / d, dy / d) if d > 0.0 else (1.0, 0.0)
                pushed |= d < reach
                _push_out(state, n, nx, ny, max(reach - d, 0.0))
        if not pushed:  # nothing moved: a second pass would find the same
            break
    return touching


@jit
def advance(state: FloatArray, target: FloatArray, factors: FloatArray, substeps: int,
            dt: float, base: float, inertia: float, impulse: float, radius: float,
            seg: FloatArray, circ: FloatArray, active: np.ndarray, touching: np.ndarray,
            onsets: IntArray) -> None:
    """Run `substeps` physics steps of every robot.

    state (N, 6): x, y, θ, vx, vy, spin; target (N, 2) wheel speeds in mm/s; factors (N,
    2 · substeps) the wheels' noise factors (left, right per substep), or (N, 0) for none;
    impulse: the motors' impulse limit per step (linear, and angular on `inertia`);
    active (N,) bool: the worlds to run; touching (N,) bool, updated; onsets (N,) contact
    onsets, incremented."""
    noisy = factors.shape[1] > 0
    for n in range(state.shape[0]):
        if not active[n]:
            continue
        for k in range(substeps):
            vl, vr = target[n, 0], target[n, 1]
            if noisy:
                vl, vr = vl * factors[n, 2 * k], vr * factors[n, 2 * k + 1]
            v = 0.5 * (vl + vr)
            a = state[n, THETA]
            cvx, cvy, cspin = v * math.cos(a), v * math.sin(a), (vr - vl) / base
            state[n, X] += state[n, VX] * dt
            state[n, Y] += state[n, VY] * dt
            state[n, THETA] = a + state[n, SPIN] * dt
            dvx, dvy = cvx - state[n, VX], cvy - state[n, VY]
            size = math.sqrt(dvx * dvx + dvy * dvy)
            if size > impulse:
                dvx, dvy = dvx * impulse / size, dvy * impulse / size
            state[n, VX] += dvx
            state[n, VY] += dvy
            turn = inertia * (cspin - state[n, SPIN])
            turn = -impulse if turn < -impulse else impulse if turn > impulse else turn
            state[n, SPIN] += turn / inertia
            now = _contacts(state, n, radius, seg, circ)
            if now and not touching[n]:
                onsets[n] += 1
            touching[n] = now
