"""contact_controller_node: the damping contact controller on the graph.

Every complete measurement (the four topics of one stamp) gives one command: arm joint
torques on arm/joint_command and the base wrench on base/wrench_command, both stamped with
the measurement time they answer. The gains come from the scenario's controller section,
as in the in-process loop, so both give the same commands.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Measurement
from space_id_common.robot import load_robot_model
from space_id_common.timebase import to_ns
from space_id_control.controller import ContactController, controller_config
from space_id_control.kinematics import ArmLimitError
from space_id_ros import contract
from space_id_ros.conversions import command_messages
from space_id_ros.diagnostics import ERROR, OK, WARN, diagnostic_array
from space_id_ros.measurement_stream import MeasurementStream
from space_id_ros.node_tools import (
    Param,
    declare,
    publish_reliably,
    run,
    scenario_from_parameter,
)
from space_id_ros.qos import profile

PARAMS = (
    Param('scenario', 'paper_cube', 'scenario YAML whose controller section gives the gains'),
    Param('diagnostics_period', 1.0, 'simulated seconds between diagnostics', low=0.01),
    Param('wait_for_command_readers', 1, 'readers of each command topic (sim, recorder) to '
          'wait for before the first command, so that none of them misses it', low=0),
    Param('start_timeout', 60.0, 'wall seconds to wait for them', low=0.0),
)


class ControllerNode(Node):
    """Thin ROS wrapper around space_id_control.ContactController."""

    def __init__(self) -> None:
        super().__init__('contact_controller')
        self.params = declare(self, PARAMS)
        self.scenario = scenario_from_parameter(self.params['scenario'])
        self.robot = load_robot_model()
        self.controller = ContactController(self.robot, controller_config(self.scenario),
                                            self.scenario.control_dt)
        self.exit_code = ExitCode.OK
        self.failure: str | None = None
        self.joint_pub = self.create_publisher(JointState, contract.JOINT_COMMAND,
                                               profile(contract.COMMAND_QOS))
        self.wrench_pub = self.create_publisher(WrenchStamped, contract.WRENCH_COMMAND,
                                                profile(contract.COMMAND_QOS))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.stream = MeasurementStream(self, self.robot.joint_names,
                                        to_ns(self.scenario.control_dt), self._on_measurement)
        self._joint_msg, self._wrench_msg = JointState(), WrenchStamped()
        self._next_diagnostics_ns = 0
        self._readers_matched = False
        self.get_logger().info(f'controller for {self.scenario.name} ready')

    def _wait_for_readers(self) -> None:
        """Before the first command: every command topic has its readers matched (a
        reliable volatile writer keeps nothing for readers that match later)."""
        wanted = self.params['wait_for_command_readers']
        deadline = time.monotonic() + self.params['start_timeout']
        while not all(p.get_subscription_count() >= wanted
                      for p in (self.joint_pub, self.wrench_pub)):
            if time.monotonic() > deadline:
                self.get_logger().warn(f'fewer than {wanted} readers of the commands')
                break
            time.sleep(0.01)  # discovery runs on the middleware's threads
        self._readers_matched = True

    def _on_measurement(self, m: Measurement) -> None:
        if self.failure is not None:
            return  # stopped commanding: the sim holds, then brakes
        ns = self.stream.last_stamp_ns
        try:
            command = self.controller.update(m)
        except ArmLimitError as exc:
            self.failure = str(exc)
            self.exit_code = ExitCode.WORKSPACE
            self.get_logger().error(f'stopped commanding: {exc}')
            self._publish_diagnostics(ns)
            return
        if not self._readers_matched:
            self._wait_for_readers()
        command_messages(command, ns, self.robot.joint_names, self._joint_msg,
                         self._wrench_msg)
        publish_reliably(self.joint_pub, self._joint_msg)
        publish_reliably(self.wrench_pub, self._wrench_msg)
        if ns >= self._next_diagnostics_ns:
            self._next_diagnostics_ns = ns + to_ns(self.params['diagnostics_period'])
            self._publish_diagnostics(ns)

    def _publish_diagnostics(self, ns: int) -> None:
        status = self.controller.status
        values = {'phase': status.phase, 'saturations': status.saturations,
                  'saturated': status.saturated, 'impacts_seen': status.impacts_seen,
                  'first_contact_time': status.first_contact_time or '',
                  'smallest_singular': getattr(status, 'smallest_singular', ''),
                  'measurements': self.stream.accepted, **self.stream.counters()}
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
