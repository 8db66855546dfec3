"""Paper Sec. 3.1 findings on the two-ball experiment (pure Python, no ROS).

The findings: any spring stiffness makes the balls separate; zero stiffness keeps them in
contact for every damping, and more damping kills the relative speed sooner.
"""

import json
import pathlib

import numpy as np
import pytest

from space_id_experiments.two_ball import (
    DAMPING_SWEEP,
    SPRING_SWEEP,
    default_cases,
    format_table,
    hunt_crossley_force,
    run_two_ball,
    simulate_case,
)

# 15 s is enough: the last spring case (k = 100) loses contact at ~9.6 s and the
# zero-spring relative speed dies out within ~2 s (c = 50); the full 60 s only adds tail.
TEST_DURATION = 15.0
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def experiment(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, pathlib.Path]:
    """Run every case once (with plots) and share the result between the tests."""
    out_dir = tmp_path_factory.mktemp('two_ball')
    return run_two_ball(out_dir, TEST_DURATION, progress=False), out_dir


def _case(result: dict, spring: float, damping: float) -> dict:
    matches = [m for m in result['cases'] if m['spring'] == spring and m['damping'] == damping]
    assert len(matches) == 1, (spring, damping)
    return matches[0]


def test_cases_cover_paper_sweeps(experiment: tuple[dict, pathlib.Path]) -> None:
    result, _ = experiment
    pairs = [(m['spring'], m['damping']) for m in result['cases']]
    assert len(pairs) == len(set(pairs)) == 7
    for k in SPRING_SWEEP:
        assert (k, 100.0) in pairs
    for c in DAMPING_SWEEP:
        assert (0.0, c) in pairs
    assert [(c.spring, c.damping) for c in default_cases()] == pairs
    json.dumps(result)  # JSON-ready, as the CLI prints it


def test_every_case_has_contact(experiment: tuple[dict, pathlib.Path]) -> None:
    result, _ = experiment
    for m in result['cases']:
        assert m['impacts'] >= 1, m
        assert m['first_contact_time'] == pytest.approx(0.05 / 0.1, abs=1e-6)


@pytest.mark.parametrize('spring', [k for k in SPRING_SWEEP if k > 0.0])
def test_any_spring_separates(experiment: tuple[dict, pathlib.Path], spring: float) -> None:
    m = _case(experiment[0], spring, 100.0)
    assert m['separated'] is True, m
    assert m['final_distance'] > 1e-3
    # The target leaves backwards (negative = away from the robot ball) at a sizeable speed.
    assert m['final_speed_target'] < -0.01
    assert m['relative_speed_settle_time'] is None


@pytest.mark.parametrize('damping', DAMPING_SWEEP)
def test_zero_spring_keeps_contact(
    experiment: tuple[dict, pathlib.Path], damping: float
) -> None:
    m = _case(experiment[0], 0.0, damping)
    assert m['separated'] is False, m
    assert m['in_contact_at_end'] is True
    assert m['final_contact_force'] > 0.0
    assert m['relative_speed_settle_time'] is not None
    # Once the relative speed has died out the distance never opens again.
    assert m['max_distance_after_settle'] <= 0.0
    # The pair still moves together, forward, being braked by the damper.
    assert m['final_speed_robot'] == pytest.approx(m['final_speed_target'], abs=1e-3)
    assert m['final_speed_target'] >= 0.0


def test_more_damping_settles_sooner(experiment: tuple[dict, pathlib.Path]) -> None:
    result, _ = experiment
    settle = [_case(result, 0.0, c)['relative_speed_settle_time'] for c in DAMPING_SWEEP]
    assert all(s is not None for s in settle), settle
    assert bool(np.all(np.diff(settle) < 0.0)), settle


def test_plots_are_png(experiment: tuple[dict, pathlib.Path]) -> None:
    result, out_dir = experiment
    plots = [pathlib.Path(p) for p in result['plots']]
    assert len(plots) == len(result['cases']) + 1  # one per case plus the summary
    assert len(set(plots)) == len(plots)
    for path in plots:
        assert path.parent == out_dir
        assert path.read_bytes()[:8] == PNG_MAGIC, path


def test_format_table_lists_every_case(experiment: tuple[dict, pathlib.Path]) -> None:
    result, _ = experiment
    table = format_table(result)
    assert 'separated' in table
    rows = [line for line in table.splitlines() if line.split() and line.split()[0][0].isdigit()]
    assert len(rows) == len(result['cases'])


def test_no_out_dir_writes_no_plots() -> None:
    from space_id_experiments.two_ball import TwoBallCase

    result = run_two_ball(None, 1.0, cases=[TwoBallCase(0.0, 100.0)], progress=False)
    assert result['plots'] == []
    assert result['cases'][0]['impacts'] >= 1


def test_zero_spring_long_run_never_separates() -> None:
    """Over the full default run the stiffest-damped pair stops; any recoil is sub-micron."""
    r = simulate_case(0.0, 500.0)
    m = r.metrics()
    assert m['separated'] is False
    assert m['final_distance'] < 1e-5
    assert abs(m['final_speed_target']) < 1e-6


def test_series_shapes_and_momentum() -> None:
    """Time series are consistent; with k = 0 total momentum falls by exactly c * x1."""
    r = simulate_case(0.0, 100.0, duration=3.0)
    assert r.t.shape == r.distance.shape == r.v1.shape == r.v2.shape
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(3.0)
    assert r.v2[0] == pytest.approx(0.1) and r.v1[0] == 0.0
    x1 = np.concatenate([[0.0], np.cumsum(0.5 * (r.v1[1:] + r.v1[:-1]) * np.diff(r.t))])
    momentum = 10.0 * r.v1 + 1000.0 * r.v2
    np.testing.assert_allclose(momentum, 100.0 - 100.0 * x1, atol=1e-4)


def test_hunt_crossley_force() -> None:
    assert hunt_crossley_force(0.0, 1.0) == 0.0
    assert hunt_crossley_force(-1e-3, 1.0) == 0.0
    assert isinstance(hunt_crossley_force(1e-3, 0.0), float)
    assert hunt_crossley_force(1e-3, 0.0) == pytest.approx(1e6 * 1e-3**1.5)
    assert hunt_crossley_force(1e-3, 0.1, 1e6, 100.0, 1.5) == pytest.approx(
        (1e6 + 100.0 * 0.1) * 1e-3**1.5)
    # Fast separation would make the damping term pull: the force is clipped at zero.
    assert hunt_crossley_force(1e-3, -2e4) == 0.0
    forces = hunt_crossley_force(np.array([-1e-3, 0.0, 1e-3, 4e-3]), 0.0)
    assert isinstance(forces, np.ndarray) and forces.shape == (4,)
    np.testing.assert_allclose(forces, [0.0, 0.0, 1e6 * 1e-3**1.5, 1e6 * 4e-3**1.5])
