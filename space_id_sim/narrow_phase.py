"""The contact narrow phase, compiled: sphere-box distances, the contact law and the wrench on
each body, for the spheres near the target, in one call per evaluation of the dynamics.

The simulator evaluates it at every physics step; in Python each of its few dozen small
operations costs more than its arithmetic (docs/benchmarks.md). It computes what
`geometry.sphere_box_proximity` and `ContactLaw.forces` compute, which stay as the reference
(`test/test_narrow_phase.py` holds the two equal).
"""

import math

import numpy as np
from numba import njit

from space_id_common.geometry import INSIDE
from space_id_sim.contact import ContactLaw

ROW = 7  # a contact row: point (3), force on the robot (3), depth; target frame


def law_constants(law: ContactLaw) -> np.ndarray:
    """The law's constants in the kernel's order."""
    return np.array([law.stiffness, law.damping, law.exponent, law.friction, law.slip_speed])


# Compiled when this module is first imported (or read from numba's cache beside it): every
# argument a C-contiguous array of these types; any other raises a TypeError, never a silent
# second compilation.
SIGNATURE = ('Tuple((int64, float64, float64[::1]))('
             'float64[:, :, ::1], float64[:, ::1], float64[::1], float64[:, ::1], float64[::1], '
             'int64[::1], boolean[::1], float64[::1], float64[::1], float64[::1], '
             'float64[:, ::1], float64[:, ::1])')


