"""SensorModel: the true state plus the seeded white noise of a preset.

Checked: preset `none` returns the true state exactly; the same seed gives bit-identical
measurements, another seed different ones; over many draws each noisy channel has its preset's
standard deviation and zero mean, and the attitude noise is an isotropic rotation whose squared
angle averages 3 sigma^2; the published target sigmas are the preset's; `harsh` scales the
measured base wrench by (1 + wrench_scale_bias) before adding its noise.
"""

from dataclasses import fields

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.measurements import Measurement
from space_id_common.noise import HARSH, NOMINAL, NONE, NoisePreset
from space_id_common.robot import load_robot_model
from space_id_sim.sensors import SensorModel

DRAWS = 4000
# every sigma different, so that a channel drawing another's noise is seen; a large scale
# bias, so that noise scaled with the wrench would show in its spread
DISTINCT = NoisePreset(
    'distinct', joint_position=1e-5, joint_velocity=2e-4, base_position=3e-4,
    base_attitude=4e-5, base_linear_velocity=5e-5, base_angular_velocity=6e-5,
    base_force=0.7, base_torque=0.3, target_position=1.5e-3, target_attitude=2.5e-3,
    target_linear_velocity=3.5e-3, target_angular_velocity=4.5e-3, joint_effort=0.11,
    wrist_effort=0.06, wrench_scale_bias=0.5, effort_scale_bias=0.3)
PRESETS = {preset.name: preset for preset in (NOMINAL, HARSH, DISTINCT)}


@pytest.fixture(scope='module')
def state() -> dict:
    """A plain true state: robot at its start pose, moving a little, a rotated target."""
    robot = load_robot_model()
    q = robot.start_configuration()
    q[:3] = [0.3, -0.2, 0.1]
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)).coeffs()
    v = np.linspace(-0.05, 0.06, robot.model.nv)
    rotation = pin.rpy.rpyToMatrix(0.7, 0.4, -1.1)
    q_target = np.concatenate([[4.4, -0.5, -0.65], pin.Quaternion(rotation).coeffs()])
    return {
        'q': q,
        'v': v,
        'arm_torque': np.array([1.0, -2.0, 0.5, 0.25, -0.125, 3.0]),
        'base_wrench': np.array([800.0, -1500.0, 400.0, 250.0, -600.0, 1000.0]),
        'q_target': q_target,
        'v_target': np.array([-0.1, 0.055, -0.055, 0.15, 0.04, 0.04]),
        'arm_q_index': robot.arm_q_index,
        'arm_v_index': robot.arm_v_index,
    }


def _measure(model: SensorModel, state: dict, step: int = 0) -> Measurement:
    return model.measure(step, 0.005 * step, **state)


def _draws(preset: NoisePreset, state: dict, seed: int = 5) -> list[Measurement]:
    model = SensorModel(preset, seed)
    return [_measure(model, state, k) for k in range(DRAWS)]


@pytest.fixture(scope='module')
def draws(state) -> dict[str, list[Measurement]]:
    """DRAWS measurements of the same state under each noisy preset."""
    return {name: _draws(preset, state) for name, preset in PRESETS.items()}


def _stack(measurements: list[Measurement], name: str) -> np.ndarray:
    return np.array([getattr(m, name) for m in measurements])


def _rotation(quaternion_xyzw: np.ndarray) -> np.ndarray:
    return pin.Quaternion(np.asarray(quaternion_xyzw)).matrix()


def _attitude_errors(measurements: list[Measurement], name: str, true_q: np.ndarray):
    """Body-frame rotation vectors log(R_true^T R_measured) of every draw."""
    r_true = _rotation(true_q)
    return np.array([pin.log3(r_true.T @ _rotation(getattr(m, name))) for m in measurements])


