"""The simulator core: scenario in, measurements out, commands applied with zero-order hold."""

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Command, Measurement, TargetTruth
from space_id_common.noise import PRESETS
from space_id_common.placement import initial_target_state
from space_id_common.robot import RobotModel, load_robot_model
from space_id_common.scenario import Scenario
from space_id_common.target import target_inertia
from space_id_common.timebase import to_ns, to_seconds
from space_id_sim.contact import ContactLaw
from space_id_sim.sensors import ActuationModel, SensorModel
from space_id_sim.world import ContactSample, World

SEPARATION_DISTANCE = 1e-3  # m: DESIGN.md's separation threshold
SETTLE_WINDOW = 5.0  # s after the first contact: separations later than this count
MAX_PENETRATION = 0.01  # m: deeper than this, the contact model (and the run) is not credible


class DivergenceError(RuntimeError):
    """The physics produced a non-finite state or an implausible penetration; the message
    names the step, the bodies and the value."""


@dataclass
class ContactMonitor:
    """Counts impacts and separations from the fingertip-target signed distance.

    An impact is the distance reaching <= 0 while apart; a separation is the distance rising
    above +1 mm after it has been <= 0 (DESIGN.md).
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
                 integrator: str = 'midpoint', max_penetration: float = MAX_PENETRATION) -> None:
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
        self.sensors = SensorModel(PRESETS[scenario.noise], scenario.seed)
        self.actuators = ActuationModel(PRESETS[scenario.noise], scenario.seed)
        self._truth_sensors = SensorModel(PRESETS['none'], 0)
        self.monitor = ContactMonitor()
        self.step_index = 0
        self.period_ns = to_ns(scenario.control_dt)
        self.joint_torque = np.zeros(len(self.robot.arm_v_index))
        self.base_wrench = np.zeros(6)
        self._applied_torque = np.zeros_like(self.joint_torque)
        self._applied_wrench = np.zeros(6)
        self.last_contact: ContactSample = self.world.evaluate_contact()
        self.monitor.update(self.last_contact.fingertip_distance, 0.0)
        self.period_min_distance = self.last_contact.fingertip_distance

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

    def measure(self) -> Measurement:
        """Noisy measurements of step k (what the sim publishes before waiting for commands)."""
        w = self.world
        return self.sensors.measure(
            self.step_index, self.time, w.q, w.v, self._applied_torque, self._applied_wrench,
            w.q_target, w.v_target, self.robot.arm_q_index, self.robot.arm_v_index)

    def measure_truth(self) -> Measurement:
        """What `measure` would give without noise or scale errors (the truth the bound of
        an experiment is taken at), with the configured noise sigmas of the navigation."""
        w = self.world
        m = self._truth_sensors.measure(
            self.step_index, self.time, w.q, w.v, self._applied_torque, self._applied_wrench,
            w.q_target, w.v_target, self.robot.arm_q_index, self.robot.arm_v_index)
        return replace(m, target_pose_sigma=self.sensors.target_pose_sigma,
                       target_twist_sigma=self.sensors.target_twist_sigma)

    def apply(self, command: Command) -> None:
        """Hold this command over the next control period; what acts over it is the
        command with the preset's actuation error."""
        self.joint_torque, self.base_wrench = self.actuators.act(command.joint_torque,
                                                                 command.base_wrench)

    def advance(self) -> None:
        """Integrate one control period with the held command."""
        tau = np.concatenate([self.base_wrench, np.zeros(self.robot.model.nv - 6)])
        tau[self.robot.arm_v_index] = self.joint_torque
        dt = self.scenario.physics_dt
        t0 = self.time
        samples = self.world.advance(tau, dt, self.scenario.substeps)
        self._check(samples, t0)
        self.period_min_distance = min(s.fingertip_distance for s in samples)
        for i, sample in enumerate(samples):
            self.monitor.update(sample.fingertip_distance,
                                t0 + (i + self.world.sample_offset) * dt)
        self.step_index += 1
        self.last_contact = samples[-1]
        self._applied_torque = self.joint_torque.copy()
        self._applied_wrench = self.base_wrench.copy()

    def _check(self, samples, t0: float) -> None:
        """Stop at a non-finite state or a penetration deeper than `max_penetration`."""
        w = self.world
        bad = []
        for body, values in (('robot configuration', w.q), ('robot velocity', w.v),
                             ('target configuration', w.q_target),
                             ('target velocity', w.v_target)):
            index = np.flatnonzero(~np.isfinite(values))
            if index.size:
                bad.append(f'{body} (component {int(index[0])} = {values[index[0]]})')
        if bad:
            raise DivergenceError(f'step {self.step_index} (t = {t0:.4f} s): non-finite '
                                  + ', '.join(bad))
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
