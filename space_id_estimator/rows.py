"""Row sources: what each measurement contributes to the momentum balance of the target.

With momenta and impulses about a fixed reference point c0 (the target's first measured
position) in world axes, every sample k gives, for each source a, six equations

    Y_k theta - c_a K_a,k - H_a = L_a,k

in the ten inertia parameters theta (pinocchio's order), where Y_k theta is the target's
momentum (regressor.py), K_a,k the source's measured impulse since the start, c_a its
scale (1 unless a scale bias is estimated), H_a the unknown constant of the source (it
walks with the noise integrated into K_a) and L_a,k the rest of the source's balance:

- `base_wrench` (DESIGN.md, the paper's rows): robot + target, the base control wrench
  the only external wrench. K = the measured base-wrench impulse, L = -h_R, the robot's
  own momentum (pin.computeCentroidalMomentum); H = the total momentum.
- `joint_effort`: the arm alone. Its generalised momentum p = M(q) v obeys
  dp/dt = tau + C(q, v)^T v + J^T W (a momentum observer), so over each period the contact
  wrench impulse on the gripper is J^-T (dp - tau dt - C^T v dt), J the arm columns of the
  gripper body's world Jacobian: the target receives its opposite. K = sum J^-T tau dt
  with the measured joint efforts, L = -sum J^-T (dp - C^T v dt); H = the target's initial
  momentum. Neither the base wrench nor the base's lever to the target enters.

Both sources share the target's regressor (and so its navigation noise); each has its own
walking H.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement
from space_id_common.robot import RobotModel
from space_id_common.scenario import ROW_SOURCES as SOURCES
from space_id_estimator.regressor import momentum_regressor, noise_basis

ROUGHNESS_GAIN = 0.02  # per sample, of the running mean square of a held input's change


@dataclass
class Sample:
    """The rows of one sample, for every configured source (index a)."""

    stamp: float
    regressor: np.ndarray  # (6, 10) Y_k, about c0, world axes
    basis: np.ndarray  # (12, 6, 10): dY / d(navigation noise component)
    sigma: np.ndarray  # (12,) navigation noise: pose (position, attitude), twist
    impulse: np.ndarray  # (S, 6) K_a,k
    rest: np.ndarray  # (S, 6) L_a,k
    walk: np.ndarray  # (S, 6, 6) covariance of each H_a's walk since the previous sample
    broken: np.ndarray  # (S,) bool: the source's chain broke before this sample (a gap)
    in_contact: bool
    # (S, 6, 15): d L_a / d(base position, base twist, joint rates): how the noise of the
    # robot's own measurements enters each source's rows
    state_map: np.ndarray


def _shift(c0: np.ndarray) -> np.ndarray:
    """Wrench (or momentum) about the world origin -> about c0: [f, n - c0 x f]."""
    x = np.eye(6)
    x[3:, :3] = -pin.skew(c0)
    return x


class _Held:
    """A measured input held over each period, with the bridging of lost samples: the
    period is learnt from the stamps; a period spanning lost ones takes the input midway
    between the last and this one, and its uncertainty (the input's roughness, per lost
    sample) is returned for the walk."""

    def __init__(self, size: int) -> None:
        self.period: float | None = None
        self.last: np.ndarray | None = None
        self.previous: np.ndarray | None = None
        self.roughness = np.zeros(size)
        self.bridged = 0

    def step(self, dt: float, value: np.ndarray) -> tuple[int, np.ndarray]:
        """(lost samples in this period, the stand-in value for them)."""
        if self.period is None or dt < self.period:
            self.period = dt
        previous = self.last if self.last is not None else value
        lost = max(int(round(dt / self.period)) - 1, 0)
        if self.last is not None and lost == 0:
            change = (value - self.last) ** 2
            self.roughness += ROUGHNESS_GAIN * (change - self.roughness)
        self.last = value
        self.bridged += lost
        return lost, 0.5 * (previous + value)


class BaseWrenchSource:
    """Robot + target: the measured base-wrench impulse and the robot's momentum."""

    name = 'base_wrench'

    def __init__(self, robot: RobotModel, wrench_sigma: np.ndarray, max_gap: float) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.cov = np.diag(np.square(wrench_sigma))
        self.max_gap = max_gap
        self.reset()

    def reset(self) -> None:
        self.c0: np.ndarray | None = None
        self.impulse = np.zeros(6)
        self.walk = np.zeros((6, 6))
        self.broken = False
        self.held = _Held(6)
        self._base: pin.SE3 | None = None
        self._stamp: float | None = None

    def _transform(self, base: pin.SE3) -> np.ndarray:
        """Base-frame wrench -> world axes about c0: [R 0; (p - c0)^ R, R]."""
        t = np.zeros((6, 6))
        t[:3, :3] = t[3:, 3:] = base.rotation
        t[3:, :3] = pin.skew(base.translation - self.c0) @ base.rotation
        return t

    def advance(self, stamp: float, base: pin.SE3 | None, wrench: np.ndarray) -> None:
        """The wrench held over (last stamp, stamp], in base_link about its origin; its
        world form averaged over the base poses at both ends. `base` None: lost, the last
        one stands in."""
        base = base if base is not None else self._base
        if self._stamp is not None:
            dt = stamp - self._stamp
            if dt > self.max_gap:  # the wrench over the gap is unknown: the chain breaks
                self.broken = True
                self.walk = np.zeros((6, 6))
            else:
                lost, standin = self.held.step(dt, wrench)
                before, after = self._transform(self._base), self._transform(base)
                world = 0.5 * (before + after)
                if lost:
                    period = self.held.period
                    self.impulse += lost * period * world @ standin
                    self.walk += lost * period**2 * after @ np.diag(self.held.roughness) \
                        @ after.T
                    dt -= lost * period
                self.impulse += dt * world @ wrench
                self.walk += dt**2 * after @ self.cov @ after.T
        self._base, self._stamp = base, stamp

    def rows(self, m: Measurement) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, L, dL/d state) at this sample: L = -h_R, the robot's momentum about c0."""
        ag = pin.computeCentroidalMap(self.model, self.data, m.robot_q)
        shift = np.eye(6)
        shift[3:, :3] = pin.skew(self.data.com[0] - self.c0)
        velocity_map = -shift @ ag
        rest = velocity_map @ m.robot_v
        # a base position error moves the robot's CoM, so its momentum's moment about c0:
        # dL_angular = -dp x h_linear = h_linear x dp
        position_map = np.zeros((6, 3))
        position_map[3:] = pin.skew(-rest[:3])
        return self.impulse.copy(), rest, np.hstack([position_map, velocity_map])

    def take_walk(self) -> tuple[np.ndarray, bool]:
        walk, broken = self.walk, self.broken
        self.walk, self.broken = np.zeros((6, 6)), False
        return walk, broken


