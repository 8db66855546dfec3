"""Checks of the simulator against physics: conservation through impacts, an elastic
impact's energy, and a head-on rebound against a 1-D reference integrated by scipy.

Each returns its figures as a dict; the tests assert their bounds on them and the accuracy
benchmark reports them (also as functions of the physics step and the integrator).
"""

from dataclasses import replace

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from space_id_common.robot import load_robot_model
from space_id_common.scenario import PHYSICS_DT, ContactSpec, Scenario, TargetSpec
from space_id_sim.simulator import Simulator


def _free_run(sim: Simulator, seconds: float) -> None:
    """Advance with zero joint torques and zero base wrench."""
    for _ in range(int(round(seconds / sim.scenario.control_dt))):
        sim.advance()


def momentum_drift(scenario: Scenario, seconds: float = 20.0,
                   integrator: str = 'midpoint') -> dict:
    """Relative drift of the total linear and angular momentum over an unactuated run with
    impacts, and how much momentum moved to the robot (so the check is not trivial)."""
    sim = Simulator(replace(scenario, noise='none'), integrator=integrator)
    h0 = np.add(*sim.momenta())
    _free_run(sim, seconds)
    h1 = np.add(*sim.momenta())
    h_robot, _ = sim.momenta()
    return {'linear': float(np.linalg.norm(h1[:3] - h0[:3]) / np.linalg.norm(h0[:3])),
            'angular': float(np.linalg.norm(h1[3:] - h0[3:]) / np.linalg.norm(h0[3:])),
            'impacts': sim.monitor.impacts,
            'robot_share': float(np.linalg.norm(h_robot[:3]) / np.linalg.norm(h0[:3]))}


def elastic_energy_change(scenario: Scenario, integrator: str = 'midpoint') -> dict:
    """Relative change of kinetic energy across an impact with no contact damping and no
    friction (so none may be lost), and the robot's share of the energy after it."""
    contact = ContactSpec(damping=0.0, friction=0.0)
    sim = Simulator(replace(scenario, noise='none', contact=contact), integrator=integrator)
    before = sim.world.kinetic_energy()
    while sim.monitor.separations == 0 and sim.time < 10.0:
        sim.advance()
    after = sim.world.kinetic_energy()
    w = sim.world
    robot = pin.computeKineticEnergy(w.model, w.data, w.q, w.v)
    return {'relative_change': float(abs(after - before) / before),
            'impacts': sim.monitor.impacts, 'separations': sim.monitor.separations,
            'robot_share': float(robot / before)}


def head_on_scenario(physics_dt: float = PHYSICS_DT) -> Scenario:
    """A small box flying at one fingertip of the locked robot, its CoM on the line of the
    fingertip's normal. Frictionless: the 1-D problem has no tangential direction (the
    locked robot's rotation makes the tip slip sideways, and friction would couple that
    into the rebound)."""
    robot = load_robot_model(lock_arm=True)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.start_configuration())
    tip = data.oMf[robot.fingertip_frames[0]].translation
    radius = float(robot.spheres.radius[robot.spheres.is_fingertip][0])
    edge, gap, mass = 0.2, 0.01, 100.0
    target = TargetSpec(
        mass=mass, com=np.full(3, edge / 2), inertia=np.eye(3) * mass * edge**2 / 6,
        size=np.full(3, edge), position=tip + np.array([radius + gap, -edge / 2, -edge / 2]),
        linear_velocity=np.array([-0.1, 0.0, 0.0]), angular_velocity=np.zeros(3))
    return Scenario(target=target, noise='none', duration=2.0, physics_dt=physics_dt,
                    contact=ContactSpec(friction=0.0))


def one_dimensional_rebound(m1: float, m2: float, speed: float,
                            law: ContactSpec) -> tuple[float, float]:
    """Two point masses, Hunt-Crossley contact, integrated by scipy to tight tolerances:
    the speeds of both (along the approach axis) once they part."""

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
    if sol.status != 1:
        raise RuntimeError('the 1-D reference contact did not end')
    return float(sol.y[1, -1]), float(sol.y[2, -1])


def head_on_rebound(physics_dt: float = PHYSICS_DT, integrator: str = 'midpoint') -> dict:
    """The simulator's rebound speeds of robot (at the fingertip) and target against the 1-D
    reference with the robot's effective mass at the contact point."""
    scenario = head_on_scenario(physics_dt)
    robot = load_robot_model(lock_arm=True)
    sim = Simulator(scenario, robot=robot, integrator=integrator)
    while sim.monitor.separations == 0 and sim.time < 2.0:
        sim.advance()
    for _ in range(20):
        sim.advance()
    w = sim.world
    pin.forwardKinematics(w.model, w.data, w.q, w.v)
    tip_velocity = pin.getFrameVelocity(w.model, w.data, robot.fingertip_frames[0],
                                        pin.LOCAL_WORLD_ALIGNED).linear
    com_velocity = w.target_placement().rotation @ (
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
    v1, v2 = one_dimensional_rebound(1.0 / inverse, scenario.target.mass, 0.1,
                                     scenario.contact)
    robot_speed, target_speed = -tip_velocity[0], -com_velocity[0]
    return {'robot_speed': float(robot_speed), 'target_speed': float(target_speed),
            'reference_robot_speed': v1, 'reference_target_speed': v2,
            'robot_error': float(abs(robot_speed / v1 - 1)),
            'target_error': float(abs(target_speed / v2 - 1)),
            'impacts': sim.monitor.impacts, 'separations': sim.monitor.separations}
