"""Physics step cost with four fingertips in contact, as a ratio to a bare aba + integrate.

Both loops run in the same process, interleaved, so machine load affects them alike.
Target: one physics step costs at most 8x the bare step (goal beyond: 5x).
"""

import time
from dataclasses import replace

import numpy as np
import pinocchio as pin

from space_id_common.paths import config_dir
from space_id_common.placement import gap_position
from space_id_common.scenario import load_scenario
from space_id_common.target import body_twist_from_world, configuration
from space_id_sim.simulator import Simulator

TARGET_RATIO = 8.0  # goal beyond: 5


def contact_state(sim: Simulator) -> tuple:
    """Start pose with the cube face pressed 0.5 mm into all four fingertips, closing at
    the paper's 0.1 m/s: every step of the timed window has the four tips in contact."""
    world, spec = sim.world, sim.scenario.target
    pressed = replace(spec, gap=-5e-4)
    position = gap_position(sim.robot, world.q, pressed)
    q_target = configuration(position, spec.orientation)
    twist = body_twist_from_world(np.eye(3), spec.com, spec.linear_velocity, np.zeros(3))
    return world.q.copy(), world.v.copy(), q_target, twist


def time_sim(sim: Simulator, state: tuple, steps: int) -> tuple[float, int]:
    world = sim.world
    world.set_state(*state)
    world.evaluate_contact()
    tau = np.zeros(world.model.nv)
    dt = sim.scenario.physics_dt
    start = time.perf_counter()
    active = min(world.step(tau, dt).active for _ in range(steps))
    return time.perf_counter() - start, active


def time_bare(sim: Simulator, state: tuple, steps: int) -> float:
    world = sim.world
    robot, target = world.model, world.target_model
    rdata, tdata = robot.createData(), target.createData()
    q, v, qt, vt = state
    tau, tau_t = np.zeros(robot.nv), np.zeros(6)
    dt = sim.scenario.physics_dt
    start = time.perf_counter()
    for _ in range(steps):
        a = pin.aba(robot, rdata, q, v, tau)
        at = pin.aba(target, tdata, qt, vt, tau_t)
        q2 = pin.integrate(robot, q, (v + dt * a) * dt)
        qt2 = pin.integrate(target, qt, (vt + dt * at) * dt)
    del q2, qt2
    return time.perf_counter() - start


def run(repeats: int = 15, steps: int = 40) -> dict:
    scenario = replace(load_scenario(config_dir() / 'scenarios/paper_cube.yaml'), noise='none')
    sim = Simulator(scenario)
    state = contact_state(sim)
    sim_times, bare_times, actives = [], [], []
    for _ in range(repeats):
        elapsed, active = time_sim(sim, state, steps)
        sim_times.append(elapsed)
        actives.append(active)
        bare_times.append(time_bare(sim, state, steps))
    sim_step = float(np.median(sim_times)) / steps
    bare_step = float(np.median(bare_times)) / steps
    return {
        'physics_steps_per_s': 1.0 / sim_step,
        'bare_steps_per_s': 1.0 / bare_step,
        'ratio': sim_step / bare_step,
        'target_ratio': TARGET_RATIO,
        'min_active_contacts': int(min(actives)),
        'integrator': sim.world.integrator,
    }


def main() -> dict:
    result = run()
    verdict = 'met' if result['ratio'] <= TARGET_RATIO else 'MISSED'
    print(f"physics step ({result['integrator']}, >= {result['min_active_contacts']} "
          f"spheres in contact): {result['physics_steps_per_s']:,.0f} steps/s; bare "
          f"aba+integrate: {result['bare_steps_per_s']:,.0f} steps/s; ratio "
          f"{result['ratio']:.1f}x (target <= {TARGET_RATIO:.0f}x: {verdict})")
    return result


if __name__ == '__main__':
    main()