class JointEffortSource:
    """The arm alone: the contact impulse from the arm's generalised-momentum balance."""

    name = 'joint_effort'

    def __init__(self, robot: RobotModel, effort_sigma: np.ndarray, max_gap: float) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.arm = robot.arm_v_index
        self.body_joint = robot.last_body_joint
        self.cov = np.diag(np.square(effort_sigma))
        self.max_gap = max_gap
        self._zero = np.zeros(self.model.nv)
        self.reset()

    def reset(self) -> None:
        self.c0: np.ndarray | None = None
        self.impulse = np.zeros(6)
        self.rest = np.zeros(6)
        self.walk = np.zeros((6, 6))
        self.broken = False
        self.held = _Held(6)
        self._state: tuple | None = None  # (stamp, p_arm, C^T v arm, J arm)
        self.state_map = np.zeros((6, 15))

    def _terms(self, q: np.ndarray, v: np.ndarray) -> tuple:
        model, data = self.model, self.data
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        momentum = mass[self.arm] @ v  # (M v)_arm
        coriolis = (pin.computeCoriolisMatrix(model, data, q, v).T @ v)[self.arm]
        pin.computeJointJacobians(model, data, q)
        jacobian = pin.getJointJacobian(model, data, self.body_joint, pin.WORLD)[:, self.arm]
        return momentum, coriolis, jacobian, mass[self.arm]

    def advance(self, stamp: float, q: np.ndarray, v: np.ndarray, effort: np.ndarray) -> None:
        """The joint efforts measured over (last stamp, stamp], the state at `stamp`."""
        momentum, coriolis, jacobian, mass_rows = self._terms(q, v)
        if self._state is not None:
            last, momentum0, coriolis0, jacobian0 = self._state
            dt = stamp - last
            if dt > self.max_gap:
                self.broken = True
                self.walk = np.zeros((6, 6))
            else:
                lost, standin = self.held.step(dt, effort)
                mean = 0.5 * (jacobian0 + jacobian)
                # the contact wrench impulse on the robot, world about c0, is
                # X J^-T (dp - tau dt - C^T v dt): the target receives its opposite
                inverse_t = self._x @ np.linalg.inv(mean.T)
                torque_impulse = (dt - lost * self.held.period) * effort \
                    + lost * self.held.period * standin
                self.impulse += inverse_t @ torque_impulse
                self.rest -= inverse_t @ ((momentum - momentum0)
                                          - 0.5 * dt * (coriolis0 + coriolis))
                variance = (dt - lost * self.held.period) ** 2 * self.cov \
                    + lost * self.held.period**2 * np.diag(self.held.roughness)
                self.walk += inverse_t @ variance @ inverse_t.T
                # the noise of this sample's velocity enters L once (it cancels in the
                # next period's dp but for the change of J): -X J^-T M_arm dv
                self.state_map = np.hstack([np.zeros((6, 3)), -inverse_t @ mass_rows])
        self._state = (stamp, momentum, coriolis, jacobian)

    def set_reference(self, c0: np.ndarray) -> None:
        self.c0 = c0
        self._x = _shift(c0)

    def rows(self, m: Measurement) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.impulse.copy(), self.rest.copy(), self.state_map

    def take_walk(self) -> tuple[np.ndarray, bool]:
        walk, broken = self.walk, self.broken
        self.walk, self.broken = np.zeros((6, 6)), False
        return walk, broken


