"""The motion model (space_id_estimator/motion.py): the target's motion fitted to the
navigation's poses jointly with its inertia, checked on pose-only streams of the
in-process loop."""


import numpy as np
import pinocchio as pin
import pytest
from streams import record_readings

from space_id_bringup.closed_loop import ESTIMATE_PERIOD
from space_id_common.measurements import TargetTruth
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario, with_overrides
from space_id_common.timebase import to_ns
from space_id_estimator import motion
from space_id_estimator.consistency import log_cholesky_of, theta_from_log_cholesky
from space_id_estimator.estimator import error_bounds, preset_config
from space_id_estimator.motion import RESTART_CHI2, MotionBound, MotionEstimator
from space_id_estimator.session import EstimationSession, config_from, estimator_config, with_model
from space_id_experiments.envelope import generate_scenarios

pytestmark = pytest.mark.slow
DURATION = 16.0


def _stream(repo_root, noise: str, seed: int = 1):
    scenario = load_scenario(repo_root / 'config/scenarios/target_a.yaml')
    scenario = with_overrides(scenario, noise=noise, seed=seed, duration=DURATION,
                              sensors='pose_only')
    robot = load_robot_model()
    readings, _ = record_readings(scenario, robot)
    return robot, readings, TargetTruth.of(scenario.target)


@pytest.fixture(scope='module')
def clean(repo_root):
    return _stream(repo_root, 'none')


@pytest.fixture(scope='module')
def noisy(repo_root):
    return _stream(repo_root, 'nominal')


def _config(noise: str, **overrides):
    return preset_config(noise, ('base_wrench', 'joint_effort'), navigation='target_pose',
                         model='motion', **overrides)


def _feed(estimator, readings, solve_every: float | None = 1.0, until: float = np.inf):
    """The readings up to `until` s, solving every `solve_every` s of navigation."""
    due = None
    for reading, in_contact in readings:
        if reading.stamp > until:
            break
        estimator.ingest_reading(reading, in_contact)
        if solve_every and reading.sensor == 'target_pose':
            due = reading.stamp + solve_every if due is None else due
            if reading.stamp >= due:
                due += solve_every
                estimator.solve()
                estimator.commit()
    return estimator


def _errors(estimate, truth) -> np.ndarray:
    values, true = estimate.parameters, truth.parameters
    weights = np.array([1.0, 2.0, 1.0, 2.0, 2.0, 1.0])
    inertia = np.sqrt(np.sum(weights * (values[4:] - true[4:]) ** 2)
                      / np.sum(weights * true[4:] ** 2))
    return np.array([abs(values[0] - true[0]) / true[0],
                     np.linalg.norm(values[1:4] - true[1:4]), inertia])


def test_log_cholesky_of_inverts_pinocchios_map():
    rng = np.random.default_rng(4)
    for _ in range(20):
        phi = rng.normal(0.0, 0.7, 10)
        np.testing.assert_allclose(log_cholesky_of(theta_from_log_cholesky(phi)), phi,
                                   atol=1e-9)


def test_pose_only_navigation_takes_the_motion_model():
    with pytest.raises(ValueError, match='model: navigation target_pose'):
        preset_config('nominal', navigation='target_pose', model='momentum')
    with pytest.raises(ValueError, match='navigation: must be one of'):
        preset_config('nominal', navigation='target_twist')
    assert config_from({'navigation': 'target_pose'}).model == 'motion'  # auto
    assert config_from({}).model == 'momentum'


def test_the_jacobian_is_the_residuals_first_order_change(noisy):
    robot, readings, truth = noisy
    estimator = _feed(MotionEstimator(robot, _config('nominal')), readings, None, until=6.0)
    estimator._flush()
    problem = estimator.problem()
    z = problem.start(truth.theta)
    problem.set_motion_weights(truth.theta)
    jacobian = problem.jacobian(z)
    base = problem.residual(z)
    rng = np.random.default_rng(1)
    for part in (slice(0, 10), slice(10, None)):
        step = np.zeros_like(z)
        step[part] = rng.normal(size=step[part].size) * 1e-6 * np.maximum(np.abs(z[part]), 1)
        change = problem.residual(z + step) - base
        assert np.max(np.abs(jacobian @ step - change)) < 1e-3 * np.max(np.abs(change))


def test_noise_free_poses_give_the_inertia_to_the_integrations_own_error(clean):
    robot, readings, truth = clean
    estimate = _feed(MotionEstimator(robot, _config('none')), readings).final_fit()
    assert estimate.physical
    errors = _errors(estimate, truth)
    assert errors[0] < 1e-4 and errors[1] < 1e-4 and errors[2] < 2e-3, errors