@njit(cache=True, nogil=True)
def _evaluate(placements, twists, target_twist, local, radius, owner, tips, size, law,
              distances, rows, wrenches):  # pragma: no cover - compiled
    """The body of `evaluate` (array layouts left to the caller)."""
    stiffness, damping, exponent, friction, slip = law[0], law[1], law[2], law[3], law[4]
    sx, sy, sz = size[0], size[1], size[2]
    groups = placements.shape[0]
    # each body's twist relative to the box, box coordinates, about the box origin
    relative = np.zeros((groups, 6))
    for k in range(groups):
        r = placements[k]
        wx = r[0, 0] * twists[k, 3] + r[0, 1] * twists[k, 4] + r[0, 2] * twists[k, 5]
        wy = r[1, 0] * twists[k, 3] + r[1, 1] * twists[k, 4] + r[1, 2] * twists[k, 5]
        wz = r[2, 0] * twists[k, 3] + r[2, 1] * twists[k, 4] + r[2, 2] * twists[k, 5]
        lx = r[0, 0] * twists[k, 0] + r[0, 1] * twists[k, 1] + r[0, 2] * twists[k, 2]
        ly = r[1, 0] * twists[k, 0] + r[1, 1] * twists[k, 1] + r[1, 2] * twists[k, 2]
        lz = r[2, 0] * twists[k, 0] + r[2, 1] * twists[k, 1] + r[2, 2] * twists[k, 2]
        px, py, pz = r[0, 3], r[1, 3], r[2, 3]
        relative[k, 0] = lx + py * wz - pz * wy - target_twist[0]
        relative[k, 1] = ly + pz * wx - px * wz - target_twist[1]
        relative[k, 2] = lz + px * wy - py * wx - target_twist[2]
        relative[k, 3] = wx - target_twist[3]
        relative[k, 4] = wy - target_twist[4]
        relative[k, 5] = wz - target_twist[5]
    total = np.zeros((groups, 6))  # about the box origin, box axes
    hits = 0
    tip_distance = np.inf
    for i in range(local.shape[0]):
        k = int(owner[i])
        r = placements[k]
        cx, cy, cz = local[i, 0], local[i, 1], local[i, 2]
        x = r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz + r[0, 3]
        y = r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz + r[1, 3]
        z = r[2, 0] * cx + r[2, 1] * cy + r[2, 2] * cz + r[2, 3]
        px = 0.0 if x < 0.0 else (sx if x > sx else x)
        py = 0.0 if y < 0.0 else (sy if y > sy else y)
        pz = 0.0 if z < 0.0 else (sz if z > sz else z)
        ox, oy, oz = x - px, y - py, z - pz
        gap = math.sqrt(ox * ox + oy * oy + oz * oz)
        if gap > INSIDE:
            d = gap - radius[i]
            nx, ny, nz = ox / gap, oy / gap, oz / gap
        else:  # inside (deep penetration): out through the nearest face, the first of a tie
            faces = (x, y, z, sx - x, sy - y, sz - z)  # to faces -x, -y, -z, +x, +y, +z
            face = 0
            for f in range(1, 6):
                if faces[f] < faces[face]:
                    face = f
            d = -faces[face] - radius[i]
            nx, ny, nz = 0.0, 0.0, 0.0
            px, py, pz = x, y, z
            sign = -1.0 if face < 3 else 1.0
            axis = face % 3
            if axis == 0:
                nx, px = sign, (0.0 if face < 3 else sx)
            elif axis == 1:
                ny, py = sign, (0.0 if face < 3 else sy)
            else:
                nz, pz = sign, (0.0 if face < 3 else sz)
        distances[i] = d
        if tips[i] != 0 and d < tip_distance:
            tip_distance = d
        if d >= 0.0:
            continue
        depth = -d
        t = relative[k]
        vx = t[0] + t[4] * pz - t[5] * py
        vy = t[1] + t[5] * px - t[3] * pz
        vz = t[2] + t[3] * py - t[4] * px
        approach = vx * nx + vy * ny + vz * nz
        fn = depth ** exponent * (stiffness - damping * approach)
        fx, fy, fz = 0.0, 0.0, 0.0
        if fn > 0.0:
            ux, uy, uz = vx - approach * nx, vy - approach * ny, vz - approach * nz
            speed = math.sqrt(ux * ux + uy * uy + uz * uz)
            mu = friction * fn / (speed if speed > slip else slip)
            fx, fy, fz = nx * fn - ux * mu, ny * fn - uy * mu, nz * fn - uz * mu
        w = total[k]
        w[0] += fx
        w[1] += fy
        w[2] += fz
        w[3] += py * fz - pz * fy
        w[4] += pz * fx - px * fz
        w[5] += px * fy - py * fx
        row = rows[hits]
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = px, py, pz, fx, fy, fz, depth
        hits += 1
    # each body's wrench in its own frame (the placement's inverse acting on it)
    robot = np.zeros(6)
    for k in range(groups):
        r = placements[k]
        f, m = total[k, :3], total[k, 3:]
        robot += total[k]
        px, py, pz = r[0, 3], r[1, 3], r[2, 3]
        # moment about the body origin: m - p x f
        mx = m[0] - (py * f[2] - pz * f[1])
        my = m[1] - (pz * f[0] - px * f[2])
        mz = m[2] - (px * f[1] - py * f[0])
        for a in range(3):
            wrenches[k, a] = r[0, a] * f[0] + r[1, a] * f[1] + r[2, a] * f[2]
        wrenches[k, 3] = r[0, 0] * mx + r[1, 0] * my + r[2, 0] * mz
        wrenches[k, 4] = r[0, 1] * mx + r[1, 1] * my + r[2, 1] * mz
        wrenches[k, 5] = r[0, 2] * mx + r[1, 2] * my + r[2, 2] * mz
    return hits, tip_distance, robot


