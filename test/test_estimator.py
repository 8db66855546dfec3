"""Estimator core: accuracy, consistency, honest uncertainty, constant memory."""

import os
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from streams import record_measurements

from space_id_bringup.closed_loop import estimator_config, run_closed_loop
from space_id_bringup.reports import estimate_report
from space_id_common.measurements import Measurement
from space_id_common.noise import HARSH, NOMINAL
from space_id_common.parameters import theta_of
from space_id_common.robot import START_JOINTS, load_robot_model
from space_id_common.scenario import load_scenario
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.estimator import (
    EstimatorConfig,
    MomentumEstimator,
    is_converged,
    preset_config,
)
from space_id_estimator.passes import TwoPassEstimator
from space_id_estimator.regressor import dual_actions, momentum_regressors
from space_id_experiments.identification import SOURCE_SETS, Fanout
from space_id_sim.sensors import perturb_attitude

WRENCH = (NOMINAL.base_force, NOMINAL.base_torque)
SOURCES = ('base_wrench', 'joint_effort')


def test_regressor_gives_the_target_momentum_about_the_frame_origin():
    inertia = pin.Inertia(800.0, np.array([0.45, 0.52, 0.48]),
                          np.array([[140, 3, -2], [3, 155, 4], [-2, 4, 130.0]]))
    placement = pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.1])), np.array([4.0, 0.5, -0.3]))
    twist = np.array([-0.08, 0.01, 0.02, 0.1, -0.05, 0.08])
    expected = placement.act(inertia * pin.Motion(twist)).vector
    quaternion = pin.Quaternion(placement.rotation).coeffs()  # x y z w
    dual = dual_actions(placement.translation[None], quaternion[None])
    regressor = momentum_regressors(dual, twist[None])[0]
    np.testing.assert_allclose(regressor @ inertia.toDynamicParameters(), expected,
                               rtol=1e-12)


def test_converged_asks_for_the_mass_and_the_principal_inertias_about_the_com():
    """3 % deviations of the inertia about the cube's vertex (the frame origin, 4x the
    inertia about the CoM) are 12 % about the CoM: not converged. Tight ones are."""
    theta = theta_of(1000.0, np.full(3, 0.5), np.eye(3) * 166.7)
    std = np.array([1.0, 0.05, 0.05, 0.05, 20.0, 1.0, 20.0, 1.0, 1.0, 20.0])
    loose = np.diag(std**2)
    old_rule = std[[0, 4, 6, 9]] / np.abs(theta[[0, 4, 6, 9]])
    assert np.all(old_rule < 0.05)  # what the frame-origin check accepted
    assert not is_converged(theta, loose, 0.05)
    assert is_converged(theta, loose / 100.0, 0.05)  # 1.2 % about the CoM
    assert not is_converged(theta, np.full((10, 10), np.inf), 0.05)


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
    """Exact without noise: each row source alone and both fused, with every row and with
    the contact rows only (all fed the same run: the rows an estimator keeps do not change
    the loop, these scenarios release on no accuracy), every estimate physical."""
    scenario = replace(load_scenario(repo_root / f'config/scenarios/{name}.yaml'),
                       noise='none')
    assert scenario.estimator.accuracy is None
    robot = load_robot_model()
    members = {(source, rows): MomentumEstimator(robot, estimator_config(replace(
        scenario, estimator=replace(scenario.estimator, sources=sources, rows=rows))))
        for rows in ('all', 'contact_only') for source, sources in SOURCE_SETS.items()}
    fanout = Fanout(members)
    result = run_closed_loop(scenario, robot, estimator=fanout, progress=False)
    truth = result.truth
    for member, estimator in members.items():
        estimate = estimator.solve()
        errors = estimate_report(estimate, truth)['errors']
        assert errors['mass_rel'] <= 5e-4, member
        assert errors['com_m'] <= 5e-4, member
        assert errors['inertia_rel_fro'] <= 2e-3, member
        assert estimate.physical and estimate.converged, member
        assert fanout.all_physical[member], member