def test_the_window_keeps_the_whole_runs_information(noisy):
    """Samples marginalised out of a 4 s window leave a prior that carries what they told:
    the live estimate's covariance matches the fit of the whole run's, the estimates agree
    within a standard deviation (the prior is linearised where the fit was when each
    sample left the window)."""
    robot, readings, truth = noisy
    windowed = _feed(MotionEstimator(robot, _config('nominal', window=4.0)), readings)
    assert windowed.marginalised > 0
    whole = _feed(MotionEstimator(robot, _config('nominal', window=1e3)), readings)
    assert whole.marginalised == 0
    a, b = windowed.final_fit(), whole.final_fit()
    sd_a = np.array([error_bounds(a.theta, a.information_covariance)[k]
                     for k in ('mass_rel', 'com_m', 'inertia_rel_fro')])
    sd_b = np.array([error_bounds(b.theta, b.information_covariance)[k]
                     for k in ('mass_rel', 'com_m', 'inertia_rel_fro')])
    np.testing.assert_allclose(sd_a, sd_b, rtol=0.25)
    difference = np.abs(a.parameters - b.parameters)
    assert np.all(difference <= b.parameters_std), (difference, b.parameters_std)


def test_a_slowly_spinning_target_is_found_from_a_cold_start():
    """A generated target spinning at 0.004 rad/s, fitted once over 20 s: the rough start's
    inertia is too large, and the fit from it alone runs off towards an infinite inertia
    (chi2/dof 4.7, CoM 1.8 m off); the cold start's smaller candidates reach the optimum
    (measured: mass 0.05 %, CoM 14 mm, inertia 1.8 % off; bounds 0.16 %, 10 mm, 6 %)."""
    scenario = generate_scenarios(12, 1, 20.0)[11]
    assert np.linalg.norm(scenario.target.angular_velocity) < 0.005
    robot = load_robot_model()
    readings, _ = record_readings(scenario, robot)
    config = with_model(estimator_config(scenario), 'motion')
    estimate = _feed(MotionEstimator(robot, config), readings, solve_every=None).final_fit()
    assert estimate.chi2_dof < RESTART_CHI2
    errors = _errors(estimate, TargetTruth.of(scenario.target))
    assert errors[0] < 5e-3 and errors[1] < 0.03 and errors[2] < 0.18, errors


def test_a_wrong_basin_of_the_first_fit_is_left_when_the_samples_double(repo_root,
                                                                         monkeypatch):
    """Target C, `harsh`, seed 15: the first fit (2.5 s of poses) ends in a wrong basin at
    chi2/dof 1.6, a good fit by RESTART_CHI2, and every fit warm-started from it stays there
    (measured over the 60 s run: inertia 58 % off); the cold start tried when the samples
    have doubled finds the right one."""
    scenario = with_overrides(load_scenario(repo_root / 'config/scenarios/target_c.yaml'),
                              noise='harsh', seed=15, duration=7.5)
    robot = load_robot_model()
    readings, _ = record_readings(scenario, robot)
    truth = TargetTruth.of(scenario.target)

    def live(growth: float):
        monkeypatch.setattr(motion, 'CHECK_GROWTH', growth)
        config = with_model(estimator_config(scenario), 'motion')
        session = EstimationSession(MotionEstimator(robot, config), to_ns(ESTIMATE_PERIOD))
        reports = [x for r, c in readings for x in session.add(r, c) if x.estimate]
        return reports[0].estimate, reports[-1].estimate

    growth = motion.CHECK_GROWTH
    first, stuck = live(np.inf)
    assert 1.3 < first.chi2_dof < RESTART_CHI2 and 1.3 < stuck.chi2_dof < RESTART_CHI2
    _, found = live(growth)
    assert found.chi2_dof < 1.1
    wrong, right = _errors(stuck, truth)[2], _errors(found, truth)[2]
    assert wrong > 0.35 and right < 0.15, (wrong, right)


def test_the_motion_weights_hold_the_least_moment_to_a_share_of_the_largest(noisy):
    """A body on the edge of the rigid bodies (least moment near zero) would leave the
    rotation free; its weights are those of a body whose least moment is the largest over
    MOMENT_SPREAD."""
    robot, readings, truth = noisy
    estimator = _feed(MotionEstimator(robot, _config('nominal')), readings, None, until=4.0)
    problem = estimator.problem()

    def weights(moments):
        body = pin.Inertia(truth.theta[0], truth.theta[1:4] / truth.theta[0],
                           np.diag(moments))
        problem.set_motion_weights(body.toDynamicParameters())
        return problem.motion_weight.copy()

    flat = weights([200.0, 100.0, 1e-6])
    edge = weights([200.0, 100.0, 200.0 / motion.MOMENT_SPREAD])
    np.testing.assert_allclose(flat, edge)
    assert np.all(weights([200.0, 100.0, 100.0])[:, 3:] > edge[:, 3:])


