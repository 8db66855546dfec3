"""sim_node: the simulator core on the graph. Owns time (/clock), publishes the measurements
of DESIGN.md, applies the commands.

`lockstep` (default): publish the measurements of step k, wait for both commands stamped
with step k (after `command_timeout` s of wall time the last command is held and a
deadline miss counted), integrate to step k + 1. The controller's first answer completes
the start handshake: it is awaited for up to `start_timeout` s, not `command_timeout`.
`realtime`: step at wall-clock rate with a zero-order hold of the latest command. A
controller silent for `hold_timeout` s of simulated time puts the robot in a safe state
(arm joints braked, base thrusters off).
"""

import time

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from space_id_common import contract
from space_id_common.conversions import (
    MessageError,
    fill_inertia,
    fill_wrench,
    joint_command_from_message,
    measurement_messages,
    wrench_command_from_message,
)
from space_id_common.diagnostics import ERROR, OK, WARN, diagnostic_array
from space_id_common.markers import sim_markers
from space_id_common.measurements import Command
from space_id_common.node_tools import (
    STEADY,
    Param,
    declare,
    publish_reliably,
    run,
    scenario_from_parameter,
)
from space_id_common.robot import load_robot_model, urdf_path
from space_id_common.timebase import split, to_ns
from space_id_sim.simulator import DivergenceError, Simulator

SETTLE_WINDOW = 5.0  # s after the first contact (as the in-process loop counts)

PARAMS = (
    Param('scenario', 'paper_cube', 'scenario YAML: a path, or a name under config/scenarios'),
    Param('mode', 'lockstep', 'lockstep: wait for both commands of every step; realtime: '
          'wall-clock rate, zero-order hold', choices=('lockstep', 'realtime')),
    Param('command_timeout', 1.0, 'lockstep: wall seconds to wait for the commands of a '
          'step before holding the last one (a deadline miss)', low=0.001),
    Param('hold_timeout', 0.25, 'simulated seconds a held command is kept before the safe '
          'state', low=0.0),
    Param('start_delay', 0.5, 'wall seconds between discovering the graph and step 0 (lets '
          'every reliable reader match)', low=0.0),
    Param('wait_for_subscribers', 1, 'readers of joint_states to wait for before step 0 '
          '(controller, estimator, recorder)', low=0),
    Param('start_timeout', 60.0, 'wall seconds to wait for the graph, then for the first '
          'command of the controller; 0: forever', low=0.0),
    Param('wait_for_all_readers', 0, 'readers of /clock, sim/contact and sim/markers too '
          '(a recorder) to wait for before step 0', low=0),
    Param('marker_period', 0.1, 'simulated seconds between marker arrays; 0: none', low=0.0),
    Param('diagnostics_period', 1.0, 'simulated seconds between diagnostics', low=0.01),
    Param('brake_damping', 2000.0, 'N m s/rad of the arm joint brakes in the safe state',
          low=0.0),
    Param('exit_when_done', True, 'leave once the scenario has run to its end'),
    Param('max_penetration', 0.01, 'm: a deeper contact stops the simulation as diverged',
          low=1e-6),
)


CATCH_UP = 20  # realtime: most steps one late tick takes


