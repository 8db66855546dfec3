"""sim_node: the simulator core on the graph. Owns time (/clock), publishes the measurements
of docs/design.md (each sensor at its rate, its messages stamped when measured and published
`latency` later: the scenario's `sensors`), applies the commands through the lockstep
stepper (lockstep.py).

The node only waits for the graph (every reader and both command writers matched, then
`start_delay`), feeds the stepper its commands and a wall-clock timer, and publishes what
the stepper produces: /clock and the measurements of every step, the true contact wrench of
every period, markers, diagnostics, the truth and the robot description.
"""

import time
from collections import Counter

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # the PyPI stack has no tf2_msgs: the recorder makes /tf for the bag
    TFMessage = None

from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Command
from space_id_common.robot import load_robot_model, urdf_path
from space_id_common.status import ENDINGS, ContactSummary, Ending, SimStatus, StatusError
from space_id_common.timebase import join, to_ns
from space_id_ros import contract
from space_id_ros.conversions import (
    MessageError,
    SensorWires,
    WrenchWire,
    fill_inertia,
    joint_command_from_message,
    tf_message,
    wrench_command_from_message,
)
from space_id_ros.diagnostics import ERROR, OK, WARN, diagnostic_array, values_of
from space_id_ros.markers import sim_markers
from space_id_ros.measurement_stream import TYPES as MEASUREMENT_TYPES
from space_id_ros.node_tools import (
    STEADY,
    Param,
    StartupError,
    declare,
    publish_reliably,
    run,
    scenario_from_parameter,
)
from space_id_ros.qos import profile
from space_id_ros.realtime import PRIORITY_MAX, log_scheduling, use_realtime
from space_id_ros.wire import Wire
from space_id_sim.lockstep import MODES, Lockstep, StepPolicy
from space_id_sim.simulator import Simulator

_POLICY = StepPolicy()
NOW = Duration(nanoseconds=0)  # wait_for_all_acked: answer at once
REALTIME_CATCH_UP = 2  # realtime: polls per control period, and most steps one poll takes

PARAMS = (
    Param('scenario', 'paper_cube', 'scenario YAML: a path, or a name under config/scenarios'),
    Param('robot_description', '', 'URDF (XML) of a variant of this robot (its six arm '
          'joints, fingertip spheres and tool frame); empty: the packaged one; published '
          'on robot_description'),
    Param('mode', _POLICY.mode, 'lockstep: wait for both commands of every step; realtime: '
          'wall-clock rate, zero-order hold', choices=MODES),
    Param('command_timeout', _POLICY.command_timeout, 'lockstep: wall seconds to wait for '
          'the commands of a step before holding the last one (a deadline miss)', low=0.001),
    Param('hold_timeout', _POLICY.hold_timeout, 'simulated seconds a held command is kept '
          'before the safe state', low=0.0),
    Param('start_delay', 0.5, 'wall seconds between discovering the graph and step 0 (lets '
          'every reliable reader match)', low=0.0),
    Param('wait_for_subscribers', 1, 'readers of joint_states to wait for before step 0 '
          '(controller, estimator, recorder)', low=0),
    Param('start_timeout', _POLICY.start_timeout, 'wall seconds to wait for the graph, then '
          'for the first command of the controller; 0: forever', low=0.0),
    Param('wait_for_all_readers', 0, 'readers of /clock, sim/contact and sim/markers too '
          '(a recorder) to wait for before step 0', low=0),
    Param('marker_period', 0.1, 'simulated seconds between marker arrays; 0: none', low=0.0,
          dynamic=True),
    Param('diagnostics_period', 1.0, 'simulated seconds between diagnostics', low=0.01,
          dynamic=True),
    Param('brake_damping', _POLICY.brake_damping, 'N m s/rad of the arm joint brakes in the '
          'safe state', low=0.0),
    Param('exit_when_done', True, 'leave once the scenario has run to its end',
          dynamic=True),
    Param('max_penetration', 0.01, 'm: a deeper contact stops the simulation as diverged',
          low=1e-6),
    Param('reader_lead', 1.0, 'lockstep: simulated seconds the sim may run ahead of what '
          'every reader of its topics has acknowledged (estimator, recorder: none of them '
          'misses a sample, whatever the load); 0: no flow control', low=0.0),
    Param('realtime_priority', 0, 'SCHED_FIFO priority of every thread of the sim (1-99; 0: '
          'normal scheduling); needs root, CAP_SYS_NICE or an rtprio limit', low=0,
          high=PRIORITY_MAX),
    Param('frame_prefix', '', 'put before every frame the sim names (world, base_link, '
          'target, tool: headers and /tf), so that two graphs never share a frame; the run '
          "configuration gives the namespace's (servicer/ under /servicer)"),
)
EXIT = {'diverged': ExitCode.DIVERGED, 'no_controller': ExitCode.NO_PEER}


