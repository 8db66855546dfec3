"""In-process closed loop: simulator, controller (and estimator) stepped at the control period.

The cores exchange the same plain-data measurements and commands the ROS messages carry,
with no DDS in between, so a run here and a run of the node graph give the same numbers.
"""

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from space_id_bringup.progress import Progress
from space_id_bringup.reports import estimate_report
from space_id_common.heap import frozen_heap
from space_id_common.measurements import TargetTruth
from space_id_common.merge import ReadingMerger
from space_id_common.robot import RobotModel, load_robot_model
from space_id_common.scenario import Scenario
from space_id_common.timebase import to_ns, to_seconds
from space_id_control.controller import ContactController, ControllerConfig, controller_config
from space_id_control.inputs import ControllerInputs
from space_id_control.kinematics import ArmLimitError
from space_id_estimator.session import DEFAULTS, EstimationSession, estimator_config
from space_id_sim.lockstep import Lockstep
from space_id_sim.simulator import DivergenceError, Simulator

__all__ = ['LoopResult', 'controller_config', 'estimator_config', 'run_closed_loop']
# s of simulated time between estimates: the estimator node's publish_period, as the run
# configuration gives it (session.parameters_for)
ESTIMATE_PERIOD = DEFAULTS['publish_period']


@dataclass
class History:
    """Time series at the control rate, for plots and metrics (truth and commands)."""

    t: list = field(default_factory=list)
    distance: list = field(default_factory=list)  # min fingertip distance over the period
    target_position: list = field(default_factory=list)  # frame origin, world
    target_velocity: list = field(default_factory=list)  # frame origin, world
    target_com_velocity: list = field(default_factory=list)  # centre of mass, world
    target_attitude: list = field(default_factory=list)  # rotation vector, world
    target_angular_velocity: list = field(default_factory=list)  # world axes
    base_force: list = field(default_factory=list)  # commanded, base_link
    base_torque: list = field(default_factory=list)
    base_position_error: list = field(default_factory=list)
    base_attitude_error: list = field(default_factory=list)  # rad
    base_displacement: list = field(default_factory=list)  # m from the start pose
    phase: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {key: np.asarray(value) for key, value in self.__dict__.items()}


@dataclass
class LoopResult:
    scenario: Scenario
    history: dict
    contact: dict
    controller: dict
    timing: dict
    estimate: dict | None = None
    # the estimate over time: t, theta (n, 10), std (n, 10), physical (n,), converged (n,),
    # parameters and parameters_std (n, 10: mass, CoM, inertia about the CoM)
    estimates: dict | None = None
    truth: TargetTruth | None = None
    # how the run ended: released (the controller let go: margins low, or identified),
    # duration (the clock), stopped (the workspace guard: a failure); with the reason
    ending: dict = field(default_factory=lambda: {'ending': 'duration', 'reason': ''})


def _estimate_history(samples: list) -> dict:
    """The estimates taken during a run as arrays (empty arrays before the first)."""
    keys = ('t', 'theta', 'std', 'physical', 'converged', 'parameters', 'parameters_std')
    if not samples:
        return {key: np.zeros(0) if key in keys[:1] + keys[3:5] else np.zeros((0, 10))
                for key in keys}
    return {key: np.array([sample[i] for sample in samples]) for i, key in enumerate(keys)}


def _record(history: History, sim: Simulator, command, status, reference: pin.SE3,
            start: pin.SE3) -> None:
    w = sim.world
    placement = w.target_placement()
    rotation = placement.rotation
    history.t.append(sim.time)
    history.distance.append(sim.period_min_distance)
    history.target_position.append(placement.translation.copy())
    history.target_velocity.append(rotation @ w.v_target[:3])
    com = w.target_inertia.lever
    history.target_com_velocity.append(rotation @ (w.v_target[:3]
                                                   + np.cross(w.v_target[3:], com)))
    history.target_attitude.append(pin.log3(rotation))
    history.target_angular_velocity.append(rotation @ w.v_target[3:])
    history.base_force.append(command.base_wrench[:3].copy())
    history.base_torque.append(command.base_wrench[3:].copy())
    base = pin.XYZQUATToSE3(w.q[:7])
    # tracking error against the base reference (which moves when the base follows)
    history.base_position_error.append(float(np.linalg.norm(base.translation
                                                            - reference.translation)))
    history.base_attitude_error.append(float(np.linalg.norm(pin.log3(reference.rotation.T
                                                                     @ base.rotation))))
    history.base_displacement.append(float(np.linalg.norm(base.translation
                                                          - start.translation)))
    history.phase.append(status.phase)


def _max_after(history: dict, first_contact: float | None) -> float | None:
    """The largest fingertip-target distance once contact was first made (> 0: a gap)."""
    if first_contact is None:
        return None
    after = history['distance'][history['t'] > first_contact]
    return float(after.max()) if after.size else None


def _final_solve(estimator):
    """The estimator's estimate at the end of the run; None where that solve fails (as the
    session reports a numerical failure: not identified)."""
    try:
        return estimator.solve()
    except (ArithmeticError, ValueError):
        return None