class RowBuilder:
    """Measurements in, Samples out: the reference point, the impulses of every source and
    the target's regressor with its noise basis."""

    def __init__(self, robot: RobotModel, sources: tuple[str, ...],
                 wrench_sigma: np.ndarray, effort_sigma: np.ndarray,
                 max_gap: float = 0.05) -> None:
        unknown = [s for s in sources if s not in SOURCES]
        if unknown or not sources or len(set(sources)) != len(sources):
            raise ValueError(f'sources: must be one or both of {", ".join(SOURCES)} '
                             f'(got {list(sources)!r})')
        self.robot = robot
        self.names = tuple(s for s in SOURCES if s in sources)  # a fixed order
        makers = {'base_wrench': lambda: BaseWrenchSource(robot, wrench_sigma, max_gap),
                  'joint_effort': lambda: JointEffortSource(robot, effort_sigma, max_gap)}
        self.sources = [makers[name]() for name in self.names]
        self.max_gap = max_gap
        self.reset()

    def reset(self) -> None:
        for source in self.sources:
            source.reset()
        self.c0: np.ndarray | None = None
        self.stamp: float | None = None

    @property
    def bridged(self) -> int:
        """Samples lost inside bridged gaps (the most any source bridged)."""
        return max(s.held.bridged for s in self.sources)

    def _check_time(self, stamp: float) -> None:
        if self.stamp is not None and not stamp > self.stamp:
            raise ValueError(f'time step {stamp - self.stamp:.9g} s <= 0 at stamp '
                             f'{stamp:.9f} s: sample refused')

    def _set_reference(self, c0: np.ndarray) -> None:
        self.c0 = np.array(c0, float)
        for source in self.sources:
            if isinstance(source, JointEffortSource):
                source.set_reference(self.c0)
            else:
                source.c0 = self.c0

    def _advance(self, stamp: float, m: Measurement | None, base: pin.SE3 | None,
                 wrench: np.ndarray | None) -> None:
        for source in self.sources:
            if isinstance(source, BaseWrenchSource):
                if wrench is not None:
                    source.advance(stamp, base, wrench)
            elif m is not None:
                source.advance(stamp, m.robot_q, m.robot_v, m.joint_effort)

    def add(self, m: Measurement, in_contact: bool = True) -> Sample:
        """One full measurement: advance every impulse to its stamp, then its rows.
        ValueError (nothing changed) if it does not advance time."""
        self._check_time(m.stamp)
        if self.c0 is None:
            self._set_reference(m.target_position)
        self._advance(m.stamp, m, m.base_pose, m.base_wrench)
        self.stamp = m.stamp
        pose = m.target_pose
        target = pin.SE3(pose.rotation, pose.translation - self.c0)
        impulses, rests, walks, broken, maps = [], [], [], [], []
        for source in self.sources:
            k, rest, state_map = source.rows(m)
            walk, gap = source.take_walk()
            impulses.append(k)
            rests.append(rest)
            walks.append(walk)
            broken.append(gap)
            maps.append(state_map)
        return Sample(m.stamp, momentum_regressor(target, m.target_twist),
                      noise_basis(target, m.target_twist),
                      np.concatenate([m.target_pose_sigma, m.target_twist_sigma]),
                      np.array(impulses), np.array(rests), np.array(walks),
                      np.array(broken), in_contact, np.array(maps))

    def add_wrench(self, stamp: float, base_position: np.ndarray | None,
                   base_orientation: np.ndarray | None, base_wrench: np.ndarray) -> None:
        """A sample without the target's measurement (relative navigation lost for a
        moment): the base-wrench impulse goes on, no row. Ignored before the first full
        sample; ValueError if it does not advance time."""
        if self.c0 is None:
            return
        self._check_time(stamp)
        base = None if base_position is None else pin.XYZQUATToSE3(
            np.concatenate([base_position, base_orientation]))
        self._advance(stamp, None, base, np.asarray(base_wrench, float))
        self.stamp = stamp
