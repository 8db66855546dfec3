"""The simulator core: scenario in, measurements out, commands applied with zero-order hold."""

import heapq
import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from space_id_common.measurements import (
    Command,
    Measurement,
    TargetTruth,
    readings_of,
)
from space_id_common.noise import PRESETS
from space_id_common.placement import initial_target_state
from space_id_common.robot import RobotModel, load_robot_model
from space_id_common.scenario import Scenario
from space_id_common.schedule import SensorSchedule
from space_id_common.target import target_inertia
from space_id_common.timebase import to_ns, to_seconds
from space_id_sim.contact import ContactLaw
from space_id_sim.sensors import ActuationModel, SensorModel
from space_id_sim.world import ContactSample, World

SEPARATION_DISTANCE = 1e-3  # m: the design's separation threshold
SETTLE_WINDOW = 5.0  # s after the first contact: separations later than this count
MAX_PENETRATION = 0.01  # m: deeper than this, the contact model (and the run) is not credible


class DivergenceError(RuntimeError):
    """The physics produced a non-finite state or an implausible penetration; the message
    names the step, the bodies and the value."""


@dataclass
class ContactMonitor:
    """Counts impacts and separations from the fingertip-target signed distance.

    An impact is the distance reaching <= 0 while apart; a separation is the distance rising
    above +1 mm after it has been <= 0 (docs/design.md).
    """

    impacts: int = 0
    separations: int = 0
    in_contact: bool = False
    min_distance: float = np.inf
    first_contact_time: float | None = None
    impact_times: list[float] = field(default_factory=list)
    separation_times: list[float] = field(default_factory=list)

    def update(self, distance: float, time: float) -> None:
        self.min_distance = min(self.min_distance, distance)
        if not self.in_contact and distance <= 0.0:
            self.in_contact = True
            self.impacts += 1
            self.impact_times.append(time)
            if self.first_contact_time is None:
                self.first_contact_time = time
        elif self.in_contact and distance > SEPARATION_DISTANCE:
            self.in_contact = False
            self.separations += 1
            self.separation_times.append(time)

    def separations_after(self, time: float) -> int:
        """Separations strictly after `time`."""
        return sum(1 for t in self.separation_times if t > time)

    @property
    def settle_time(self) -> float | None:
        """SETTLE_WINDOW after the first contact (None before it)."""
        first = self.first_contact_time
        return None if first is None else first + SETTLE_WINDOW

    def separations_after_settle(self, until: float | None = None) -> int:
        """Separations once the first contact has had SETTLE_WINDOW to settle, and before
        `until` (a release: the separation it makes is the point of it)."""
        settle = self.settle_time
        if settle is None:
            return 0
        return sum(1 for t in self.separation_times
                   if t > settle and (until is None or t < until))