# -------------------------------------------------------------- open-loop noise studies
@pytest.fixture(scope='module')
def clean_stream(repo_root):
    """20 s of noise-free paper-cube measurements with the controller's phase, and truth:
    the stream of a fixed set-up (0.5 ms physics, base held, 1 N preload), so that these
    estimator studies do not move with the simulator's and the controller's defaults (on
    the 1 ms stream the second pass below gains 11 %, not 20 %: inertia RMS 0.234 -> 0.208)."""
    scenario = load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')
    scenario = replace(scenario, noise='none', duration=20.0, physics_dt=0.0005,
                       controller=replace(scenario.controller, follow_base=False,
                                          preload=1.0))
    robot = load_robot_model()

    samples, result = record_measurements(scenario, robot)
    theta = pin.Inertia(result.truth.mass, np.asarray(result.truth.com),
                        np.asarray(result.truth.inertia)).toDynamicParameters()
    return robot, samples, theta, result.truth


def _noisy(samples, preset, seed, wrench=True):
    """The stream with the preset's target and wrench noise added (no feedback through the
    controller: the estimator alone is under test)."""
    rng = np.random.default_rng(seed)
    pose = np.array([preset.target_position] * 3 + [preset.target_attitude] * 3)
    twist = np.array([preset.target_linear_velocity] * 3 + [preset.target_angular_velocity] * 3)
    wrench_sigma = np.array([preset.base_force] * 3 + [preset.base_torque] * 3)
    out = []
    for m, in_contact in samples:
        e = rng.standard_normal(18)
        out.append((replace(
            m, target_position=m.target_position + pose[:3] * e[:3],
            target_orientation=perturb_attitude(m.target_orientation, pose[3:] * e[3:6]),
            target_twist=m.target_twist + twist * e[6:12],
            base_wrench=m.base_wrench + (wrench_sigma * e[12:] if wrench else 0.0),
            target_pose_sigma=pose, target_twist_sigma=twist), in_contact))
    return out


def _estimate(robot, samples, **config):
    estimator = MomentumEstimator(robot, EstimatorConfig(**config))
    for m, in_contact in samples:
        estimator.ingest(m, in_contact)
    return estimator, estimator.solve()


@pytest.mark.slow
def test_reported_uncertainty_is_honest_over_seeds(clean_stream):
    """Truth within the reported 3 sigma for (nearly) every parameter and seed, and the
    errors centred: the covariance neither flatters nor hides a bias."""
    robot, samples, theta, truth = clean_stream
    true = truth.parameters
    z = []
    for seed in range(12):
        _, estimate = _estimate(robot, _noisy(samples, NOMINAL, seed), wrench_sigma=WRENCH)
        assert estimate.physical
        z.append((estimate.parameters - true) / estimate.parameters_std)
    z = np.array(z)
    assert np.mean(np.abs(z) <= 3.0) >= 0.95
    # a bias of one sigma in every run would put the mean of 12 runs 3.5 sigma out
    assert np.all(np.abs(z.mean(axis=0)) < 1.5)
    assert 0.4 < np.sqrt(np.mean(z**2)) < 1.6  # neither overconfident nor needlessly wide


@pytest.mark.slow
def test_noise_in_the_regressor_biases_plain_least_squares_and_compensation_removes_it(
        clean_stream):
    """Harsh relative-navigation noise alone, one row per sample (no block averaging):
    without compensation the mass comes out far too low (errors in variables); with it,
    centred on the truth."""
    robot, samples, theta, _ = clean_stream
    plain, compensated = [], []
    for seed in range(3):
        noisy = _noisy(samples, HARSH, 100 + seed, wrench=False)
        plain.append(_estimate(robot, noisy, block=0.005,
                               bias_compensation=False)[1].theta_linear[0])
        compensated.append(_estimate(robot, noisy, block=0.005)[1].theta_linear[0])
    assert np.mean(plain) / theta[0] - 1 < -0.1
    assert abs(np.mean(compensated) / theta[0] - 1) < 0.03


