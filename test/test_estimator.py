"""Estimator core (issue 4, in progress): accuracy without noise, consistency, memory."""

import tracemalloc
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from space_id_bringup.closed_loop import run_closed_loop
from space_id_common.measurements import Measurement
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.estimator import EstimatorConfig, MomentumEstimator
from space_id_estimator.regressor import momentum_regressor


def test_regressor_gives_the_target_momentum_about_the_frame_origin():
    inertia = pin.Inertia(800.0, np.array([0.45, 0.52, 0.48]),
                          np.array([[140, 3, -2], [3, 155, 4], [-2, 4, 130.0]]))
    placement = pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.1])), np.array([4.0, 0.5, -0.3]))
    twist = np.array([-0.08, 0.01, 0.02, 0.1, -0.05, 0.08])
    expected = placement.act(inertia * pin.Motion(twist)).vector
    np.testing.assert_allclose(momentum_regressor(placement, twist)
                               @ inertia.toDynamicParameters(), expected, rtol=1e-12)


def test_projection_returns_a_physical_body_and_keeps_physical_ones():
    theta = pin.Inertia(1000.0, np.full(3, 0.5), np.eye(3) * 166.7).toDynamicParameters()
    same, _ = project(theta, np.eye(10))
    np.testing.assert_allclose(same, theta, atol=1e-6)
    broken = theta.copy()
    broken[4] = -50.0  # I_xx < 0 about the frame origin: no rigid body
    assert not is_physical(broken)
    fixed, _ = project(broken, np.eye(10))
    assert is_physical(fixed)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['paper_cube', 'target_b', 'target_c'])
def test_noise_free_estimate_meets_the_bounds(repo_root, name):
    scenario = replace(load_scenario(repo_root / f'config/scenarios/{name}.yaml'),
                       noise='none')
    robot = load_robot_model()
    result = run_closed_loop(scenario, robot, estimator=MomentumEstimator(robot),
                             progress=False)
    errors, estimate = result.estimate['errors'], result.estimate['estimate']
    assert errors['mass_rel'] <= 5e-4
    assert errors['com_m'] <= 5e-4
    assert errors['inertia_rel_fro'] <= 2e-3
    assert estimate['physical']


def _synthetic(step: int) -> Measurement:
    """A plausible measurement (robot at rest, target drifting) for the memory check."""
    t = 0.005 * step
    return Measurement(
        step=step, stamp=t, joint_position=np.zeros(6), joint_velocity=np.zeros(6),
        joint_effort=np.zeros(6), base_position=np.zeros(3),
        base_orientation=np.array([0, 0, 0, 1.0]), base_twist=np.zeros(6),
        base_wrench=np.zeros(6), target_position=np.array([4.0 - 0.1 * t, 0, 0]),
        target_orientation=np.array([0, 0, np.sin(0.01 * t), np.cos(0.01 * t)]),
        target_twist=np.array([-0.1, 0, 0, 0, 0, 0.02]), target_pose_sigma=np.full(6, 1e-3),
        target_twist_sigma=np.full(6, 1e-3))


def test_memory_does_not_grow_with_run_length():
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, EstimatorConfig())
    minute = 60 * 200
    for k in range(minute):
        estimator.ingest(_synthetic(k))
    tracemalloc.start()
    first, _ = tracemalloc.get_traced_memory()
    for k in range(minute, 3 * minute):  # two more minutes: any growth per sample shows
        estimator.ingest(_synthetic(k))
    last, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert last - first < 64 * 1024
    assert estimator.rows == 3 * minute


@pytest.mark.slow
def test_spin_about_one_axis_is_reported_as_unobservable(repo_root):
    """A cube spinning about its approach axis, pushed through its CoM: the angular momentum
    never leaves that axis, so the inertia about the other axes cannot be identified."""
    base = load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')
    target = replace(base.target, inertia=np.diag([150.0, 170.0, 180.0]),
                     angular_velocity=np.array([0.15, 0.0, 0.0]))
    scenario = replace(base, target=target, duration=20.0)
    robot = load_robot_model()
    estimator = MomentumEstimator(robot)
    run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    estimate = estimator.solve()
    assert not estimate.converged
    relative = estimate.std / np.maximum(np.abs(estimate.theta), 1e-9)
    assert relative[9] > 0.1  # I_zz about the frame origin: not pinned down
    assert relative[0] < 0.01  # the mass is: the push along the axis measures it