class SimNode(Node):
    """Thin ROS wrapper around space_id_sim.Simulator."""

    def __init__(self) -> None:
        super().__init__('sim')
        self.params = declare(self, PARAMS)
        self.scenario = scenario_from_parameter(self.params['scenario'])
        self.robot = load_robot_model()
        self.sim = Simulator(self.scenario, self.robot,
                             max_penetration=self.params['max_penetration'])
        self.joint_names = self.robot.joint_names
        self.exit_code = 0
        self.finished = False
        self.state = 'waiting'  # waiting | running | safe | done | diverged
        self.failure = ''
        self.deadline_misses = 0
        self.rejected: dict[str, int] = {}
        self.safe_since: float | None = None
        self._commands: dict[int, dict] = {}
        self._held = Command(0, 0.0, np.zeros(6), np.zeros(6))
        self._held_since_ns: int | None = None
        self._answered = False  # the controller's first commands have arrived
        self._published_at = 0.0
        self._created = time.monotonic()
        self._discovered: float | None = None
        self._next_marker_ns = 0
        self._next_diagnostics_ns = 0
        self._wall_start = None
        self.overruns = 0
        self.backpressure = 0  # publishes retried because a reader was behind

        self._msgs = {contract.JOINT_STATES: JointState(), contract.BASE_ODOM: Odometry(),
                      contract.BASE_WRENCH: WrenchStamped(),
                      contract.TARGET_ODOM: Odometry()}
        qos = contract.MEASUREMENT_QOS
        self.pubs = {topic: self.create_publisher(type(msg), topic, qos)
                     for topic, msg in self._msgs.items()}
        self.clock_pub = self.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
        self.contact_pub = self.create_publisher(WrenchStamped, contract.SIM_CONTACT, qos)
        self.marker_pub = self.create_publisher(MarkerArray, contract.SIM_MARKERS, qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              contract.DIAGNOSTICS_QOS)
        latched = contract.LATCHED_QOS
        self.truth_pub = self.create_publisher(InertiaStamped, contract.TARGET_TRUTH, latched)
        self.description_pub = self.create_publisher(String, contract.ROBOT_DESCRIPTION,
                                                     latched)
        self.command_subs = (
            self.create_subscription(JointState, contract.JOINT_COMMAND,
                                     self._on_joint_command, contract.COMMAND_QOS),
            self.create_subscription(WrenchStamped, contract.WRENCH_COMMAND,
                                     self._on_wrench_command, contract.COMMAND_QOS))
        self._publish_static()
        period = self.scenario.control_dt if self.params['mode'] == 'realtime' else 0.005
        self.timer = self.create_timer(period, self._on_timer, clock=STEADY)
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self.scenario.duration} s, "
            f"{self.params['mode']} mode, waiting for the graph")

    # ------------------------------------------------------------------ start-up
    def _publish_static(self) -> None:
        truth = InertiaStamped()
        t = self.sim.truth
        fill_inertia(truth, 0, t.mass, t.com, t.inertia)
        self.truth_pub.publish(truth)
        self.description_pub.publish(String(data=urdf_path().read_text()))

    def _graph_ready(self) -> bool:
        wanted = self.params['wait_for_subscribers']
        others = self.params['wait_for_all_readers']
        return (all(self.pubs[t].get_subscription_count() >= wanted for t in self.pubs)
                and all(p.get_subscription_count() >= others
                        for p in (self.clock_pub, self.contact_pub, self.marker_pub))
                and all(sub.get_publisher_count() >= 1 for sub in self.command_subs))

    def _on_timer(self) -> None:
        now = time.monotonic()
        if self.state == 'waiting':
            if not self._graph_ready():
                self._discovered = None
                timeout = self.params['start_timeout']
                if timeout and now - self._created > timeout:
                    self.get_logger().error(f'no controller found within {timeout} s')
                    self.exit_code, self.finished = 4, True
                return
            if self._discovered is None:
                self._discovered = now
            if now - self._discovered < self.params['start_delay']:
                return
            self.state = 'running'
            self._wall_start = now
            self._publish_step()
            return
        if self.state in ('done', 'diverged'):
            return
        if self.params['mode'] == 'realtime':
            self._realtime_tick(now)
        elif self.state == 'safe':
            self._advance(self._safe_command())
        elif self._held_since_ns is not None or \
                now - self._published_at > self.params['command_timeout']:
            # once a deadline has been missed, the held command runs at the timer's pace
            # until an answer comes back or the hold times out
            if self._answered:
                self._miss()
            else:
                self._await_first_answer(now)

    # ------------------------------------------------------------------ commands
    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warn(f'command rejected: {detail}', throttle_duration_sec=2.0)

    def _store(self, stamp: int, key: str, value: np.ndarray) -> None:
        if stamp < self.sim.time_ns:
            self._reject('stale', f'{key} stamped {stamp} ns, now {self.sim.time_ns} ns')
            return
        entry = self._commands.setdefault(stamp, {})
        if key in entry:
            self._reject('duplicate', f'second {key} for {stamp} ns')
            return
        entry[key] = value
        if len(self._commands) > 100:  # commands for steps that never come: bounded
            del self._commands[min(self._commands)]
        if (self.state == 'running' and self.params['mode'] == 'lockstep'
                and stamp == self.sim.time_ns and len(entry) == 2):
            self._apply_answer()

    def _on_joint_command(self, msg: JointState) -> None:
        try:
            stamp, torque = joint_command_from_message(msg, self.joint_names)
        except MessageError as exc:
            self._reject(exc.reason, str(exc))
            return
        self._store(stamp, 'joint', torque)

    def _on_wrench_command(self, msg: WrenchStamped) -> None:
        try:
            stamp, wrench = wrench_command_from_message(msg)
        except MessageError as exc:
            self._reject(exc.reason, str(exc))
            return
        self._store(stamp, 'wrench', wrench)

    def _apply_answer(self) -> None:
        entry = self._commands.pop(self.sim.time_ns)
        for stamp in [s for s in self._commands if s < self.sim.time_ns]:
            del self._commands[stamp]
        self._held = Command(self.sim.step_index, self.sim.time, entry['joint'],
                             entry['wrench'])
        self._held_since_ns = None
        self._answered = True
        self._advance(self._held)

    def _await_first_answer(self, now: float) -> None:
        """Lockstep start: no command to hold yet, so a slow first answer (a controller
        still matching its readers on a loaded machine) is waited for, not a deadline miss."""
        timeout = self.params['start_timeout']
        if timeout and now - self._wall_start > timeout:
            self.get_logger().error(f'no command from the controller within {timeout} s '
                                    'of the first measurements')
            self.exit_code, self.finished = 4, True

    def _miss(self) -> None:
        """No answer in time: hold the last command, or brake once held too long."""
        self.deadline_misses += 1
        if self._held_since_ns is None:
            self._held_since_ns = self.sim.time_ns
        held = (self.sim.time_ns - self._held_since_ns) / 1e9
        if held >= self.params['hold_timeout']:
            self.state = 'safe'
            self.safe_since = self.sim.time
            self.get_logger().error(
                f'controller silent for {held:.3f} s of simulated time: safe state at '
                f't = {self.sim.time:.3f} s (arm joints braked, base thrusters off)')
            self._advance(self._safe_command())
            return
        self._advance(self._held)

    def _safe_command(self) -> Command:
        v = self.sim.world.v[self.robot.arm_v_index]
        limit = self.robot.model.effortLimit[self.robot.arm_v_index]
        torque = np.clip(-self.params['brake_damping'] * v, -limit, limit)
        return Command(self.sim.step_index, self.sim.time, torque, np.zeros(6))

    def _realtime_tick(self, now: float) -> None:
        """Advance to the step wall-clock time has reached, holding the latest command: a
        tick that comes late takes the steps it missed (up to CATCH_UP per tick, so the
        commands that answer them still get a turn), so simulated time keeps to wall time."""
        due = int((now - self._wall_start) / self.scenario.control_dt)
        if due > self.sim.step_index + 1:
            self.overruns += 1
        for _ in range(min(due - self.sim.step_index, CATCH_UP)):
            if self.state == 'safe':
                self._advance(self._safe_command())
            elif len(self._commands.get(self.sim.time_ns, {})) == 2:
                self._apply_answer()
            else:
                self._miss()
            if self.state in ('done', 'diverged'):
                return

    # ------------------------------------------------------------------ stepping
    def _advance(self, command: Command) -> None:
        sim = self.sim
        sim.apply(command)
        try:
            sim.advance()
        except DivergenceError as exc:
            self.state, self.failure = 'diverged', str(exc)
            self.get_logger().error(f'simulation stopped: {exc}')
            self._publish_diagnostics()
            self.exit_code, self.finished = 5, True
            return
        contact = WrenchStamped()
        fill_wrench(contact, sim.time_ns, contract.TOOL_FRAME, sim.contact_wrench_tool())
        self.backpressure += publish_reliably(self.contact_pub, contact)
        if sim.done:
            self._finish()
            return
        self._publish_step()

    def _publish_step(self) -> None:
        sim = self.sim
        ns = sim.time_ns
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = split(ns)
        self.backpressure += publish_reliably(self.clock_pub, clock)
        m = sim.measure()
        measurement_messages(m, ns, self.joint_names, self._msgs)
        for topic, msg in self._msgs.items():
            self.backpressure += publish_reliably(self.pubs[topic], msg)
        self._published_at = time.monotonic()
        period = self.params['marker_period']
        if period > 0 and ns >= self._next_marker_ns:
            self._next_marker_ns = ns + to_ns(period)
            self._publish_markers(ns, m)
        if ns >= self._next_diagnostics_ns:
            self._next_diagnostics_ns = ns + to_ns(self.params['diagnostics_period'])
            self._publish_diagnostics()

    def _publish_markers(self, ns: int, m) -> None:
        world = self.sim.world
        target = pin.XYZQUATToSE3(np.concatenate([m.target_position, m.target_orientation]))
        model, data = world.model, world.data
        pin.framesForwardKinematics(model, data, world.q)
        tips = np.array([data.oMf[f].translation for f in self.robot.fingertip_frames])
        radius = float(self.robot.spheres.radius[self.robot.spheres.is_fingertip][0])
        sample = self.sim.last_contact
        markers = sim_markers(ns, target, self.scenario.target.size, tips, radius,
                              sample.points, sample.forces)
        self.backpressure += publish_reliably(self.marker_pub, markers)

    def status(self) -> dict:
        sim = self.sim
        wall = time.monotonic() - self._wall_start if self._wall_start else 0.0
        return {'state': self.state, 'mode': self.params['mode'], 'noise': self.scenario.noise,
                'scenario':
                self.scenario.name, 'sim_time': sim.time, 'step': sim.step_index,
                'steps': self.scenario.steps, 'deadline_misses': self.deadline_misses,
                'overruns': self.overruns, 'backpressure_retries': self.backpressure,
                'real_time_factor': sim.time / wall if wall > 0 else 0.0,
                'impacts': sim.monitor.impacts, 'separations': sim.monitor.separations,
                'separations_after_settle': self._separations_after_settle(),
                'min_distance': sim.monitor.min_distance,
                'fingertip_distance': sim.period_min_distance,
                'safe_since': self.safe_since if self.safe_since is not None else '',
                **{f'rejected_{k}': v for k, v in sorted(self.rejected.items())}}

    def _separations_after_settle(self) -> int:
        first = self.sim.monitor.first_contact_time
        return 0 if first is None else self.sim.monitor.separations_after(first + SETTLE_WINDOW)

    def _publish_diagnostics(self) -> None:
        if self.state == 'diverged':
            level, message = ERROR, self.failure
        elif self.state == 'safe':
            level, message = ERROR, 'safe state: controller silent'
        elif self.deadline_misses:
            level, message = WARN, f'{self.deadline_misses} deadline misses'
        else:
            level, message = OK, self.state
        self.diag_pub.publish(diagnostic_array(self.sim.time_ns, self.get_fully_qualified_name(),
                                               'space_id_sim', level, message, self.status()))

    def _finish(self) -> None:
        self.state = 'done'
        self._publish_diagnostics()
        self.get_logger().info(
            f'scenario done at t = {self.sim.time:.3f} s: {self.deadline_misses} deadline '
            f'misses, {self.sim.monitor.impacts} impacts')
        if self.params['exit_when_done']:
            self.finished = True


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args, until=lambda node: node.finished)


__all__ = ['SimNode', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