def test_every_published_estimate_is_a_rigid_body_from_the_first_one(clean_stream):
    robot, samples, _, _ = clean_stream
    estimator = MomentumEstimator(robot, EstimatorConfig(wrench_sigma=(2.5, 2.5)))
    published = 0
    for k, (m, in_contact) in enumerate(_noisy(samples[:1200], HARSH, 7)):
        estimator.ingest(m, in_contact)
        if k % 50 == 0:
            estimate = estimator.solve()
            if estimate is not None:
                published += 1
                assert estimate.physical and is_physical(estimate.theta)
                assert estimate.mass > 0
    assert published >= 10


def test_a_gap_breaks_the_impulse_chain_but_keeps_what_was_learnt(clean_stream):
    robot, samples, theta, _ = clean_stream
    kept = samples[:1000] + samples[1400:]  # a 2 s hole
    estimator, estimate = _estimate(robot, kept)
    assert estimator.gaps == 1
    # no row pairs samples across the hole: with the wrench over the hole missing, a pair
    # would be wrong by the whole impulse of those 2 s
    assert abs(estimate.mass / theta[0] - 1) < 1e-3


# ------------------------------------------------------------------------- memory, speed
def _synthetic(step: int) -> Measurement:
    """A plausible measurement (robot at rest, target drifting) for the memory check."""
    t = 0.005 * step
    return Measurement(
        step=step, stamp=t, joint_position=START_JOINTS, joint_velocity=np.zeros(6),
        joint_effort=np.zeros(6), base_position=np.zeros(3),
        base_orientation=np.array([0, 0, 0, 1.0]), base_twist=np.zeros(6),
        base_wrench=np.zeros(6), target_position=np.array([4.0 - 0.1 * t, 0, 0]),
        target_orientation=np.array([0, 0, np.sin(0.01 * t), np.cos(0.01 * t)]),
        target_twist=np.array([-0.1, 0, 0, 0, 0, 0.02]), target_pose_sigma=np.full(6, 1e-3),
        target_twist_sigma=np.full(6, 1e-3))


def _rss_bytes() -> int:
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


@pytest.mark.slow
def test_ten_minutes_of_samples_take_no_more_memory_than_the_first():
    """Both row sources on: what the estimator holds (its window of blocks, the samples
    waiting for their block) never grows past what it held in the first minute, at every
    phase of its blocks, neither in array bytes nor in the entries of any container (a
    list that gains one entry per block is ten minutes' 1,200 entries more), and neither
    does the process. The window is 10 s: after the first minute the state only repeats."""
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, preset_config('nominal', SOURCES))
    second, minute = 200, 60 * 200
    first_minute = []
    for k in range(minute):
        estimator.ingest(_synthetic(k))
        # every second, and every sample of the last two seconds: every phase of the blocks
        if k % second == second - 1 or k >= minute - 2 * second:
            first_minute.append(estimator.state_size())
    rss_minute = _rss_bytes()
    later = []
    for k in range(minute, 10 * minute):
        estimator.ingest(_synthetic(k))
        if k % (10 * second) == 10 * second - 1:
            later.append(estimator.state_size())
    assert estimator.rows + estimator.pending == 10 * minute  # every sample taken
    assert max(b for b, _ in later) <= max(b for b, _ in first_minute)
    assert max(e for _, e in later) <= max(e for _, e in first_minute)
    assert _rss_bytes() - rss_minute < 2 * 1024 * 1024  # the process did not grow either


@pytest.mark.slow
def test_spin_about_one_axis_is_reported_as_unobservable(repo_root):
    """A cube spinning about its approach axis, pushed through its CoM: the angular momentum
    never leaves that axis, so the inertia about the other axes cannot be identified."""
    base = load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')
    target = replace(base.target, inertia=np.diag([150.0, 170.0, 180.0]),
                     angular_velocity=np.array([0.15, 0.0, 0.0]))
    # the paper's base-wrench rows (the arm's joint-effort rows see the contact force's
    # lever and pin the other axes down to a few per cent)
    scenario = replace(base, target=target, duration=20.0,
                       estimator=replace(base.estimator, sources=('base_wrench',)))
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    estimate = estimator.solve()
    assert not estimate.converged
    relative = estimate.parameters_std / np.maximum(np.abs(estimate.parameters), 1e-9)
    assert np.max(relative[[4, 6, 9]]) > 0.1  # some inertia about the CoM: not pinned down
    assert relative[0] < 0.01  # the mass is: the push along the axis measures it


