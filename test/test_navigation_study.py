"""The navigation-noise study (experiments/navigation.py): its statistics, and its replay of
a recorded run with the robot's streams noise-free."""

import numpy as np
import pytest

from space_id_common.measurements import Reading
from space_id_experiments import navigation


def test_the_statistics_are_those_of_the_draws():
    truth = np.array([1.0, 2.0])
    estimates = np.array([[1.2, 2.0], [1.4, 2.0], [1.0, 2.0]])  # bias 0.2, spread 0.2
    stds = np.array([[0.1, 1.0], [0.1, 1.0], [0.1, 1.0]])
    stats = navigation.statistics(estimates, stds, truth)
    assert stats['mean_z'] == pytest.approx([2.0, 0.0])
    assert stats['rms_z'] == pytest.approx([np.sqrt((4 + 16 + 0) / 3), 0.0])
    assert stats['spread_over_sigma'] == pytest.approx([2.0, 0.0])


def test_a_perturbed_reading_reports_the_noise_it_carries():
    values = {'target_position': np.zeros(3), 'target_orientation': np.array([0, 0, 0, 1.0]),
              'target_twist': np.zeros(6), 'target_pose_sigma': np.full(6, 9.0),
              'target_twist_sigma': np.full(6, 9.0)}
    reading = Reading('target_odom', 0, values)
    sigma = np.zeros(12)
    sigma[6:9] = 2e-3  # the linear velocity only
    out = navigation.perturbed(reading, sigma, np.ones(12))
    assert out.values['target_twist'] == pytest.approx([2e-3] * 3 + [0.0] * 3)
    assert out.values['target_position'] == pytest.approx(np.zeros(3))
    assert out.values['target_orientation'] == pytest.approx([0.0, 0.0, 0.0, 1.0])
    assert out.values['target_pose_sigma'] == pytest.approx(np.zeros(6))
    assert out.values['target_twist_sigma'] == pytest.approx(sigma[6:])


@pytest.mark.slow
def test_the_replay_is_the_noise_free_run_plus_the_drawn_noise_only():
    """Noise-free replay: the estimate is the truth to the estimator's floors; a channel's
    draws are reproducible from the generator's seed and differ between channels."""
    recorded = navigation.record('target_a', 1, 6.0, 'realistic')
    assert {r.sensor for r, _ in recorded['clean']} == {'joint_states', 'base_odom',
                                                        'base_wrench', 'target_odom'}
    truth = recorded['truth'].parameters
    clean = navigation.replay(recorded, None, np.random.default_rng(0))
    assert abs(clean.parameters[0] - truth[0]) <= 1e-5 * truth[0]  # mass
    assert np.max(np.abs(clean.parameters[1:4] - truth[1:4])) <= 1e-5  # CoM, m
    one = navigation.replay(recorded, 'linear_velocity', np.random.default_rng(3))
    again = navigation.replay(recorded, 'linear_velocity', np.random.default_rng(3))
    other = navigation.replay(recorded, 'position', np.random.default_rng(3))
    assert np.array_equal(one.parameters, again.parameters)
    assert not np.array_equal(one.parameters, other.parameters)
    assert not np.array_equal(one.parameters, clean.parameters)