def test_preset_none_returns_the_true_state_exactly(state):
    m = _measure(SensorModel(NONE, seed=3), state, step=7)
    q, v = state['q'], state['v']
    assert m.step == 7 and m.stamp == 0.035
    np.testing.assert_array_equal(m.joint_position, q[state['arm_q_index']])
    np.testing.assert_array_equal(m.joint_velocity, v[state['arm_v_index']])
    np.testing.assert_array_equal(m.joint_effort, state['arm_torque'])
    np.testing.assert_array_equal(m.base_position, q[:3])
    np.testing.assert_array_equal(m.base_orientation, q[3:7])
    np.testing.assert_array_equal(m.base_twist, v[:6])
    np.testing.assert_array_equal(m.base_wrench, state['base_wrench'])
    np.testing.assert_array_equal(m.target_position, state['q_target'][:3])
    np.testing.assert_array_equal(m.target_orientation, state['q_target'][3:7])
    np.testing.assert_array_equal(m.target_twist, state['v_target'])
    np.testing.assert_array_equal(m.target_pose_sigma, np.zeros(6))
    np.testing.assert_array_equal(m.target_twist_sigma, np.zeros(6))
    np.testing.assert_array_equal(m.robot_q, q)
    np.testing.assert_array_equal(m.robot_v, v)
    # copies, not views of the state (which the world goes on to replace), made once each
    assert not np.shares_memory(m.base_orientation, q)
    assert not np.shares_memory(m.target_orientation, state['q_target'])
    assert m.robot_q is m.robot_q and m.target_pose is m.target_pose


def test_the_same_seed_gives_bit_identical_measurements_and_another_seed_does_not(state):
    first, second, other = (SensorModel(HARSH, seed) for seed in (42, 42, 43))
    names = [f.name for f in fields(Measurement)]
    noisy = ('joint_position', 'joint_velocity', 'base_position', 'base_orientation',
             'base_twist', 'base_wrench', 'target_position', 'target_orientation',
             'target_twist')
    for step in range(5):
        a, b, c = (_measure(model, state, step) for model in (first, second, other))
        for name in names:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        for name in noisy:
            assert not np.array_equal(getattr(a, name), getattr(c, name)), name


def test_successive_draws_of_one_model_differ(state):
    model = SensorModel(NOMINAL, seed=1)
    a, b = _measure(model, state, 0), _measure(model, state, 0)
    assert not np.array_equal(a.joint_position, b.joint_position)
    assert not np.array_equal(a.target_twist, b.target_twist)


@pytest.mark.parametrize('preset_name', PRESETS)
def test_each_noisy_channel_has_its_preset_standard_deviation(state, draws, preset_name):
    preset, draws = PRESETS[preset_name], draws[preset_name]
    q, v = state['q'], state['v']
    scale = 1.0 + preset.wrench_scale_bias
    effort_scale = 1.0 + preset.effort_scale_bias
    channels = [
        ('joint_position', slice(None), q[state['arm_q_index']], preset.joint_position),
        ('joint_velocity', slice(None), v[state['arm_v_index']], preset.joint_velocity),
        ('base_position', slice(None), q[:3], preset.base_position),
        ('base_twist', slice(0, 3), v[:3], preset.base_linear_velocity),
        ('base_twist', slice(3, 6), v[3:6], preset.base_angular_velocity),
        ('base_wrench', slice(0, 3), scale * state['base_wrench'][:3], preset.base_force),
        ('base_wrench', slice(3, 6), scale * state['base_wrench'][3:], preset.base_torque),
        ('target_position', slice(None), state['q_target'][:3], preset.target_position),
        ('target_twist', slice(0, 3), state['v_target'][:3], preset.target_linear_velocity),
        ('target_twist', slice(3, 6), state['v_target'][3:], preset.target_angular_velocity),
        ('joint_effort', slice(0, 3), effort_scale * state['arm_torque'][:3],
         preset.joint_effort),
        ('joint_effort', slice(3, 6), effort_scale * state['arm_torque'][3:],
         preset.wrist_effort),
    ]
    for name, part, truth, sigma in channels:
        error = _stack(draws, name)[:, part] - truth
        assert sigma > 0.0
        # per component: its own standard deviation (the components are independent)
        np.testing.assert_allclose(error.std(axis=0, ddof=1), sigma, rtol=0.06, err_msg=name)
        np.testing.assert_allclose(error.std(ddof=1), sigma, rtol=0.03, err_msg=name)
        np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=5 * sigma / np.sqrt(DRAWS),
                                   err_msg=name)
        correlation = np.corrcoef(error.T)
        off = correlation[~np.eye(len(correlation), dtype=bool)]
        assert np.abs(off).max() < 0.08, name


