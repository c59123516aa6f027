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
def _near_items(state: FloatArray, n: int, reach: float, seg: FloatArray, circ: FloatArray,
                near_seg: IntArray, near_circ: IntArray) -> tuple[int, int]:
    """The items within `reach` of robot n's centre: their indices into near_seg and
    near_circ, and how many of each."""
    ns = nc = 0
    for k in range(seg.shape[0]):
        px, py = state[n, X] - seg[k, 0], state[n, Y] - seg[k, 1]
        ex, ey = seg[k, 2], seg[k, 3]
        t = (px * ex + py * ey) / (ex * ex + ey * ey)
        t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
        dx, dy = px - t * ex, py - t * ey
        if dx * dx + dy * dy < reach * reach:
            near_seg[ns] = k
            ns += 1
    for k in range(circ.shape[0]):
        dx, dy = state[n, X] - circ[k, 0], state[n, Y] - circ[k, 1]
        if dx * dx + dy * dy < (reach + circ[k, 2]) ** 2:
            near_circ[nc] = k
            nc += 1
    return ns, nc


@jit
def _contacts(x: float, y: float, vx: float, vy: float, radius: float, seg: FloatArray,
              circ: FloatArray, near_seg: IntArray, ns: int, near_circ: IntArray, nc: int
              ) -> tuple[float, float, float, float, bool]:
    """A robot at (x, y) moving at (vx, vy) against the wall segments (x1, y1, ex, ey,
    normal x, normal y) and object discs (x, y, r) listed in near_seg[:ns], near_circ[:nc]:
    moved out of each item it overlaps along the contact normal, its velocity into the item
    cancelled. Returns x, y, vx, vy and whether it touches an item."""
    touching = False
    for _ in range(CONTACT_PASSES):
        pushed = False
        for j in range(ns + nc):
            if j < ns:
                k = near_seg[j]
                px, py = x - seg[k, 0], y - seg[k, 1]
                ex, ey = seg[k, 2], seg[k, 3]
                t = (px * ex + py * ey) / (ex * ex + ey * ey)
                t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
                dx, dy = px - t * ex, py - t * ey
                reach, fx, fy = radius, seg[k, 4], seg[k, 5]  # centre on it: out along its normal
            else:
                k = near_circ[j - ns]
                dx, dy = x - circ[k, 0], y - circ[k, 1]
                reach, fx, fy = radius + circ[k, 2], 1.0, 0.0
            d2 = dx * dx + dy * dy
            if d2 >= (reach + CONTACT_EPS) ** 2:  # the square root only for items in reach
                continue
            d = math.sqrt(d2)
            touching = True
            nx, ny = (dx / d, dy / d) if d > 0.0 else (fx, fy)
            if d < reach:
                pushed = True
                x += nx * (reach - d)
                y += ny * (reach - d)
            vn = vx * nx + vy * ny
            if vn < 0.0:
                vx -= vn * nx
                vy -= vn * ny
        if not pushed:  # nothing moved: a second pass would find the same
            break
    return x, y, vx, vy, touching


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
    near_seg = np.empty(seg.shape[0], dtype=np.intp)
    near_circ = np.empty(circ.shape[0], dtype=np.intp)
    for n in range(state.shape[0]):
        if not active[n]:
            continue
        # Only items the robot can reach in this call are tested: it moves at most its
        # fastest wheel (noise included) or its current speed per substep, and a push out
        # of one item is at most that far again.
        fastest = max(abs(target[n, 0]), abs(target[n, 1]))
        if noisy:
            fastest *= 2.0
        speed = max(fastest, math.sqrt(state[n, VX] ** 2 + state[n, VY] ** 2))
        reach = radius + CONTACT_EPS + 2.0 * speed * dt * (substeps + 1)
        ns, nc = _near_items(state, n, reach, seg, circ, near_seg, near_circ)
        x, y, a, vx, vy, spin = (state[n, X], state[n, Y], state[n, THETA], state[n, VX],
                                 state[n, VY], state[n, SPIN])
        was = touching[n]
        for k in range(substeps):
            vl, vr = target[n, 0], target[n, 1]
            if noisy:
                vl, vr = vl * factors[n, 2 * k], vr * factors[n, 2 * k + 1]
            v = 0.5 * (vl + vr)
            cvx, cvy, cspin = v * math.cos(a), v * math.sin(a), (vr - vl) / base
            x += vx * dt
            y += vy * dt
            a += spin * dt
            dvx, dvy = cvx - vx, cvy - vy
            size = math.sqrt(dvx * dvx + dvy * dvy)
            if size > impulse:
                dvx, dvy = dvx * impulse / size, dvy * impulse / size
            vx += dvx
            vy += dvy
            turn = inertia * (cspin - spin)
            turn = -impulse if turn < -impulse else impulse if turn > impulse else turn
            spin += turn / inertia
            if ns + nc:
                x, y, vx, vy, now = _contacts(x, y, vx, vy, radius, seg, circ, near_seg, ns,
                                              near_circ, nc)
            else:
                now = False
            if now and not was:
                onsets[n] += 1
            was = now
        state[n, X], state[n, Y], state[n, THETA] = x, y, a
        state[n, VX], state[n, VY], state[n, SPIN] = vx, vy, spin
        touching[n] = was