class Simulator:
    """Robot + target world driven at the control period by commands, measured with noise."""

    def __init__(self, scenario: Scenario, robot: RobotModel | None = None,
                 integrator: str = 'midpoint', max_penetration: float = MAX_PENETRATION,
                 keep_truth: bool = False) -> None:
        self.scenario = scenario
        self.max_penetration = max_penetration
        self.robot = robot or load_robot_model()
        spec = scenario.target
        self.truth = TargetTruth.of(spec)
        c = scenario.contact
        self.world = World(
            self.robot,
            target_inertia(spec.mass, spec.com, spec.inertia),
            spec.size,
            ContactLaw(c.stiffness, c.damping, c.exponent, c.friction, c.slip_speed),
            integrator,
        )
        q0 = self.robot.start_configuration()
        q_target, v_target = initial_target_state(scenario, self.robot, q0)
        self.world.set_state(q0, np.zeros(self.robot.model.nv), q_target, v_target)
        joints = len(self.robot.arm_v_index)
        # pose-only navigation (scenario sensors: target_pose) measures no twist
        twist = scenario.navigation == 'target_odom'
        self.sensors = SensorModel(PRESETS[scenario.noise], scenario.seed, joints, twist)
        self.actuators = ActuationModel(PRESETS[scenario.noise], scenario.seed)
        self._truth_sensors = SensorModel(PRESETS['none'], 0, joints, twist)
        self.monitor = ContactMonitor()
        self.step_index = 0
        self.period_ns = to_ns(scenario.control_dt)
        self.joint_torque = np.zeros(len(self.robot.arm_v_index))
        self._brake_data = self.robot.model.createData()  # the brake law's (physics' untouched)
        self.base_wrench = np.zeros(6)
        self._applied_torque = np.zeros_like(self.joint_torque)
        self._applied_wrench = np.zeros(6)
        # the sensor streams: what acted over the last periods (a sensor's effort and wrench
        # are means over its own period), the samples waiting for their publication time
        self.schedule = SensorSchedule(scenario)
        self.keep_truth = keep_truth  # also the noise-free readings (an experiment's bound)
        self._acting: deque = deque()  # (start ns, end ns, joint torque, base wrench)
        self._longest_ns = max(s.period_ns for s in self.schedule.streams.values())
        self._queue: list = []  # heap of (publish ns, merge key, reading, truth reading)
        self._snapshot: Measurement | None = None
        self.last_contact: ContactSample = self.world.evaluate_contact()
        self.monitor.update(self.last_contact.fingertip_distance, 0.0)
        self.period_min_distance = self.last_contact.fingertip_distance
        self._sample(0, (self.world.q, self.world.v, self.world.q_target,
                         self.world.v_target))

    @property
    def time(self) -> float:
        return to_seconds(self.step_index * self.period_ns)

    @property
    def time_ns(self) -> int:
        return self.step_index * self.period_ns

    @property
    def done(self) -> bool:
        return self.step_index >= self.scenario.steps

    @property
    def arm_dof(self) -> int:
        return len(self.robot.arm_v_index)

    @property
    def arm_torque_limit(self) -> np.ndarray:
        """The arm joints' effort limits (URDF), N m."""
        return self.robot.model.effortLimit[self.robot.arm_v_index]

    def arm_joint_velocity(self) -> np.ndarray:
        """The true arm joint rates (what a joint brake acts on)."""
        return self.world.v[self.robot.arm_v_index]

    def brake_torque(self, damping: float) -> np.ndarray:
        """Viscous joint brakes of `damping` N m s/rad, implicit over the control period:
        tau = -b (I + dt A b)^-1 v, A the arm block of the inverse mass matrix (free base).
        Held over a period, the explicit -b v would reverse a light wrist joint every step
        and grow (b dt A >> 2); this one brings every rate towards zero without reversing
        it, and is -b v where b dt A is small. Within the URDF's torque limits."""
        model, arm = self.robot.model, self.robot.arm_v_index
        mass = pin.crba(model, self._brake_data, self.world.q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        a = np.linalg.inv(mass)[np.ix_(arm, arm)]
        gain = np.eye(len(arm)) + self.scenario.control_dt * damping * a
        torque = -damping * np.linalg.solve(gain, self.arm_joint_velocity())
        return np.clip(torque, -self.arm_torque_limit, self.arm_torque_limit)

    def measure(self) -> Measurement:
        """The noisy measurements of every sensor at the current step, when every sensor
        sampled at it (the default streams); the graph carries them as `readings`."""
        if self._snapshot is None or self._snapshot.stamp != self.time:
            raise RuntimeError(f'not every sensor sampled at t = {self.time} s (scenario '
                               'sensors): take the readings instead')
        return self._snapshot

    def readings(self) -> list:
        """The sensor messages published at the current step (their stamps and latencies
        by the scenario's sensors), in merge order; with `keep_truth`, (noisy, truth)
        pairs."""
        out = []
        while self._queue and self._queue[0][0] <= self.time_ns:
            _, _, reading, truth = heapq.heappop(self._queue)
            out.append((reading, truth) if self.keep_truth else reading)
        return out

    def _acting_mean(self, stamp_ns: int, period_ns: int, index: int) -> np.ndarray:
        """What acted (joint torques: 2, base wrench: 3) averaged over the period ending at
        `stamp_ns` (zero before the start)."""
        start = stamp_ns - period_ns
        if self._acting and self._acting[-1][:2] == (start, stamp_ns):
            return self._acting[-1][index]  # one control period, held (the default streams)
        parts = [(min(end, stamp_ns) - max(begin, start), piece[index])
                 for piece in self._acting for begin, end in (piece[:2],)
                 if min(end, stamp_ns) > max(begin, start)]
        if len(parts) == 1 and parts[0][0] == period_ns:
            return parts[0][1]  # held over the whole period (the default streams): itself
        total = np.zeros(self.arm_dof if index == 2 else 6)
        for span, value in parts:
            total = total + span * value
        return total / period_ns

    def _sample(self, stamp_ns: int, state: tuple) -> None:
        """The sensors that sample at `stamp_ns`, measured at the world state of then."""
        sensors = self.schedule.samples_at(stamp_ns)
        if not sensors:
            return
        q, v, q_target, v_target = state
        streams = self.schedule.streams
        torque = self._acting_mean(stamp_ns, streams['joint_states'].period_ns, 2)
        wrench = self._acting_mean(stamp_ns, streams['base_wrench'].period_ns, 3)
        args = (stamp_ns // self.period_ns, to_seconds(stamp_ns), q, v, torque, wrench,
                q_target, v_target, self.robot.arm_q_index, self.robot.arm_v_index)
        m = self.sensors.measure(*args)
        self._snapshot = m if len(sensors) == len(self.schedule.sensors) else None
        truth = [None] * len(sensors)
        if self.keep_truth:
            clean = replace(self._truth_sensors.measure(*args),
                            target_pose_sigma=self.sensors.target_pose_sigma,
                            target_twist_sigma=self.sensors.target_twist_sigma)
            truth = readings_of(clean, stamp_ns, sensors)
        for reading, clean in zip(readings_of(m, stamp_ns, sensors), truth, strict=True):
            publish = self.schedule.publish_ns(reading.sensor, stamp_ns)
            heapq.heappush(self._queue, (publish, reading.key, reading, clean))

    def apply(self, command: Command) -> None:
        """Hold this command over the next control period; what acts over it is the
        command with the preset's actuation error."""
        self.joint_torque, self.base_wrench = self.actuators.act(command.joint_torque,
                                                                 command.base_wrench)

    def advance(self) -> None:
        """Integrate one control period with the held command; the sensors that sample in
        it measure the state of their instants."""
        tau = np.concatenate([self.base_wrench, np.zeros(self.robot.model.nv - 6)])
        tau[self.robot.arm_v_index] = self.joint_torque
        dt = self.scenario.physics_dt
        t0, start_ns = self.time, self.time_ns
        end_ns = start_ns + self.period_ns
        instants = self.schedule.instants_between(start_ns, end_ns)
        physics_ns = self.schedule.physics_ns
        inside = {(stamp - start_ns) // physics_ns for stamp in instants if stamp < end_ns}
        samples = self.world.advance(tau, dt, self.scenario.substeps, inside)
        self._check(samples, t0)
        self.period_min_distance = min(s.fingertip_distance for s in samples)
        for i, sample in enumerate(samples):
            self.monitor.update(sample.fingertip_distance,
                                t0 + (i + self.world.sample_offset) * dt)
        self.step_index += 1
        self.last_contact = samples[-1]
        self._applied_torque = self.joint_torque.copy()
        self._applied_wrench = self.base_wrench.copy()
        self._acting.append((start_ns, end_ns, self._applied_torque, self._applied_wrench))
        while self._acting and self._acting[0][1] <= end_ns - self._longest_ns:
            self._acting.popleft()
        w = self.world
        for stamp in instants:
            state = (w.q, w.v, w.q_target, w.v_target) if stamp == end_ns else \
                w.captured[(stamp - start_ns) // physics_ns]
            self._sample(stamp, state)

    def _check(self, samples, t0: float) -> None:
        """Stop at a non-finite state or a penetration deeper than `max_penetration`."""
        w = self.world
        states = (('robot configuration', w.q), ('robot velocity', w.v),
                  ('target configuration', w.q_target), ('target velocity', w.v_target))
        # a non-finite component makes its vector's square non-finite (so may a finite one
        # beyond 1e154, which the exact test below then clears): one test for the four
        squares = (float(w.q @ w.q) + float(w.v @ w.v) + float(w.q_target @ w.q_target)
                   + float(w.v_target @ w.v_target))
        if not math.isfinite(squares) and \
                not all(np.isfinite(values).all() for _, values in states):  # name what is not
            bad = []
            for body, values in states:
                index = np.flatnonzero(~np.isfinite(values))
                if index.size:
                    bad.append(f'{body} (component {int(index[0])} = {values[index[0]]})')
            raise DivergenceError(f'step {self.step_index} (t = {t0:.4f} s): non-finite '
                                  + ', '.join(bad))
        distances = np.concatenate([sample.distances for sample in samples])
        if not distances.size or -distances.min() <= self.max_penetration:
            return
        for i, sample in enumerate(samples):
            if sample.distances.size and -sample.distances.min() > self.max_penetration:
                k = int(np.argmin(sample.distances))
                name = self.robot.spheres.names[int(w._order[k])]
                raise DivergenceError(
                    f'step {self.step_index} (t = {t0 + (i + 1) * self.scenario.physics_dt:.4f}'
                    f' s): robot sphere {name} is {-sample.distances[k]:.4f} m inside the '
                    f'target (bound {self.max_penetration} m)')

    def contact_wrench_tool(self) -> np.ndarray:
        """True total contact wrench on the robot at the end of the last period: [f, tau] in
        the `tool` frame, about its origin (what /sim/contact publishes)."""
        model, data = self.world.model, self.world.data
        pin.framesForwardKinematics(model, data, self.world.q)
        tool = data.oMf[self.robot.tool_frame]
        sample = self.last_contact
        about_origin = pin.Force(sample.force, sample.torque)
        return tool.actInv(about_origin).vector

    def fingertip_positions(self) -> np.ndarray:
        """World positions of the four fingertip centres (markers)."""
        model, data = self.world.model, self.world.data
        pin.framesForwardKinematics(model, data, self.world.q)
        return np.array([data.oMf[f].translation for f in self.robot.fingertip_frames])

    @property
    def fingertip_radius(self) -> float:
        spheres = self.robot.spheres
        return float(spheres.radius[spheres.is_fingertip][0])

    def target_placement(self) -> pin.SE3:
        return self.world.target_placement()

    def momenta(self) -> tuple[np.ndarray, np.ndarray]:
        return self.world.momenta()
