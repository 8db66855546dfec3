"""The paper-cube closed loop that several benchmarks time or feed from."""

import time
from dataclasses import dataclass, replace

from space_id_bringup.closed_loop import controller_config
from space_id_common.heap import frozen_heap
from space_id_common.measurements import Command, Measurement
from space_id_common.paths import config_dir
from space_id_common.robot import RobotModel, load_robot_model
from space_id_common.scenario import Scenario, load_scenario
from space_id_control.controller import ContactController
from space_id_sim.simulator import Simulator


@dataclass
class LoopRun:
    scenario: Scenario
    robot: RobotModel
    measurements: list[Measurement]
    commands: list[Command]
    seconds: float  # wall time of the loop


def run_paper_cube(duration: float) -> LoopRun:
    """Simulator + controller on the paper cube at the defaults for `duration` s."""
    scenario = replace(load_scenario(config_dir() / 'scenarios/paper_cube.yaml'),
                       duration=duration)
    robot = load_robot_model()
    sim = Simulator(scenario, robot)
    controller = ContactController(robot, controller_config(scenario), scenario.control_dt)
    measurements, commands = [], []
    with frozen_heap():  # as run_closed_loop's
        start = time.perf_counter()
        while not sim.done:
            measurement = sim.measure()
            command = controller.update(measurement)
            measurements.append(measurement)
            commands.append(command)
            sim.apply(command)
            sim.advance()
        seconds = time.perf_counter() - start
    return LoopRun(scenario, robot, measurements, commands, seconds)
