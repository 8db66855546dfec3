"""The compiled narrow phase against the vectorised reference it replaces per step.

`geometry.sphere_box_proximity` (distances, normals, witness points), `ContactLaw.forces`
(the law) and pinocchio's motion and force algebra (the bodies' twists relative to the box,
each body's wrench in its own frame) give the expected values; the kernel must give the same
for spheres outside, penetrating, with their centres inside the box (deep) and on the faces'
planes (not edges), carried by several bodies moving in every direction.
"""

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.geometry import sphere_box_proximity
from space_id_sim.contact import ContactLaw
from space_id_sim.narrow_phase import ROW, evaluate, law_constants

SIZE = np.array([0.3, 0.4, 0.5])
# damping high enough that a body receding at ~1 m/s separates (the force clipped to zero)
LAW = ContactLaw(damping=2e6, friction=0.4, slip_speed=2e-3)


def _case(seed: int, n: int, groups: int):
    """Spheres placed in the box frame (outside, touching, deep, on faces' planes), each
    carried by one of `groups` bodies at random placements and twists."""
    rng = np.random.default_rng(seed)
    quaternions = rng.normal(size=(groups, 4))
    placements = [pin.SE3(pin.Quaternion(q / np.linalg.norm(q)).matrix(), t)
                  for q, t in zip(quaternions, rng.uniform(-1.0, 1.0, (groups, 3)),
                                  strict=True)]
    owner = rng.integers(0, groups, n)
    radius = rng.uniform(0.005, 0.03, n)
    centers = rng.uniform(-0.1, 1.1, (n, 3)) * SIZE
    # on one face's plane (not on an edge: there the face a centre leaves by is decided by
    # rounding, in either form)
    axis = rng.integers(0, 3, n // 8)
    rows = np.arange(n // 8)
    centers[rows, axis] = np.round(centers[rows, axis] / SIZE[axis]) * SIZE[axis]
    centers[n // 8: n // 4] = rng.uniform(0.2, 0.8, (n // 8, 3)) * SIZE  # deep inside
    local = np.array([placements[k].actInv(c) for k, c in zip(owner, centers, strict=True)])
    # the first body fast enough that some of its spheres separate, the others slipping
    # below and above the slip speed
    twists = rng.normal(size=(groups, 6)) * rng.choice([1e-4, 1e-2, 1.0], (groups, 1))
    twists[0] *= 3.0 / np.linalg.norm(twists[0])
    target_twist = rng.normal(size=6) * 0.05
    tips = rng.random(n) < 0.3
    tips[0] = True
    return placements, owner, radius, centers, local, twists, target_twist, tips


def _reference(placements, owner, radius, centers, twists, target_twist):
    prox = sphere_box_proximity(centers, radius, SIZE)
    hit = np.flatnonzero(prox.distance < 0.0)
    target = pin.Motion(target_twist)
    relative = [(m.act(pin.Motion(t)) - target).vector for m, t in zip(placements, twists,
                                                                        strict=True)]
    point = prox.point[hit]
    rel = np.array([relative[k] for k in owner[hit]])
    velocity = rel[:, :3] + np.cross(rel[:, 3:], point)
    force = LAW.forces(-prox.distance[hit], velocity, prox.normal[hit])
    wrenches = np.zeros((len(placements), 6))
    for k, m in enumerate(placements):
        mine = owner[hit] == k
        about_box = pin.Force(force[mine].sum(0), np.cross(point[mine], force[mine]).sum(0))
        wrenches[k] = m.actInv(about_box).vector
    total = np.concatenate([force.sum(0), np.cross(point, force).sum(0)])
    rows = np.hstack([point, force, -prox.distance[hit, None]])
    return prox.distance, rows, wrenches, total


@pytest.mark.parametrize(('seed', 'n', 'groups'), [(1, 400, 1), (2, 400, 3), (3, 64, 5)])
def test_the_kernel_gives_what_the_vectorised_reference_gives(seed, n, groups):
    placements, owner, radius, centers, local, twists, target_twist, tips = _case(seed, n,
                                                                                 groups)
    distances, rows, wrenches = np.zeros(n), np.zeros((n, ROW)), np.zeros((groups, 6))
    homogeneous = np.array([m.homogeneous for m in placements])
    hits, tip_distance, total = evaluate(homogeneous, twists, target_twist, local, radius,
                                         owner.astype(np.int64), tips, SIZE, law_constants(LAW),
                                         distances, rows, wrenches)
    ref_distance, ref_rows, ref_wrenches, ref_total = _reference(
        placements, owner, radius, centers, twists, target_twist)
    assert 0 < hits < n, 'some spheres touch, some do not'
    assert np.sum(ref_distance < -radius) >= n // 8, 'centres inside the box are tested'
    assert np.sum(np.all(ref_rows[:, 3:6] == 0.0, axis=1)) > 0, 'a separating row is tested'
    np.testing.assert_allclose(distances, ref_distance, rtol=0, atol=1e-12)
    assert tip_distance == pytest.approx(ref_distance[tips].min(), abs=1e-12)
    scale = np.abs(ref_rows).max(axis=0)
    np.testing.assert_allclose(rows[:hits], ref_rows, rtol=0, atol=1e-11 * scale.max())
    np.testing.assert_allclose(wrenches, ref_wrenches, rtol=0,
                               atol=1e-11 * np.abs(ref_wrenches).max())
    np.testing.assert_allclose(total, ref_total, rtol=0, atol=1e-11 * np.abs(ref_total).max())


def test_no_touching_sphere_gives_no_wrench():
    placements, owner, radius, centers, local, twists, target_twist, tips = _case(4, 50, 2)
    far = [pin.SE3(m.rotation, m.translation + np.array([5.0, 0.0, 0.0])) for m in placements]
    distances, rows, wrenches = np.zeros(50), np.zeros((50, ROW)), np.ones((2, 6))
    hits, tip_distance, total = evaluate(np.array([m.homogeneous for m in far]), twists,
                                         target_twist, local, radius, owner.astype(np.int64),
                                         tips, SIZE, law_constants(LAW), distances, rows,
                                         wrenches)
    assert hits == 0
    assert tip_distance > 4.0
    assert not np.any(wrenches) and not np.any(total)