@pytest.mark.parametrize('preset_name', PRESETS)
@pytest.mark.parametrize(('field', 'key', 'sigma_name'), [
    ('base_orientation', 'q', 'base_attitude'),
    ('target_orientation', 'q_target', 'target_attitude'),
])
def test_attitude_noise_is_a_small_rotation_of_the_preset_size(
        state, draws, preset_name, field, key, sigma_name):
    preset, draws = PRESETS[preset_name], draws[preset_name]
    sigma = getattr(preset, sigma_name)
    quaternions = _stack(draws, field)
    np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-12)
    true_q = state[key][3:7]
    errors = _attitude_errors(draws, field, true_q)
    angle_squared = np.einsum('ij,ij->i', errors, errors)
    # an isotropic rotation vector with per-axis sigma s: E[angle^2] = 3 s^2
    assert angle_squared.mean() == pytest.approx(3.0 * sigma**2, rel=0.05)
    np.testing.assert_allclose(errors.std(axis=0, ddof=1), sigma, rtol=0.06)
    np.testing.assert_allclose(errors.mean(axis=0), 0.0, atol=5 * sigma / np.sqrt(DRAWS))
    # isotropic: the three components are uncorrelated
    assert np.abs(np.corrcoef(errors.T)[~np.eye(3, dtype=bool)]).max() < 0.08


def test_the_published_target_sigmas_are_the_presets(state):
    for preset in (NONE, NOMINAL, HARSH, DISTINCT):
        model = SensorModel(preset, seed=0)
        expected_pose = [preset.target_position] * 3 + [preset.target_attitude] * 3
        expected_twist = ([preset.target_linear_velocity] * 3
                          + [preset.target_angular_velocity] * 3)
        np.testing.assert_array_equal(model.target_pose_sigma, expected_pose)
        np.testing.assert_array_equal(model.target_twist_sigma, expected_twist)
        m = _measure(model, state)
        np.testing.assert_array_equal(m.target_pose_sigma, expected_pose)
        np.testing.assert_array_equal(m.target_twist_sigma, expected_twist)


def test_harsh_scales_the_base_wrench_before_adding_its_noise(state, draws):
    nominal, harsh = draws['nominal'], draws['harsh']
    assert HARSH.wrench_scale_bias == pytest.approx(0.01)
    true = state['base_wrench']
    sigma = np.array([HARSH.base_force] * 3 + [HARSH.base_torque] * 3)
    mean = _stack(harsh, 'base_wrench').mean(axis=0)
    standard_error = sigma / np.sqrt(DRAWS)
    np.testing.assert_allclose((mean - 1.01 * true) / standard_error, 0.0, atol=4.0)
    # the bias is far outside the noise of the mean: the check can tell it from no bias
    assert np.all(np.abs(0.01 * true) > 20 * standard_error)
    # the noise is added after the scaling: its spread does not grow with the wrench
    np.testing.assert_allclose((_stack(harsh, 'base_wrench') - 1.01 * true).std(axis=0),
                               sigma, rtol=0.06)
    # nominal has no scale bias
    nominal_sigma = np.array([NOMINAL.base_force] * 3 + [NOMINAL.base_torque] * 3)
    nominal_mean = _stack(nominal, 'base_wrench').mean(axis=0)
    np.testing.assert_allclose((nominal_mean - true) / (nominal_sigma / np.sqrt(DRAWS)), 0.0,
                               atol=4.0)


def test_the_wrench_noise_is_added_after_the_scale_bias(state, draws):
    # a 50 % scale bias: scaling the noise too would make its spread 1.5 sigma
    true = state['base_wrench']
    measured = _stack(draws['distinct'], 'base_wrench')
    sigma = np.array([DISTINCT.base_force] * 3 + [DISTINCT.base_torque] * 3)
    np.testing.assert_allclose((measured - 1.5 * true).std(axis=0, ddof=1), sigma, rtol=0.06)
    standard_error = sigma / np.sqrt(DRAWS)
    np.testing.assert_allclose((measured.mean(axis=0) - 1.5 * true) / standard_error, 0.0,
                               atol=4.0)


def test_a_scale_bias_alone_scales_the_wrench_exactly(state):
    preset = NoisePreset('biased', wrench_scale_bias=-0.02)
    m = _measure(SensorModel(preset, seed=9), state)
    np.testing.assert_allclose(m.base_wrench, 0.98 * state['base_wrench'], rtol=1e-15)
    np.testing.assert_array_equal(m.target_position, state['q_target'][:3])
