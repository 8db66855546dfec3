"""The simulator's contact wrenches against an independent, vectorised computation.

The world evaluates contact sphere by sphere in plain floats, relative to the target, about
its origin. Here the same contact is computed another way: every selected sphere in world
coordinates, the vectorised geometry and law, each point's velocity from the world twists of
its body and of the target, each force's wrench about the body's joint. Checked on a state
where spheres of several arm bodies touch (some with their centres inside the box), and on
the usual fingertip press; and the two sides' wrenches are equal and opposite.
"""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.geometry import sphere_box_proximity
from space_id_common.placement import gap_position
from space_id_common.scenario import load_scenario
from space_id_common.target import configuration
from space_id_sim.simulator import Simulator


def _reference(world) -> tuple[dict[int, np.ndarray], np.ndarray, int]:
    """Wrench on each robot joint (joint frame) and on the target (its frame), vectorised,
    and the number of spheres in contact."""
    model, data = world.model, world.data
    pin.forwardKinematics(model, data, world.q, world.v)
    target = world.target_placement()
    spheres = world.robot.spheres
    order = world._order
    joints = spheres.joint[order]
    world_centers = np.array([data.oMi[int(j)].act(c) for j, c
                              in zip(joints, spheres.center[order], strict=True)])
    local = (world_centers - target.translation) @ target.rotation
    prox = sphere_box_proximity(local, spheres.radius[order], world.size)
    hit = prox.distance < 0.0
    target_twist = target.act(pin.Motion(world.v_target))  # world axes, about the origin
    points = prox.point[hit] @ target.rotation.T + target.translation
    velocity = np.empty((hit.sum(), 3))
    for n, (j, p) in enumerate(zip(joints[hit], points, strict=True)):
        body = data.oMi[int(j)].act(data.v[int(j)])
        relative = body - target_twist
        velocity[n] = relative.linear + np.cross(relative.angular, p)
    force = world.law.forces(-prox.distance[hit], velocity @ target.rotation,
                             prox.normal[hit]) @ target.rotation.T  # world axes
    on_joint = {}
    for j in np.unique(joints[hit]):
        mine = joints[hit] == j
        about_origin = pin.Force(force[mine].sum(0), np.cross(points[mine], force[mine]).sum(0))
        on_joint[int(j)] = data.oMi[int(j)].actInv(about_origin).vector
    about_origin = pin.Force(-force.sum(0), -np.cross(points, force).sum(0))
    return on_joint, target.actInv(about_origin).vector, int(hit.sum())


def _world(repo_root, pressed: bool):
    """The paper cube's world with the robot and target moving at random: the face pressed
    0.5 mm into the four fingertips, or the box's corner pushed into the wrist, where
    spheres of several bodies touch it (the gripper's centres inside it)."""
    scenario = replace(load_scenario(repo_root / 'config/scenarios/paper_cube.yaml'),
                       noise='none')
    world = Simulator(scenario).world
    rng = np.random.default_rng(3)
    world.v = rng.normal(scale=0.05, size=world.model.nv)
    if pressed:
        spec = replace(scenario.target, gap=-5e-4)
        position = gap_position(world.robot, world.q, spec)
        world.q_target = configuration(position, spec.orientation)
    else:
        pin.forwardKinematics(world.model, world.data, world.q)
        between = 0.5 * (world.data.oMi[5].translation + world.data.oMi[6].translation)
        world.q_target = np.concatenate([between - 0.03, [0.0, 0.0, 0.0, 1.0]])
    world.v_target = rng.normal(scale=0.05, size=6)
    return world


@pytest.mark.parametrize('pressed', [True, False], ids=['fingertips', 'several_bodies'])
def test_the_contact_wrenches_are_the_vectorised_computation(repo_root, pressed):
    world = _world(repo_root, pressed)
    sample = world.evaluate_contact()
    on_joint, on_target, hits = _reference(world)
    assert sample.active == hits
    if pressed:
        assert hits == 4 and len(on_joint) == 1
    else:
        assert len(on_joint) >= 3, 'spheres of several bodies touch'
    for joint, wrench in on_joint.items():
        scale = np.abs(wrench).max()
        np.testing.assert_allclose(world._fext[joint].vector, wrench, rtol=0,
                                   atol=1e-9 * scale)
    untouched = set(range(world.model.njoints)) - set(on_joint)
    assert all(not np.any(world._fext[j].vector) for j in untouched)
    np.testing.assert_allclose(world._fext_target[1].vector, on_target, rtol=0,
                               atol=1e-9 * np.abs(on_target).max())
    # equal and opposite: the robot's total wrench about the world origin
    total = sum((world.data.oMi[j].act(world._fext[j]) for j in on_joint), pin.Force.Zero())
    target = world.target_placement().act(world._fext_target[1])
    np.testing.assert_allclose(total.vector, -target.vector, rtol=0,
                               atol=1e-9 * np.abs(target.vector).max())
