"""Acceptance of the simulator core: conservation laws, a 1-D reference, reproducibility."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from space_id_common.measurements import Command
from space_id_common.robot import load_robot_model
from space_id_common.scenario import ContactSpec, Scenario, TargetSpec, load_scenario
from space_id_sim.simulator import Simulator


@pytest.fixture(scope='module')
def paper_cube(repo_root) -> Scenario:
    return load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')


def _free_run(sim: Simulator, seconds: float) -> None:
    """Advance with zero joint torques and zero base wrench."""
    for _ in range(int(round(seconds / sim.scenario.control_dt))):
        sim.advance()


def test_momentum_conserved_through_impacts(paper_cube):
    sim = Simulator(replace(paper_cube, noise='none'))
    h0 = np.add(*sim.momenta())
    _free_run(sim, 20.0)
    h1 = np.add(*sim.momenta())
    assert sim.monitor.impacts >= 1, 'the run must contain impacts'
    linear = np.linalg.norm(h1[:3] - h0[:3]) / np.linalg.norm(h0[:3])
    angular = np.linalg.norm(h1[3:] - h0[3:]) / np.linalg.norm(h0[3:])
    assert linear <= 1e-6
    assert angular <= 1e-6
    # momentum really moved between the bodies: the check is not trivially satisfied
    h_robot, _ = sim.momenta()
    assert np.linalg.norm(h_robot[:3]) > 0.1 * np.linalg.norm(h0[:3])


def test_elastic_impact_keeps_kinetic_energy(paper_cube):
    contact = ContactSpec(damping=0.0, friction=0.0)
    sim = Simulator(replace(paper_cube, noise='none', contact=contact))
    energy_before = sim.world.kinetic_energy()
    while sim.monitor.separations == 0 and sim.time < 10.0:
        sim.advance()
    assert sim.monitor.impacts >= 1 and sim.monitor.separations >= 1
    energy_after = sim.world.kinetic_energy()
    # the robot took a real share of the energy
    robot_energy = pin.computeKineticEnergy(sim.world.model, sim.world.data, sim.world.q,
                                            sim.world.v)
    assert robot_energy > 1e-3 * energy_before
    assert abs(energy_after - energy_before) / energy_before <= 1e-3


def _head_on_scenario() -> tuple[Scenario, np.ndarray]:
    """A small box flying at one fingertip, its CoM on the line of the fingertip's normal."""
    robot = load_robot_model(lock_arm=True)
    data = robot.model.createData()
    q = robot.start_configuration()
    pin.framesForwardKinematics(robot.model, data, q)
    tip = data.oMf[robot.fingertip_frames[0]].translation
    radius = float(robot.spheres.radius[robot.spheres.is_fingertip][0])
    edge, gap = 0.2, 0.01
    mass = 100.0
    target = TargetSpec(
        mass=mass, com=np.full(3, edge / 2), inertia=np.eye(3) * mass * edge**2 / 6,
        size=np.full(3, edge), position=tip + np.array([radius + gap, -edge / 2, -edge / 2]),
        linear_velocity=np.array([-0.1, 0.0, 0.0]), angular_velocity=np.zeros(3))
    # frictionless: the 1-D problem has no tangential direction (the locked robot's rotation
    # makes the tip slip sideways, and friction would couple that into the rebound)
    contact = ContactSpec(friction=0.0)
    return Scenario(target=target, noise='none', duration=2.0, contact=contact), tip


def _one_dimensional_rebound(m1: float, m2: float, speed: float, law: ContactSpec):
    """Two point masses, Hunt-Crossley contact, integrated by scipy to tight tolerances."""

    def rhs(_, y):
        depth, v1, v2 = y  # v1 robot point, v2 target, both along the approach (-x) axis
        rate = v2 - v1
        f = max(0.0, depth) ** law.exponent * (law.stiffness + law.damping * rate)
        f = max(f, 0.0) if depth > 0 else 0.0
        return [rate, f / m1, -f / m2]

    def released(_, y):
        return y[0] + 1e-12

    released.terminal, released.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 5.0), [1e-12, 0.0, speed], method='DOP853', rtol=1e-12,
                    atol=1e-15, max_step=1e-4, events=released)
    assert sol.status == 1, 'the 1-D contact must end'
    return sol.y[1, -1], sol.y[2, -1]


def test_head_on_rebound_matches_1d_reference():
    scenario, _ = _head_on_scenario()
    robot = load_robot_model(lock_arm=True)
    sim = Simulator(scenario, robot=robot)
    while sim.monitor.separations == 0 and sim.time < 2.0:
        sim.advance()
    assert sim.monitor.impacts == 1 and sim.monitor.separations == 1
    for _ in range(20):
        sim.advance()
    w = sim.world
    pin.forwardKinematics(w.model, w.data, w.q, w.v)
    tip_velocity = pin.getFrameVelocity(w.model, w.data, robot.fingertip_frames[0],
                                        pin.LOCAL_WORLD_ALIGNED).linear
    placement = w.target_placement()
    com_velocity = placement.rotation @ (
        w.v_target[:3] + np.cross(w.v_target[3:], scenario.target.com))
    # effective mass of the locked robot at the contact point along the normal (-x)
    inertia = robot.model.inertias[1]
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.start_configuration())
    normal = np.array([-1.0, 0.0, 0.0])
    radius = float(robot.spheres.radius[robot.spheres.is_fingertip][0])
    point = data.oMf[robot.fingertip_frames[0]].translation - radius * normal
    lever = np.cross(point - inertia.lever, normal)
    inverse = 1.0 / inertia.mass + lever @ np.linalg.solve(inertia.inertia, lever)
    v1, v2 = _one_dimensional_rebound(1.0 / inverse, scenario.target.mass, 0.1,
                                      scenario.contact)
    robot_speed = -tip_velocity[0]  # along the approach axis (-x)
    target_speed = -com_velocity[0]
    assert robot_speed == pytest.approx(v1, rel=5e-3)
    assert target_speed == pytest.approx(v2, rel=5e-3)
    assert v1 > 0.0 and v2 < 0.0, 'the light target must bounce back off the heavy robot'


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