def test_a_nominal_estimate_is_calibrated_and_near_its_bound(noisy):
    robot, readings, truth = noisy
    config = _config('nominal')
    estimator = _feed(MotionEstimator(robot, config), readings)
    estimate = estimator.final_fit()
    z = (estimate.parameters - truth.parameters) / estimate.parameters_std
    assert np.all(np.abs(z) < 4.0), z
    bound = MotionBound(robot, config, truth.theta)
    for reading, in_contact in readings:  # (the noisy stream stands in for the clean one)
        bound.ingest_reading(reading, in_contact)
    floor = bound.bounds()
    own = error_bounds(estimate.theta, estimate.information_covariance)
    for key in ('mass_rel', 'com_m', 'inertia_rel_fro'):
        assert 0.5 < own[key] / floor[key] < 2.0, (key, own[key], floor[key])


def test_a_snapshot_resumes_the_fit_bit_for_bit(noisy, tmp_path):
    robot, readings, _ = noisy
    config = _config('nominal', window=4.0)
    half = [r for r in readings if r[0].stamp <= 8.0]
    rest = [r for r in readings if r[0].stamp > 8.0]
    straight = _feed(MotionEstimator(robot, config), readings)
    first = _feed(MotionEstimator(robot, config), half)
    first.save(tmp_path / 'state.pkl')
    resumed = MotionEstimator.load(tmp_path / 'state.pkl', robot)
    # the solve schedule continues where it stopped: every second of navigation
    due = np.floor(half[-1][0].stamp) + 1.0
    for reading, in_contact in rest:
        resumed.ingest_reading(reading, in_contact)
        if reading.sensor == 'target_pose' and reading.stamp >= due:
            due += 1.0
            resumed.solve()
            resumed.commit()
    np.testing.assert_array_equal(resumed.solve().theta, straight.solve().theta)


def test_the_session_solves_at_the_poses(noisy):
    robot, readings, _ = noisy
    early = _feed(MotionEstimator(robot, _config('nominal')), readings, None, until=1.5)
    assert early.solve() is None  # fewer than MIN_SAMPLES poses over MIN_SPAN s
    session = EstimationSession(MotionEstimator(robot, _config('nominal')), int(1e9))
    reports = []
    for reading, in_contact in readings:
        reports += session.add(reading, in_contact)
    reports += session.flush()
    final = session.final()
    assert session.sensors[-1] == 'target_pose' and 'target_odom' not in session.sensors
    stamps = {r.stamp_ns for r, _ in readings if r.sensor == 'target_pose'}
    assert reports and all(r.stamp_ns in stamps for r in reports)
    assert all(r.estimate is None or r.estimate.physical for r in reports)
    assert final is not None and final.estimate.physical


def _odometry_stream(repo_root, noise: str, duration: float, seed: int = 3):
    """Target A with every sensor at every control step: odometry (a twist) at 200 Hz."""
    scenario = with_overrides(load_scenario(repo_root / 'config/scenarios/target_a.yaml'),
                              noise=noise, seed=seed, duration=duration)
    robot = load_robot_model()
    readings, _ = record_readings(scenario, robot)
    return robot, readings, TargetTruth.of(scenario.target)


def _odometry_config(noise: str, sources=('base_wrench', 'joint_effort')):
    return preset_config(noise, sources, navigation='target_odom', model='motion')


def test_a_fast_odometry_is_merged_to_a_sample_per_pose_step_and_stays_exact(repo_root):
    """200 Hz odometry gives one state per 50 ms cell (E14), the cell's poses moved to its
    middle sample by their twists: on a noise-free stream the inertia is still exact to
    the integration's own error."""
    robot, readings, truth = _odometry_stream(repo_root, 'none', 6.0)
    estimator = _feed(MotionEstimator(robot, _odometry_config('none')), readings, None)
    estimate = estimator.final_fit()
    problem = estimator.problem()
    navigation = sum(r.sensor == 'target_odom' for r, _ in readings)
    assert navigation > 1000 and abs(problem.n - navigation / 10) <= 2
    errors = _errors(estimate, truth)
    assert errors[0] < 1e-4 and errors[1] < 1e-4 and errors[2] < 2e-3, errors
    assert estimate.chi2_dof < 2.0


def test_the_robot_states_noise_is_an_unknown_of_each_sample(repo_root):
    """The robot-state noise in a source's momentum enters the twist and both intervals of
    a sample; taken as white noise beside them it biased the inertia (errors in the
    variables: the base wrench's rows carry the whole robot's momentum, z of 13 on a 60 s
    run). As an unknown of the sample it leaves the estimate calibrated."""
    robot, readings, truth = _odometry_stream(repo_root, 'nominal', 20.0)
    estimate = _feed(MotionEstimator(robot, _odometry_config('nominal', ('base_wrench',))),
                     readings, None).final_fit()
    z = (estimate.parameters - truth.parameters) / estimate.parameters_std
    assert np.all(np.abs(z) < 3.0), z
    assert 0.7 < estimate.chi2_dof < 1.3
