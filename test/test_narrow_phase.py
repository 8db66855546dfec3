"""The compiled narrow phase against the vectorised reference it replaces per step.

`geometry.sphere_box_proximity` (distances, normals, witness points), `ContactLaw.forces`
(the law) and pinocchio's motion and force algebra (the bodies' twists relative to the box,
each body's wrench in its own frame) give the expected values; the kernel must give the same
for spheres outside, penetrating, with their centres inside the box (deep) and on the faces'
planes (not edges), carried by several bodies moving in every direction. The simulator's
entry (`evaluate_in_world`) must give what `evaluate` gives on the placements pinocchio
computes, to the bit, reading and writing pinocchio's own vectors in place.
"""

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.geometry import sphere_box_proximity
from space_id_sim.contact import ContactLaw
from space_id_sim.narrow_phase import (
    ROW,
    evaluate,
    evaluate_in_world,
    law_constants,
    pack_spheres,
)
from space_id_sim.world import vector_view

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


def _world_case(seed: int, n: int, joints: list[int], njoints: int = 7, shift: float = 0.0):
    """A `_case` with its bodies at the given joints of pinocchio vectors, in world
    coordinates: the box at a random placement, the joints at box placement * body's."""
    placements, owner, radius, centers, local, twists, target_twist, tips = _case(
        seed, n, len(joints))
    rng = np.random.default_rng(seed + 100)
    quaternion = rng.normal(size=4)
    target_q = np.concatenate([rng.uniform(-2.0, 2.0, 3) + [shift, 0.0, 0.0],
                               quaternion / np.linalg.norm(quaternion)])
    target = pin.XYZQUATToSE3(target_q)
    world = pin.StdVec_SE3()
    world.extend([pin.SE3.Random() for _ in range(njoints)])
    motions = pin.StdVec_Motion()
    motions.extend([pin.Motion.Random() for _ in range(njoints)])
    forces = pin.StdVec_Force()
    forces.extend([pin.Force(np.ones(6)) for _ in range(njoints)])
    for k, j in enumerate(joints):
        world[j] = target * placements[k]
        motions[j] = pin.Motion(twists[k])
    return (target_q, world, motions, forces, owner, radius, local, target_twist, tips)


@pytest.mark.parametrize(('seed', 'joints'), [(5, [6]), (6, [1, 3, 4]), (7, [0, 2, 5, 6])])
def test_the_world_entry_gives_what_evaluate_gives_on_pinocchios_placements(seed, joints):
    n = 200
    target_q, world, motions, forces, owner, radius, local, target_twist, tips = \
        _world_case(seed, n, joints)
    # what the simulator did before: pinocchio's placements in the box frame, then evaluate
    target = pin.XYZQUATToSE3(target_q)
    placed = np.array([target.actInv(world[j]).homogeneous for j in joints])
    body_twists = np.array([motions[j].vector for j in joints])
    distances, rows, wrenches = np.zeros(n), np.zeros((n, ROW)), np.zeros((len(joints), 6))
    hits, tip_distance, total = evaluate(placed, body_twists, target_twist, local, radius,
                                         owner.astype(np.int64), tips, SIZE, law_constants(LAW),
                                         distances, rows, wrenches)
    assert hits > 0
    out_distances, out_rows = np.zeros(n), np.zeros((n, ROW))
    target_force = np.full(6, 7.0)
    out_hits, out_tip = evaluate_in_world(
        vector_view(world, 12), vector_view(motions, 6), vector_view(forces, 6), target_force,
        np.array(joints, np.int64), target_q, target_twist,
        pack_spheres(local, radius, owner, tips), np.concatenate([SIZE, law_constants(LAW)]),
        out_distances, out_rows)
    assert (out_hits, out_tip) == (hits, tip_distance)
    assert np.array_equal(out_distances, distances)
    assert np.array_equal(out_rows[:hits], rows[:hits])
    for j in range(len(forces)):  # in place, where aba reads them; the other joints untouched
        expected = wrenches[joints.index(j)] if j in joints else np.ones(6)
        assert np.array_equal(forces[j].vector, expected), j
    assert np.array_equal(target_force, -total)


def test_the_world_entry_zeroes_the_forces_when_nothing_touches():
    target_q, world, motions, forces, owner, radius, local, target_twist, tips = \
        _world_case(8, 50, [2, 3])
    for j in (2, 3):
        world[j] = pin.SE3(world[j].rotation, world[j].translation + np.array([9.0, 0, 0]))
    target_force = np.ones(6)
    hits, tip_distance = evaluate_in_world(
        vector_view(world, 12), vector_view(motions, 6), vector_view(forces, 6), target_force,
        np.array([2, 3], np.int64), target_q, target_twist,
        pack_spheres(local, radius, owner, tips), np.concatenate([SIZE, law_constants(LAW)]),
        np.zeros(50), np.zeros((50, ROW)))
    assert hits == 0 and tip_distance > 4.0
    assert not np.any(forces[2].vector) and not np.any(forces[3].vector)
    assert np.array_equal(forces[1].vector, np.ones(6)) and not np.any(target_force)


def test_a_vector_view_is_pinocchios_memory():
    world = pin.StdVec_SE3()
    world.extend([pin.SE3.Random() for _ in range(4)])
    view = vector_view(world, 12)
    for i, m in enumerate(world):
        assert np.array_equal(view[i, :9].reshape(3, 3, order='F'), m.rotation)
        assert np.array_equal(view[i, 9:], m.translation)
    forces = pin.StdVec_Force()
    forces.extend([pin.Force.Zero() for _ in range(3)])
    vector_view(forces, 6)[1] = np.arange(6.0)
    assert np.array_equal(forces[1].vector, np.arange(6.0))