def run_closed_loop(scenario: Scenario, robot: RobotModel | None = None,
                    config: ControllerConfig | None = None, estimator=None,
                    progress: bool = True, bound=None) -> LoopResult:
    """Run the scenario to its ending through the lockstep stepper the sim node uses: the
    clock, the controller's release, or its workspace guard (`ending` says which); raises
    DivergenceError if the physics diverges. The controller acts at every step on the latest
    of each sensor stream; `estimator` takes every sensor message in merge order, and its
    progress goes back to the controller (the release when identified); `bound` (an
    InformationBound) takes the noise-free messages of the same instants, for the
    Cramér-Rao floor at the truth."""
    robot = robot or load_robot_model()
    sim = Simulator(scenario, robot, keep_truth=bound is not None)
    controller = ContactController(robot, config or controller_config(scenario),
                                   scenario.control_dt)
    inputs = ControllerInputs()
    # the estimator takes the streams through the session the estimator node runs (the
    # merge, its schedule of estimates); the bound the noise-free ones in the same order
    session = (EstimationSession(estimator, to_ns(ESTIMATE_PERIOD), scenario.estimator.accuracy)
               if estimator is not None else None)
    # the bound takes the noise-free streams the estimator takes (a run's own: its one
    # navigation sensor), merged as the session merges them
    truth_sensors = session.sensors if session is not None else scenario.streams
    truth_merger = ReadingMerger(truth_sensors)
    history = History()
    start_pose = pin.XYZQUATToSE3(sim.world.q[:7])
    bar = Progress(scenario.duration, scenario.name) if progress else None
    estimates = []

    def on_step(command, _readings) -> None:
        reference = controller.follower.reference
        _record(history, sim, command, controller.status,
                start_pose if reference is None else reference, start_pose)
        if bar:
            bar.update(sim.time, controller.status.phase)

    stepper = Lockstep(sim, on_step=on_step)
    stepper.start()
    start = time.perf_counter()
    ending = {'ending': 'duration', 'reason': f'ran the {scenario.duration} s of the scenario'}
    with frozen_heap():  # the loop's collections walk only what it makes
        try:
            while stepper.running:
                items = stepper.readings
                published = [item[0] for item in items] if bound is not None else items
                for reading in published:
                    inputs.add(reading)
                try:
                    command = controller.command_at(inputs, sim.step_index, sim.time_ns)
                except ArmLimitError as exc:  # the last guard: a failure, not an ending
                    command, ending = None, {'ending': 'stopped', 'reason': str(exc)}
                in_contact = controller.status.phase == 'maintain'
                if bound is not None:
                    for _, truth in items:
                        if truth.sensor not in truth_sensors:
                            continue
                        for reading in truth_merger.add(truth):
                            bound.ingest_reading(reading, in_contact)
                if session is not None:
                    for report in (r for p in published for r in session.add(p, in_contact)):
                        controller.report_identification(to_seconds(report.stamp_ns),
                                                         report.reached)
                        est = report.estimate
                        if est is not None:
                            estimates.append((est.stamp, est.theta, est.std, est.physical,
                                              est.converged, est.parameters, est.parameters_std))
                if controller.status.ending == 'released':
                    ending = {'ending': 'released', 'reason': controller.status.release_reason}
                if command is None or controller.status.ending:
                    stepper.end_at(sim.time_ns)  # nothing is sent for this step
                    break
                stepper.offer_command(command)
        finally:
            if bar:
                bar.close()
    if stepper.state == 'diverged':
        raise DivergenceError(stepper.failure)
    wall = time.perf_counter() - start
    monitor = sim.monitor
    arrays = history.arrays()
    status = controller.status
    contact = {
        'impacts': monitor.impacts,
        'separations': monitor.separations,
        'separations_after_settle': monitor.separations_after_settle(
            controller.status.release_time),
        'separations_after_last_impact': (monitor.separations_after(monitor.impact_times[-1])
                                          if monitor.impact_times else 0),
        'min_distance': float(monitor.min_distance),
        'max_distance_after_contact': _max_after(arrays, monitor.first_contact_time),
        'first_contact_time': monitor.first_contact_time,
        'last_impact_time': monitor.impact_times[-1] if monitor.impact_times else None,
        'in_contact_at_end': monitor.in_contact,
        'settle_time': monitor.settle_time,
    }
    workspace = controller.workspace
    ctrl = {
        'phase': status.phase,
        'first_contact_time': status.first_contact_time,
        'release_time': status.release_time,
        'identified_at': status.identified_at,
        'min_manipulability': workspace.min_manipulability,
        'min_joint_margin': workspace.min_joint_margin,
        'min_travel_left': workspace.min_travel_left,
        'saturations': status.saturations,
        'max_base_position_error': float(arrays['base_position_error'].max()),
        'max_base_attitude_error_deg': float(np.degrees(arrays['base_attitude_error'].max())),
        'max_base_displacement': float(arrays['base_displacement'].max()),
        'max_base_force': float(np.linalg.norm(arrays['base_force'], axis=1).max()),
        'max_base_torque': float(np.linalg.norm(arrays['base_torque'], axis=1).max()),
    }
    timing = {'sim_s': sim.time, 'wall_s': wall, 'real_time_factor': sim.time / wall}
    estimate = (estimate_report(_final_solve(estimator), sim.truth) if estimator is not None
                else None)
    return LoopResult(scenario, arrays, contact, ctrl, timing, estimate,
                      _estimate_history(estimates) if estimator is not None else None,
                      sim.truth, ending)
