"""contact_controller_node: the damping contact controller on the graph.

Every control step gives one command: arm joint torques on arm/joint_command and the base
wrench on base/wrench_command, both stamped with the step they answer, from the latest
message of each sensor brought forward to the step (inputs.py). The sensors' rates and
latencies come from the scenario (schedule.py), so the node knows when it has every message
it will get for a step: it acts then, on exactly what the in-process loop gives the
controller. The gains come from the scenario's controller section, as in the in-process
loop, so both give the same commands. When the controller is done
(released, or stopped by its workspace guard) it sends no command for that step and says so
on controller/ending, stamped with it: the sim ends the run there. With
`release_when_identified`, the estimator's progress comes on target/identification; a step
after the one at which the next report can exist waits for it (up to
`identification_timeout`), so the release falls on the same step as in-process.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Reading
from space_id_common.robot import load_robot_model
from space_id_common.schedule import SensorSchedule
from space_id_common.status import Ending, IdentificationReport, StatusError
from space_id_common.timebase import join, to_ns
from space_id_control.controller import ContactController, controller_config
from space_id_control.inputs import ControllerInputs, IdentificationReports
from space_id_control.kinematics import ArmLimitError
from space_id_ros import contract
from space_id_ros.conversions import CommandWires
from space_id_ros.diagnostics import ERROR, OK, WARN, diagnostic_array, values_of
from space_id_ros.measurement_stream import MeasurementStream
from space_id_ros.node_tools import (
    FRAME_PARAMS,
    STEADY,
    ManagedNode,
    Param,
    StartupError,
    frames_from,
    publish_reliably,
    run,
    scenario_from_parameter,
    stopping,
)
from space_id_ros.qos import profile
from space_id_ros.realtime import PRIORITY_MAX, log_scheduling, use_realtime

PARAMS = (
    Param('scenario', 'paper_cube', 'scenario YAML whose controller section gives the gains'),
    Param('robot_description', '', 'URDF (XML) of a variant of this robot (its six arm '
          'joints, fingertip spheres and tool frame); empty: the packaged one'),
    Param('diagnostics_period', 1.0, 'simulated seconds between diagnostics', low=0.01,
          dynamic=True),
    Param('wait_for_command_readers', 1, 'readers of each command topic (sim, recorder) to '
          'wait for before the first command, so that none of them misses it', low=0),
    Param('start_timeout', 60.0, 'wall seconds to wait for them', low=0.0),
    Param('identification_period', 1.0, "simulated seconds between the estimator's "
          'reports (its publish_period)', low=1e-3),
    Param('identification_timeout', 5.0, 'wall seconds a measurement waits for the '
          "estimator's next report before the controller goes on without it; 0: no wait",
          low=0.0, dynamic=True),
    *FRAME_PARAMS,
    Param('realtime_priority', 0, 'SCHED_FIFO priority of every thread of the controller '
          '(1-99; 0: normal scheduling); needs root, CAP_SYS_NICE or an rtprio limit',
          low=0, high=PRIORITY_MAX),
)


class ControllerNode(ManagedNode):
    """Thin ROS wrapper around space_id_control.ContactController, a managed node:
    configure builds it, activate lets it command, deactivate stops the commands."""

    NODE_NAME = 'contact_controller'

    def __init__(self, **kwargs) -> None:
        """`kwargs`: rclpy Node's (node_name, namespace, parameter_overrides, context, ...),
        so the node composes into a process of the user's."""
        self.exit_code = ExitCode.OK
        super().__init__(self.NODE_NAME, PARAMS, **kwargs)

    def on_deactivate(self, state):
        """No more commands: the sim holds the last one, then brakes (its safe state)."""
        self.get_logger().info('inactive: no commands (the sim goes to its safe state)')
        return super().on_deactivate(state)

    def _configure(self) -> None:
        self.scenario = scenario_from_parameter(self.params['scenario'])
        try:
            self.robot = load_robot_model(description=self.params['robot_description'])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.controller = ContactController(self.robot, controller_config(self.scenario),
                                            self.scenario.control_dt)
        self.failure: str | None = None
        self.joint_pub = self.create_publisher(JointState, contract.JOINT_COMMAND,
                                               profile(contract.COMMAND_QOS))
        self.wrench_pub = self.create_publisher(WrenchStamped, contract.WRENCH_COMMAND,
                                                profile(contract.COMMAND_QOS))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.ending_pub = self.create_publisher(DiagnosticArray, contract.CONTROLLER_ENDING,
                                                profile(contract.LATCHED_QOS))
        self.schedule = SensorSchedule(self.scenario)
        self.inputs = ControllerInputs()
        self.reports = IdentificationReports(self.schedule)
        self._next_step = 0  # the step to answer next
        self.stream = MeasurementStream(self, self.robot.joint_names,
                                        1.0 / self.scenario.sensor('joint_states').rate,
                                        self._on_reading, require_effort=False,
                                        frames=frames_from(self.params))
        # the two commands, serialised once and their numbers rewritten (wire.py)
        self._wires = CommandWires(self.robot.joint_names, JointState(), WrenchStamped(),
                                   self.params['base_frame'])
        self._next_diagnostics_ns = 0
        self._readers_matched = False
        self.ended = False
        # the estimator's progress: measurements wait for the report they must follow
        self._waits = (self.scenario.controller.release_when_identified
                       and self.params['identification_timeout'] > 0)
        self._report_due_ns: int | None = None  # the next report's stamp
        self._waiting_since: float | None = None  # a step waits for that report
        self.identification_timeouts = 0
        self.create_subscription(DiagnosticArray, contract.IDENTIFICATION,
                                 self._on_identification, profile(contract.MEASUREMENT_QOS))
        if self._waits:
            self.create_timer(0.05, self._check_wait, clock=STEADY)
        # on the control loop: its threads ahead of the rest of the machine (realtime.py)
        self.scheduling = use_realtime(self.params['realtime_priority'])
        log_scheduling(self, self.scheduling)
        self.get_logger().info(f'controller for {self.scenario.name} ready')

    def _wait_for_readers(self) -> None:
        """Before the first command: every command topic has its readers matched (a
        reliable volatile writer keeps nothing for readers that match later)."""
        wanted = self.params['wait_for_command_readers']
        deadline = time.monotonic() + self.params['start_timeout']
        while not stopping(self) and not all(p.get_subscription_count() >= wanted
                                             for p in (self.joint_pub, self.wrench_pub)):
            if time.monotonic() > deadline:
                self.get_logger().warn(f'fewer than {wanted} readers of the commands')
                break
            time.sleep(0.01)  # discovery runs on the middleware's threads
        self._readers_matched = True

    # ------------------------------------------------------------ identification
    def _on_identification(self, msg: DiagnosticArray) -> None:
        values = values_of(msg, '')
        try:
            report = IdentificationReport.from_values(values or {})
        except StatusError as exc:
            self.stream.rejected['malformed'] += 1
            self.get_logger().warn(f'identification report rejected: {exc}',
                                   throttle_duration_sec=2.0)
            return
        self.reports.add(join(msg.header.stamp.sec, msg.header.stamp.nanosec), report.reached)
        if report.next_ns is not None:
            self._report_due_ns = report.next_ns
        self._drain()

    def _due(self, ns: int) -> bool:
        """Whether the step stamped `ns` must wait for the estimator's next report (in-process
        the report reaches the controller at the step after the one at which it can exist:
        the estimator has its navigation sample then, merge.py)."""
        if not (self._waits and self._report_due_ns is not None):
            return False
        return ns > self.schedule.report_ns(self._report_due_ns)

    def _drain(self) -> None:
        """Answer every step for which every sensor's messages are in (and the report it
        waits for, if any)."""
        ready = min(self.schedule.complete_until(sensor, reading.stamp_ns if reading else None)
                    for sensor, reading in ((s, self.inputs.latest.get(s))
                                            for s in self.schedule.streams))
        while not self.ended and self._next_step * self.schedule.control_ns <= ready:
            ns = self._next_step * self.schedule.control_ns
            if self._report_due_ns is None and self._waits and not self.identification_timeouts:
                self._report_due_ns = ns + to_ns(self.params['identification_period'])
            if self._due(ns):
                if self._waiting_since is None:
                    self._waiting_since = time.monotonic()
                return
            self._waiting_since = None
            for stamp, reached in self.reports.due(ns):
                self.controller.report_identification(stamp / 1e9, reached)
            self._command(self._next_step, ns)
            self._next_step += 1

    def _check_wait(self) -> None:
        if self._waiting_since is not None and time.monotonic() - self._waiting_since > \
                self.params['identification_timeout']:
            self.identification_timeouts += 1
            self.get_logger().warn('no report from the estimator: going on without it',
                                   throttle_duration_sec=5.0)
            self._report_due_ns = None
            self._waiting_since = None
            self._drain()

    # ------------------------------------------------------------ commands
    def _on_reading(self, reading: Reading) -> None:
        self.inputs.add(reading)  # in order: the assembler refused any other
        self._drain()

    def _end(self, ns: int, ending: str, reason: str) -> None:
        """Done: no command for this step; the sim ends the run at its stamp."""
        self.ended = True
        status = self.controller.status
        record = Ending(ending, reason, status.release_time)
        level = ERROR if ending == 'stopped' else OK
        self.ending_pub.publish(diagnostic_array(ns, self.get_fully_qualified_name(),
                                                 'space_id_control', level, reason,
                                                 record.to_values()))
        self._publish_diagnostics(ns)

    def _command(self, step: int, ns: int) -> None:
        if not self.take():
            return
        try:
            command = self.controller.command_at(self.inputs, step, ns)
        except ArmLimitError as exc:
            self.failure = str(exc)
            self.exit_code = ExitCode.WORKSPACE
            self.get_logger().error(f'stopped commanding: {exc}')
            self._end(ns, 'stopped', str(exc))
            return
        if self.controller.status.ending == 'released':
            reason = self.controller.status.release_reason
            self.get_logger().info(f'released at t = {ns / 1e9:.3f} s: {reason}')
            self._end(ns, 'released', reason)
            return
        if not self._readers_matched:
            self._wait_for_readers()
        joint, wrench = self._wires.serialized(command, ns)
        publish_reliably(self.joint_pub, joint)
        publish_reliably(self.wrench_pub, wrench)
        if ns >= self._next_diagnostics_ns:
            self._next_diagnostics_ns = ns + to_ns(self.params['diagnostics_period'])
            self._publish_diagnostics(ns)

    def _publish_diagnostics(self, ns: int) -> None:
        status = self.controller.status
        values = {'phase': status.phase, 'saturations': status.saturations,
                  'saturated': status.saturated, 'impacts_seen': status.impacts_seen,
                  'first_contact_time': status.first_contact_time or '',
                  'smallest_singular': getattr(status, 'smallest_singular', ''),
                  'measurements': self.stream.accepted, **self.stream.counters(),
                  'release_reason': status.release_reason or '',
                  'identified_at': status.identified_at if status.identified_at is not None
                  else '', 'identification_timeouts': self.identification_timeouts,
                  'active': self.active, 'inactive_measurements': self.inactive_inputs,
                  'scheduling': str(self.scheduling)}
        if self.failure:
            level, message = ERROR, self.failure
        elif status.saturated or self.stream.input.overloaded or any(
                k.startswith('rejected') for k in values):
            level, message = WARN, status.phase
        else:
            level, message = OK, status.phase
        self.diag_pub.publish(diagnostic_array(ns,
                                               self.get_fully_qualified_name(),
                                               'space_id_control', level, message, values))


def main(args: list[str] | None = None) -> int:
    return run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