@njit(SIGNATURE, cache=True, nogil=True)
def evaluate(placements, twists, target_twist, local, radius, owner, tips, size, law,
             distances, rows, wrenches):  # pragma: no cover - compiled
    """Contact of the spheres `local` (centres in their body's frame, body `owner`) with the
    box [0, size] in its own frame.

    placements (g, 4, 4): each body's placement in the box frame; twists (g, 6): each body's
    twist in its own frame, target_twist (6,): the box's body twist ([linear, angular]);
    law: `law_constants`. Writes every sphere's signed distance to `distances`, one row per
    penetrating sphere to `rows` (point and force on the robot in box axes, depth) and each
    body's contact wrench in its own frame to `wrenches` (g, 6); returns the rows written,
    the least distance of the spheres flagged in `tips` and the total wrench on the robot
    about the box origin in box axes (6,).
    """
    return _evaluate(placements, twists, target_twist, local, radius, owner, tips, size, law,
                     distances, rows, wrenches)


def pack_spheres(local: np.ndarray, radius: np.ndarray, owner: np.ndarray,
                 tips: np.ndarray) -> np.ndarray:
    """(n, 6) sphere table of `evaluate_in_world`: centre, radius, owner, fingertip flag."""
    return np.ascontiguousarray(np.column_stack([local, radius, owner, tips]), dtype=float)


# The bodies in world coordinates as pinocchio's data holds them, one row per joint: a
# placement (its rotation column by column, then its translation), a twist or a force
# ([linear, angular], in the joint's frame).
PLACEMENT = 12
WORLD_SIGNATURE = ('Tuple((int64, float64))('
                   'float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
                   'int64[::1], float64[::1], float64[::1], float64[:, ::1], float64[::1], '
                   'float64[::1], float64[:, ::1])')


@njit(WORLD_SIGNATURE, cache=True, nogil=True)
def evaluate_in_world(placements, twists, forces, target_force, joints, target_q,
                      target_twist, spheres, constants, distances,
                      rows):  # pragma: no cover - compiled
    """`evaluate` on the bodies `joints` read from world placements and twists (nj, 12 and
    nj, 6), their wrenches written to `forces` (nj, 6) and the opposite of their total, the
    target's (about its origin, its axes), to `target_force`; every one zero when no sphere
    touches. target_q (7,): the box's position and unit quaternion (x, y, z, w); spheres:
    `pack_spheres`; constants: the box size, then `law_constants`. Each body's placement in
    the box frame is the box placement's inverse acting on the body's, the products in
    pinocchio's order (its `XYZQUATToSE3` and `actInv` to the bit: test_narrow_phase.py).
    One call with the inputs where pinocchio leaves them: each argument, array or not, costs
    the call about 0.25 us. Returns the rows written and the fingertips' least distance."""
    x, y, z, w = target_q[3], target_q[4], target_q[5], target_q[6]
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z  # Eigen's quaternion-to-matrix, term by term
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    r = np.empty((3, 3))
    r[0, 0], r[0, 1], r[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    r[1, 0], r[1, 1], r[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    r[2, 0], r[2, 1], r[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    groups = joints.shape[0]
    placed = np.zeros((groups, 4, 4))
    body_twists = np.empty((groups, 6))
    for k in range(groups):
        b = placements[joints[k]]
        d0, d1, d2 = b[9] - target_q[0], b[10] - target_q[1], b[11] - target_q[2]
        for a in range(3):
            for c in range(3):
                placed[k, a, c] = r[0, a] * b[3 * c] + r[1, a] * b[3 * c + 1] + \
                    r[2, a] * b[3 * c + 2]
            placed[k, a, 3] = r[0, a] * d0 + r[1, a] * d1 + r[2, a] * d2
        placed[k, 3, 3] = 1.0
        body_twists[k] = twists[joints[k]]
    wrenches = np.empty((groups, 6))
    hits, tip_distance, robot = _evaluate(placed, body_twists, target_twist, spheres[:, :3],
                                          spheres[:, 3], spheres[:, 4], spheres[:, 5],
                                          constants[:3], constants[3:], distances, rows,
                                          wrenches)
    for k in range(groups):
        for a in range(6):
            forces[joints[k], a] = wrenches[k, a] if hits else 0.0
    for a in range(6):
        target_force[a] = -robot[a] if hits else 0.0
    return hits, tip_distance