class SimNode(Node):
    """Thin ROS wrapper around space_id_sim's Simulator and Lockstep stepper."""

    NODE_NAME = 'sim'

    def __init__(self, **kwargs) -> None:
        """`kwargs`: rclpy Node's (node_name, namespace, parameter_overrides, context, ...),
        so the node composes into a process of the user's."""
        super().__init__(kwargs.pop('node_name', self.NODE_NAME), **kwargs)
        self.params = p = declare(self, PARAMS)
        self.scenario = scenario_from_parameter(p['scenario'])
        self.description = p['robot_description'] or urdf_path().read_text()
        try:
            self.robot = load_robot_model(description=p['robot_description'])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        try:
            self.sim = Simulator(self.scenario, self.robot, max_penetration=p['max_penetration'])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        # realtime: polls at twice the control rate, at most two steps each, so that a sim
        # behind wall time catches up while the commands that came in meanwhile get their
        # turn between its steps (twenty steps in one callback left a controller that
        # answers every step further behind with each poll)
        self.policy = StepPolicy(mode=p['mode'], command_timeout=p['command_timeout'],
                                 hold_timeout=p['hold_timeout'],
                                 start_timeout=p['start_timeout'],
                                 brake_damping=p['brake_damping'], catch_up=REALTIME_CATCH_UP,
                                 reader_lead=round(p['reader_lead'] / self.scenario.control_dt))
        self.stepper = Lockstep(self.sim, self.policy, on_step=self._on_step,
                                acknowledged=self._acknowledged)
        self.joint_names = self.robot.joint_names
        self.frames = contract.prefixed(contract.DEFAULT_FRAMES, p['frame_prefix'])
        self.exit_code = ExitCode.OK
        self.finished = False
        self.message_rejected: dict[str, int] = {}
        self._created = time.monotonic()
        self._discovered: float | None = None
        self._wall_start: float | None = None
        self._next_marker_ns = 0
        self._next_diagnostics_ns = 0
        self.backpressure = 0  # publishes retried because a reader was behind
        self.published = Counter()  # measurement messages by sensor
        self._safe_reported = False

        # the scenario's streams: its navigation on target/odom, or target/pose (pose only)
        self._msgs = {topic: MEASUREMENT_TYPES[topic]()
                      for topic in contract.topics_of(self.scenario.streams)}
        qos = profile(contract.MEASUREMENT_QOS)
        self.pubs = {topic: self.create_publisher(type(msg), topic, qos)
                     for topic, msg in self._msgs.items()}
        # what the sim publishes every step, serialised once and its numbers rewritten
        # (wire.py: rclpy publishes bytes as they are, a message it converts field by field)
        self._sensor_wires = SensorWires(self.joint_names, self._msgs, self.frames)
        self._clock_wire = Wire(Clock(), stamp='clock')
        self._contact_wire = WrenchWire(WrenchStamped(),
                                        p['frame_prefix'] + contract.TOOL_FRAME)
        self.clock_pub = self.create_publisher(Clock, contract.CLOCK,
                                               profile(contract.CLOCK_QOS))
        self.contact_pub = self.create_publisher(WrenchStamped, contract.SIM_CONTACT, qos)
        self.marker_pub = self.create_publisher(MarkerArray, contract.SIM_MARKERS, qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.tf_pub = (self.create_publisher(TFMessage, contract.TF_TOPIC.name,
                                             profile(contract.TF_TOPIC.qos))
                       if TFMessage is not None else None)
        latched = profile(contract.LATCHED_QOS)
        self.truth_pub = self.create_publisher(InertiaStamped, contract.TARGET_TRUTH, latched)
        self.description_pub = self.create_publisher(String, contract.ROBOT_DESCRIPTION,
                                                     latched)
        commands = profile(contract.REALTIME_COMMAND_READER_QOS if self.policy.mode == 'realtime'
                           else contract.COMMAND_QOS)
        self.command_subs = (
            self.create_subscription(JointState, contract.JOINT_COMMAND,
                                     self._on_joint_command, commands),
            self.create_subscription(WrenchStamped, contract.WRENCH_COMMAND,
                                     self._on_wrench_command, commands))
        self.ending: dict = {'ending': 'duration', 'reason': ''}
        self._release_time: float | None = None
        self.create_subscription(DiagnosticArray, contract.CONTROLLER_ENDING, self._on_ending,
                                 profile(contract.LATCHED_QOS))
        # the keep-all writers whose readers the run's result depends on (lockstep flow
        # control, and the drain at the end of a run)
        self._flow_pubs = (*self.pubs.values(), self.clock_pub, self.contact_pub,
                           self.marker_pub, *((self.tf_pub,) if self.tf_pub else ()))
        self._publish_static()
        period = (self.scenario.control_dt / REALTIME_CATCH_UP if self.policy.mode == 'realtime'
                  else self.policy.poll_period)
        self.timer = self.create_timer(period, self._on_timer, clock=STEADY)
        # the loop's threads ahead of the rest of the machine (realtime.py). Without that a
        # realtime sim's stepping timer overruns on a busy machine, and the commands that came
        # in meanwhile must still get their turn before it runs again: the fair-turn executor
        # (node_tools._executor); with it, the events executor's cheaper turns
        self.scheduling = use_realtime(p['realtime_priority'])
        self.fair_turns = self.policy.mode == 'realtime' and not self.scheduling.applied
        log_scheduling(self, self.scheduling)
        self.get_logger().info(
            f'scenario {self.scenario.name}: {self.scenario.duration} s, '
            f'{self.policy.mode} mode, waiting for the graph')

    # ------------------------------------------------------------------ start-up
    def _publish_static(self) -> None:
        truth = InertiaStamped()
        t = self.sim.truth
        fill_inertia(truth, 0, t.mass, t.com, t.inertia, self.frames.target)
        self.truth_pub.publish(truth)
        self.description_pub.publish(String(data=self.description))

    def _graph_ready(self) -> bool:
        wanted = self.params['wait_for_subscribers']
        others = self.params['wait_for_all_readers']
        return (all(self.pubs[t].get_subscription_count() >= wanted for t in self.pubs)
                and all(p.get_subscription_count() >= others
                        for p in (self.clock_pub, self.contact_pub, self.marker_pub))
                and all(sub.get_publisher_count() >= 1 for sub in self.command_subs))

    def _on_timer(self) -> None:
        if self.stepper.state == 'waiting':
            self._wait_for_graph(time.monotonic())
        else:
            self.stepper.poll()
            self._check_end()

    def _wait_for_graph(self, now: float) -> None:
        if not self._graph_ready():
            self._discovered = None
            timeout = self.params['start_timeout']
            if timeout and now - self._created > timeout:
                self.get_logger().error(f'no controller found within {timeout} s')
                self.exit_code, self.finished = ExitCode.NO_PEER, True
            return
        if self._discovered is None:
            self._discovered = now
        if now - self._discovered < self.params['start_delay']:
            return
        # step 0 began at this callback's tick, however late the callback runs (the timer's
        # ticks are the step boundaries and the half periods): the next tick less the period
        now = time.monotonic()
        self._wall_start = min(now, now - (self.timer.timer_period_ns
                                           - self.timer.time_until_next_call()) / 1e9)
        self._publish_step(self.stepper.start(at=self._wall_start))

    def _acknowledged(self) -> bool:
        """Whether every reliable reader has acknowledged everything the sim published (a
        question to the middleware, answered at once)."""
        return all(pub.wait_for_all_acked(NOW) for pub in self._flow_pubs)

    # ------------------------------------------------------------------ commands
    def _reject(self, reason: str, detail: str) -> None:
        self.message_rejected[reason] = self.message_rejected.get(reason, 0) + 1
        self.get_logger().warn(f'command rejected: {detail}', throttle_duration_sec=2.0)

    def _offer(self, stamp: int, part: str, value: np.ndarray) -> None:
        reason = self.stepper.offer(stamp, part, value)
        if reason is not None:
            self.get_logger().warn(f'command rejected: {reason} {part} command stamped '
                                   f'{stamp} ns (now {self.sim.time_ns} ns)',
                                   throttle_duration_sec=2.0)
        self._check_end()

    def _on_joint_command(self, msg: JointState) -> None:
        try:
            stamp, torque = joint_command_from_message(msg, self.joint_names)
        except MessageError as exc:
            self._reject(exc.reason, str(exc))
            return
        self._offer(stamp, 'joint', torque)

    def _on_wrench_command(self, msg: WrenchStamped) -> None:
        try:
            stamp, wrench = wrench_command_from_message(msg, self.frames.base)
        except MessageError as exc:
            self._reject(exc.reason, str(exc))
            return
        self._offer(stamp, 'wrench', wrench)

    def _on_ending(self, msg: DiagnosticArray) -> None:
        """The controller is done at the stamp of the message: the run ends there."""
        try:
            ending = Ending.from_values(values_of(msg, '') or {})
            if ending.ending not in ENDINGS:
                raise StatusError(f'ending: {ending.ending!r} is not one of {ENDINGS}')
        except StatusError as exc:
            self._reject('malformed', f'controller ending: {exc}')
            return
        self.ending = {'ending': ending.ending, 'reason': ending.reason}
        self._release_time = ending.release_time
        self.stepper.end_at(join(msg.header.stamp.sec, msg.header.stamp.nanosec))
        self._check_end()

    # ------------------------------------------------------------------ publishing
    def _on_step(self, _command: Command, readings: list | None) -> None:
        """A period was integrated: its contact wrench, then the new step's messages."""
        sim = self.sim
        if self.stepper.state != 'diverged':
            contact = self._contact_wire.serialized(sim.time_ns, sim.contact_wrench_tool())
            self.backpressure += publish_reliably(self.contact_pub, contact)
        if readings is not None:
            self._publish_step(readings)

    def _publish_step(self, readings: list) -> None:
        """/clock of the step, then the sensor messages published at it (each stamped with
        the time it measured, by the scenario's sensor rates and latencies)."""
        ns = self.sim.time_ns
        self._clock_wire.stamp(ns)
        self.backpressure += publish_reliably(self.clock_pub, self._clock_wire.data())
        for reading in readings:
            self.backpressure += publish_reliably(
                self.pubs[contract.SENSOR_TOPICS[reading.sensor]],
                self._sensor_wires.serialized(reading))
            self.published[reading.sensor] += 1
        tf = tf_message(readings, TFMessage, self.frames) if self.tf_pub is not None else None
        if tf is not None:
            self.backpressure += publish_reliably(self.tf_pub, tf)
        period = self.params['marker_period']
        if period > 0 and ns >= self._next_marker_ns:
            self._next_marker_ns = ns + to_ns(period)
            self._publish_markers(ns)
        if ns >= self._next_diagnostics_ns:
            self._next_diagnostics_ns = ns + to_ns(self.params['diagnostics_period'])
            self._publish_diagnostics()

    def _publish_markers(self, ns: int) -> None:
        sample = self.sim.last_contact
        markers = sim_markers(ns, self.sim.target_placement(), self.scenario.target.size,
                              self.sim.fingertip_positions(), self.sim.fingertip_radius,
                              sample.points, sample.forces, self.frames.world)
        self.backpressure += publish_reliably(self.marker_pub, markers)

    def _check_end(self) -> None:
        """Log, report and leave once the stepper has ended (done, diverged, no answer);
        report the safe state once when it is entered."""
        stepper = self.stepper
        if stepper.state == 'safe' and not self._safe_reported:
            self._safe_reported = True
            self.get_logger().error(stepper.failure)
            self._publish_diagnostics()
        if not stepper.ended or self.finished:
            return
        if self.policy.reader_lead and self.policy.mode == 'lockstep' and \
                not self._acknowledged():
            return  # every step reaches its readers before the sim leaves (polled again)
        if stepper.state == 'done' and self.ending['ending'] == 'duration':
            self.ending['reason'] = f'ran the {self.scenario.duration} s of the scenario'
        self._publish_diagnostics()  # the final state, with the ending
        if stepper.state == 'done':
            self.get_logger().info(
                f'scenario done at t = {self.sim.time:.3f} s ({self.ending["ending"]}): '
                f'{stepper.deadline_misses} deadline misses, {self.sim.monitor.impacts} '
                'impacts')
            self.finished = self.params['exit_when_done']
            return
        self.get_logger().error(f'simulation stopped: {stepper.failure}')
        self.exit_code, self.finished = EXIT[stepper.state], True

    def record(self) -> SimStatus:
        """The sim's state as the typed record others decode (status.py)."""
        sim, stepper = self.sim, self.stepper
        # from step 0 (realtime: the boundary before the first steps, after the handshake)
        wall = time.monotonic() - self.stepper.started_at if self._wall_start else 0.0
        monitor = sim.monitor
        return SimStatus(
            state=stepper.state, mode=self.policy.mode, noise=self.scenario.noise,
            scenario=self.scenario.name, sim_time=sim.time, step=sim.step_index,
            steps=self.scenario.steps, deadline_misses=stepper.deadline_misses,
            reader_waits=stepper.reader_waits,
            real_time_factor=sim.time / wall if wall > 0 else 0.0,
            # CLOCK_MONOTONIC of this host, s: to set beside the host's own records
            miss_times=tuple(stepper.miss_times),
            published={sensor: self.published[sensor] for sensor in self.scenario.streams},
            contact=ContactSummary(monitor.impacts, monitor.separations,
                                   monitor.separations_after_settle(self._release_time),
                                   float(monitor.min_distance)),
            ending=self.ending['ending'], ending_reason=self.ending['reason'])

    def status(self) -> dict:
        """The diagnostics' values: the record, and what only people read."""
        stepper = self.stepper
        rejected = dict(stepper.rejected)
        for reason, count in self.message_rejected.items():
            rejected[reason] = rejected.get(reason, 0) + count
        return {**self.record().to_values(), 'overruns': stepper.overruns,
                **{f'round_trip_{k}_ms': v for k, v in stepper.round_trip_ms().items()},
                **{f'lag_{k}_ms': v for k, v in stepper.lag_ms().items()},
                'backpressure_retries': self.backpressure,
                'scheduling': str(self.scheduling),
                'fingertip_distance': self.sim.period_min_distance,
                'safe_since': stepper.safe_since if stepper.safe_since is not None else '',
                **{f'rejected_{k}': v for k, v in sorted(rejected.items())}}

    def _publish_diagnostics(self) -> None:
        stepper = self.stepper
        if stepper.state in ('diverged', 'no_controller'):
            level, message = ERROR, stepper.failure
        elif stepper.state == 'safe':
            level, message = ERROR, 'safe state: controller silent'
        elif stepper.deadline_misses:
            level, message = WARN, f'{stepper.deadline_misses} deadline misses'
        else:
            level, message = OK, stepper.state
        self.diag_pub.publish(diagnostic_array(self.sim.time_ns, self.get_fully_qualified_name(),
                                               'space_id_sim', level, message, self.status()))


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args, until=lambda node: node.finished)


__all__ = ['SimNode', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