@pytest.mark.slow
def test_closed_loop_estimate_lies_within_its_reported_band(repo_root):
    """The in-process closed loop under nominal noise (with the controller reacting to the
    noise): two seeds, truth within 3 sigma for the parameters."""
    base = load_scenario(repo_root / 'config/scenarios/target_b.yaml')
    robot = load_robot_model()
    inside = []
    for seed in (3, 4):
        scenario = replace(base, noise='nominal', seed=seed, duration=30.0)
        estimator = MomentumEstimator(robot, estimator_config(scenario))
        result = run_closed_loop(scenario, robot, estimator=estimator, progress=False)
        estimate = estimator.solve()
        z = (estimate.parameters - result.truth.parameters) / estimate.parameters_std
        inside.extend(np.abs(z) <= 3.0)
        assert np.all(result.estimates['physical'])
        assert result.estimate['errors']['mass_rel'] < 0.005
    assert np.mean(inside) >= 0.9


def test_a_second_pass_is_exact_without_noise_and_refuses_a_non_physical_point(clean_stream):
    """The two-pass estimate weighs every row at the first pass's estimate: without noise
    it is the truth, as the first pass is; a point that is no rigid body is refused."""
    robot, samples, theta, _ = clean_stream
    two = TwoPassEstimator(robot, EstimatorConfig())
    for m, in_contact in samples:
        two.ingest(m, in_contact)
    first, second = two.solve(), two.final()
    for estimate in (first, second):
        np.testing.assert_allclose(estimate.theta, theta, rtol=2e-3, atol=2e-3 * theta[0])
    assert second.samples == first.samples == len(samples)
    with pytest.raises(ValueError, match='hold_weights'):
        MomentumEstimator(robot, EstimatorConfig()).hold_weights(-theta)


@pytest.mark.slow
def test_a_second_pass_weighted_at_the_first_beats_early_weights_under_harsh_noise(
        clean_stream):
    """Harsh relative-navigation noise (open loop, 6 seeds): the first seconds of rows are
    weighted live with poor early estimates; weighted again at the first pass's estimate,
    the inertia error over the seeds is clearly smaller."""
    robot, samples, theta, truth = clean_stream
    live, offline = [], []
    for seed in range(6):
        noisy = _noisy(samples, HARSH, 300 + seed)
        two = TwoPassEstimator(robot, EstimatorConfig(wrench_sigma=(HARSH.base_force,
                                                                    HARSH.base_torque)))
        for m, in_contact in noisy:
            two.ingest(m, in_contact)
        for out, estimate in ((live, two.solve()), (offline, two.final())):
            out.append(estimate_report(estimate, truth)['errors']['inertia_rel_fro'])
    rms_live, rms_offline = (float(np.sqrt(np.mean(np.square(x)))) for x in (live, offline))
    print(f'inertia RMS: live {rms_live:.4f}, two passes {rms_offline:.4f}')
    assert rms_offline <= 0.8 * rms_live  # measured: 0.56 live, 0.26 in two passes


@pytest.mark.parametrize(('overrides', 'key'), [
    ({'sources': ('base_wrench', 'gyro')}, 'sources'),
    ({'wrench_sigma': (-0.5, 0.5)}, 'wrench_sigma'),
    ({'effort_sigma': (0.2,) * 5 + (-0.08,)}, 'effort_sigma'),
    ({'state_sigma': (0.0,) * 14 + (float('nan'),)}, 'state_sigma'),
])
def test_a_bad_configuration_is_refused_naming_the_key(overrides, key):
    with pytest.raises(ValueError, match=f'^{key}: '):
        EstimatorConfig(**overrides).check()
