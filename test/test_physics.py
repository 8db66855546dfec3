"""Acceptance of the simulator core: conservation laws, a 1-D reference, reproducibility."""

from dataclasses import replace

import numpy as np
import pytest

from space_id_common.measurements import Command
from space_id_common.scenario import Scenario, load_scenario
from space_id_sim.simulator import Simulator
from space_id_sim.verification import elastic_energy_change, head_on_rebound, momentum_drift


@pytest.fixture(scope='module')
def paper_cube(repo_root) -> Scenario:
    return load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')


def test_momentum_conserved_through_impacts(paper_cube):
    drift = momentum_drift(paper_cube, 20.0)
    assert drift['impacts'] >= 1, 'the run must contain impacts'
    assert drift['linear'] <= 1e-6
    assert drift['angular'] <= 1e-6
    # momentum really moved between the bodies: the check is not trivially satisfied
    assert drift['robot_share'] > 0.1


def test_elastic_impact_keeps_kinetic_energy(paper_cube):
    energy = elastic_energy_change(paper_cube)
    assert energy['impacts'] >= 1 and energy['separations'] >= 1
    assert energy['robot_share'] > 1e-3  # the robot took a real share of the energy
    assert energy['relative_change'] <= 1e-3


def test_head_on_rebound_matches_1d_reference():
    rebound = head_on_rebound()
    assert rebound['impacts'] == 1 and rebound['separations'] == 1
    assert rebound['robot_error'] <= 5e-3
    assert rebound['target_error'] <= 5e-3
    # the light target must bounce back off the heavy robot
    assert rebound['reference_robot_speed'] > 0.0 > rebound['reference_target_speed']


def _measurements(scenario: Scenario, steps: int) -> list:
    sim = Simulator(scenario)
    out = []
    rng = np.random.default_rng(0)
    for _ in range(steps):
        out.append(sim.measure())
        sim.apply(Command(sim.step_index, sim.time, rng.normal(0, 1, 6), rng.normal(0, 5, 6)))
        sim.advance()
    return out


def _as_array(measurement) -> np.ndarray:
    return np.concatenate([np.atleast_1d(np.asarray(getattr(measurement, f), float)).ravel()
                           for f in measurement.__dataclass_fields__])


def test_same_seed_same_measurements_bit_for_bit(paper_cube):
    scenario = replace(paper_cube, noise='harsh', duration=1.0)
    a = np.array([_as_array(m) for m in _measurements(scenario, 150)])
    b = np.array([_as_array(m) for m in _measurements(scenario, 150)])
    assert np.array_equal(a, b)
    c = np.array([_as_array(m) for m in _measurements(replace(scenario, seed=2), 150)])
    assert not np.array_equal(a, c)
    # what differs from the noise-free run is the preset's noise: target position, 5 x 2 mm
    clean = _measurements(replace(scenario, noise='none'), 150)
    noisy = _measurements(scenario, 150)
    error = np.array([n.target_position - c.target_position for n, c in
                      zip(noisy, clean, strict=True)])
    assert np.std(error) == pytest.approx(0.01, rel=0.2)
