"""Row sources: what the measurements contribute to the momentum balance of the target.

With momenta and impulses about a fixed reference point c0 (the target's first measured
position) in world axes, every navigation sample k gives, for each source a, six equations
(docs/estimator.md, Equations, E2)

    Y_k theta - H_a = c_a K_a,k + L_a,k

in the ten inertia parameters theta (pinocchio's order), where Y_k theta is the target's
momentum (regressor.py), K_a,k the source's measured impulse since the start, c_a its
scale (1 unless a scale bias is estimated), H_a the unknown constant of the source (it
walks with the noise integrated into K_a, E5) and L_a,k the rest of the source's balance:

- `base_wrench` (docs/design.md, the paper's rows): robot + target, the base control wrench
  the only external wrench. K = the measured base-wrench impulse, L = -h_R, the robot's
  own momentum (pinocchio's centroidal map); H = the total momentum.
- `joint_effort`: the arm alone. Its generalised momentum p = M(q) v obeys
  dp/dt = tau + C(q, v)^T v + J^T W (a momentum observer), so over each joint-state period
  the contact wrench impulse on the gripper is J^-T (dp - tau dt - C^T v dt), J the arm
  columns of the gripper body's world Jacobian: the target receives its opposite.
  K = sum J^-T tau dt with the measured joint efforts, L = -sum J^-T (dp - C^T v dt);
  H = the target's initial momentum. Neither the base wrench nor the base's lever enters.

Each sensor is a stream at its own rate (docs/design.md, "Time"): the
impulses are integrated at the rates of their own sensors (each base-wrench and joint-effort
sample is what acted over the period ending at its stamp), the robot's state is
interpolated to the navigation stamps, and rows are made at the navigation stamps once
every stream has data past them: a late sample is placed by its stamp. The work is done in
batches (vectorised between pinocchio calls), when the estimator asks for the rows up to
a stamp.
"""

from dataclasses import dataclass, fields

import numpy as np
import pinocchio as pin
from scipy.signal import lfilter

from space_id_common.measurements import Reading
from space_id_common.robot import RobotModel
from space_id_common.scenario import ROW_SOURCES as SOURCES
from space_id_estimator.regressor import dual_actions, momentum_regressors, noise_bases, skews

ROUGHNESS_GAIN = 0.02  # per sample, of the running mean square of a held input's change
# below this smallest singular value of the arm's gripper Jacobian the contact wrench cannot
# be resolved from the joint efforts (the controller stops the arm at 0.05)
MIN_SINGULAR = 1e-3
EFFORT_JOINTS = 6  # joint-effort rows invert the contact Jacobian: a 6-joint arm
_POSITION, _TWIST = slice(0, 3), slice(7, 13)  # of a base sample [p, quat, twist]
_NO_TWIST = np.zeros(6)  # the twist and its sigma of a pose-only navigation sample


@dataclass
class RowBatch:
    """The rows of n navigation samples, for every configured source (index a)."""

    stamp: np.ndarray  # (n,)
    regressor: np.ndarray  # (n, 6, 10) Y_n, about c0, world axes
    basis: np.ndarray  # (n, 12, 6, 10): dY / d(navigation noise component)
    sigma: np.ndarray  # (n, 12) navigation noise: pose (position, attitude), twist
    impulse: np.ndarray  # (n, S, 6) K_a,n
    rest: np.ndarray  # (n, S, 6) L_a,n
    walk: np.ndarray  # (n, S, 6, 6) covariance of each H_a's walk since the previous row
    broken: np.ndarray  # (n, S) bool: the source's chain broke before this row (a gap)
    in_contact: np.ndarray  # (n,) bool
    # (n, S, 6, 15): d L_a / d(base position, base twist, joint rates): how the noise of
    # the robot's own measurements enters each source's rows
    state_map: np.ndarray
    # the navigation of each row: [position, quaternion] (n, 7), body twist (n, 6);
    # `measured`: a navigation sample (False: a knot of the motion model, rows(knot_step));
    # `has_twist`: its twist was measured (False: pose-only navigation, twist zero)
    pose: np.ndarray
    twist: np.ndarray
    measured: np.ndarray
    has_twist: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp)

    def part(self, index) -> 'RowBatch':
        """The rows at `index` (a slice or an index array)."""
        return RowBatch(**{f.name: getattr(self, f.name)[index] for f in fields(self)})


def carry_left_out(rows: RowBatch, keep: np.ndarray, walk: np.ndarray,
                   broken: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walk (and a break) of each row left out go to the next row kept (rows.walk and
    rows.broken are replaced); `walk`, `broken`: what earlier batches left pending. Returns
    what is pending after this one."""
    walks, breaks = rows.walk.copy(), rows.broken.copy()
    for i in range(len(rows)):
        walks[i] += walk
        breaks[i] |= broken
        if keep[i]:
            walk, broken = np.zeros_like(walk), np.zeros_like(broken)
        else:
            walk, broken = walks[i].copy(), breaks[i].copy()
    rows.walk, rows.broken = walks, breaks
    return walk, broken


class _Stream:
    """Time-ordered samples of one sensor, waiting to be integrated."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.times: list[float] = []
        self.values: list[np.ndarray] = []
        self.last: float | None = None  # the latest stamp ever pushed

    def check(self, stamp: float) -> None:
        """ValueError unless `stamp` is after the latest sample."""
        if self.last is not None and not stamp > self.last:
            raise ValueError(f'{self.name}: time step {stamp - self.last:.9g} s <= 0 at stamp '
                             f'{stamp:.9f} s: sample refused')

    def push(self, stamp: float, value: np.ndarray) -> None:
        self.check(stamp)
        self.times.append(stamp)
        self.values.append(value)
        self.last = stamp

    def covers(self, stamp: float) -> bool:
        return self.last is not None and self.last >= stamp - 1e-12

    def take_through(self, stamp: float) -> tuple[np.ndarray, np.ndarray]:
        """Every sample up to the first at or after `stamp` (they leave the stream)."""
        count = next((i + 1 for i, t in enumerate(self.times) if t >= stamp - 1e-12),
                     len(self.times))
        times, values = np.array(self.times[:count]), _stack(self.values[:count])
        del self.times[:count], self.values[:count]
        return times, values

    def drop_before(self, stamp: float) -> None:
        """Forget the samples before `stamp` but the last one (an integration start)."""
        keep = max(sum(1 for t in self.times if t < stamp - 1e-12) - 1, 0)
        del self.times[:keep], self.values[:keep]


def _stack(values: list) -> np.ndarray:
    """(n, width) of samples kept as arrays or as tuples of arrays (field by field)."""
    if not values or not isinstance(values[0], tuple):
        return np.array(values)
    return np.hstack([np.array(field) for field in zip(*values, strict=True)])


def _interpolate(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of rows of `values` (held at the ends)."""
    index = np.searchsorted(times, at)
    inside = np.minimum(index, len(times) - 1)
    if np.array_equal(times[inside], at):  # every stamp a sample: no interpolation
        return values[inside]
    flat = values.reshape(len(values), -1)
    out = np.array([np.interp(at, times, column) for column in flat.T]).T
    return out.reshape((len(at),) + values.shape[1:])


def _base_at(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Base samples [p, quat, twist] interpolated to `at` (the quaternion normalised)."""
    if len(times) == len(at) and np.array_equal(times, at):
        return values
    out = _interpolate(times, values, at)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


class _Held:
    """A measured input held over each period, with the bridging of lost samples: the
    period is learnt from the stamps; a period spanning lost ones takes the input midway
    between the last and this one, its uncertainty (the input's roughness, per lost sample)
    going to the walk."""

    def __init__(self, size: int) -> None:
        self.period: float | None = None
        self.last: np.ndarray | None = None
        self.roughness = np.zeros(size)
        self.bridged = 0

    def steps(self, dt: np.ndarray, values: np.ndarray) -> tuple:
        """(lost samples per period, stand-in value, roughness in force) for a batch."""
        periods = np.minimum.accumulate(np.concatenate([[self.period or np.inf], dt]))[1:]
        lost = np.maximum(np.round(dt / periods).astype(int) - 1, 0)
        previous = np.vstack([self.last if self.last is not None else values[0], values[:-1]])
        standin = 0.5 * (previous + values)
        # the running mean square of the change, updated at periods without a loss
        update = (lost == 0) & (np.arange(len(dt)) > 0 if self.last is None else True)
        change = (values - previous) ** 2
        roughness = np.empty_like(values)
        state = self.roughness
        if update.any():
            gain = ROUGHNESS_GAIN
            filtered, _ = lfilter([gain], [1.0, gain - 1.0], change[update], axis=0,
                                  zi=((1.0 - gain) * state)[None])
            at = np.cumsum(update) - 1  # the last update at or before each period
            roughness = np.where((at >= 0)[:, None], filtered[np.maximum(at, 0)], state)
            state = filtered[-1]
        else:
            roughness[:] = state
        self.roughness = state
        self.period = float(periods[-1])
        self.last = values[-1].copy()
        self.bridged += int(lost.sum())
        return lost, periods, standin, roughness


class _Integrator:
    """Cumulative impulse K, rest L and walk covariance of one source at its samples, with
    the last state kept for the next batch; interpolated to the navigation stamps."""

    def __init__(self, max_gap: float) -> None:
        self.max_gap = max_gap
        self.held = _Held(6)
        self.time: float | None = None  # the last sample integrated
        self.k = np.zeros(6)
        self.rest = np.zeros(6)
        self.walk = np.zeros((6, 6))  # since the start (cumulative)
        self.breaks: list[float] = []  # stamps after which the chain broke
        self.history: tuple | None = None  # (times, K, L, walk) of the last batch
        self.walk_at_row: np.ndarray | None = None  # cumulative walk at the last row

    def _record(self, times, k, rest, walk) -> None:
        if self.history is not None:  # keep the last sample of the batch before
            t0, k0, r0, w0 = (a[-1:] for a in self.history)
            times, k, rest, walk = (np.concatenate([a, b]) for a, b in
                                    ((t0, times), (k0, k), (r0, rest), (w0, walk)))
        self.history = (times, k, rest, walk)
        self.time = float(times[-1])
        self.k, self.rest, self.walk = k[-1].copy(), rest[-1].copy(), walk[-1].copy()

    def gaps(self, dt: np.ndarray, times: np.ndarray) -> np.ndarray:
        broken = dt > self.max_gap
        self.breaks.extend(times[broken].tolist())
        return broken

    def at(self, stamps: np.ndarray) -> tuple:
        """(K, L, cumulative walk) at the navigation stamps."""
        times, k, rest, walk = self.history
        return (_interpolate(times, k, stamps), _interpolate(times, rest, stamps),
                _interpolate(times, walk, stamps))

    def broken_between(self, start: float | None, stamps: np.ndarray) -> np.ndarray:
        """Whether the chain broke between the last row (`start`) and each row."""
        out = np.zeros(len(stamps), bool)
        previous = -np.inf if start is None else start
        for b in self.breaks:
            first = np.searchsorted(stamps, b - 1e-12)
            if b > previous - 1e-12 and first < len(stamps):
                out[first] = True
        self.breaks = [b for b in self.breaks if b > stamps[-1] + 1e-12]
        return out


class BaseWrenchSource(_Integrator):
    """Robot + target: the measured base-wrench impulse and the robot's momentum."""

    name = 'base_wrench'

    def __init__(self, robot: RobotModel, wrench_sigma: np.ndarray, max_gap: float) -> None:
        super().__init__(max_gap)
        self.cov = np.diag(np.square(wrench_sigma))
        self.transform: np.ndarray | None = None  # at the last sample

    def integrate(self, times: np.ndarray, wrenches: np.ndarray, base: np.ndarray,
                  shift: np.ndarray) -> None:
        """Wrench samples (each held over the period ending at its stamp, base_link about
        its origin) with the base placements at their stamps; the world form of each is
        averaged over the base poses at both ends of its period."""
        transforms = shift @ dual_actions(base[:, _POSITION], base[:, 3:7])
        if self.time is None:  # the first sample starts the chain
            self.transform = transforms[0]
            self.held.last = wrenches[0].copy()
            self._record(times[:1], np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6, 6)))
            times, wrenches, transforms = times[1:], wrenches[1:], transforms[1:]
            if not len(times):
                return
        dt = np.diff(np.concatenate([[self.time], times]))
        before = np.concatenate([self.transform[None], transforms[:-1]])
        mean = 0.5 * (before + transforms)
        lost, periods, standin, roughness = self.held.steps(dt, wrenches)
        broken = self.gaps(dt, times)
        kept = np.where(broken, 0.0, dt - lost * periods)
        bridged = np.where(broken, 0.0, lost * periods)
        increment = (np.einsum('nab,nb->na', mean, wrenches) * kept[:, None]
                     + np.einsum('nab,nb->na', mean, standin) * bridged[:, None])
        variance = (kept**2)[:, None, None] * self.cov + \
            (bridged * periods)[:, None, None] * (roughness[:, :, None] * np.eye(6))
        walk = transforms @ variance @ np.transpose(transforms, (0, 2, 1))
        self.transform = transforms[-1]
        self._record(times, self.k + np.cumsum(increment, axis=0),
                     np.zeros((len(times), 6)), self.walk + np.cumsum(walk, axis=0))


class JointEffortSource(_Integrator):
    """The arm alone: the contact impulse from the arm's generalised-momentum balance."""

    name = 'joint_effort'

    def __init__(self, robot: RobotModel, effort_sigma: np.ndarray, max_gap: float) -> None:
        super().__init__(max_gap)
        self.cov = np.diag(np.square(effort_sigma))
        self.terms: tuple | None = None  # (p_arm, C^T v arm, J arm) at the last sample
        self._singular = False  # whether the arm was singular at the last sample
        self.state_maps: np.ndarray | None = None  # at the last batch's samples

    def integrate(self, times: np.ndarray, efforts: np.ndarray, momentum: np.ndarray,
                  coriolis: np.ndarray, jacobian: np.ndarray, mass_rows: np.ndarray,
                  shift: np.ndarray) -> None:
        """Joint samples: the efforts measured over the period ending at each stamp, the
        arm's generalised momentum, C^T v and the world Jacobian of the gripper at it. Where
        the arm is singular the contact wrench cannot be resolved: the chain breaks."""
        jacobian = jacobian.copy()
        # the smallest singular value, from the eigenvalues of J^T J (cheaper than an SVD)
        gram = np.transpose(jacobian, (0, 2, 1)) @ jacobian
        singular = np.linalg.eigvalsh(gram)[:, 0] < MIN_SINGULAR**2
        jacobian[singular] = np.eye(6)  # (a stand-in: those periods are breaks)
        inverse_t = shift @ np.linalg.inv(np.transpose(jacobian, (0, 2, 1)))
        maps = np.concatenate([np.zeros((len(times), 6, 3)), -inverse_t @ mass_rows], axis=2)
        if self.time is None:
            self.terms = (momentum[0], coriolis[0], jacobian[0])
            self.held.last = efforts[0].copy()
            self._singular = bool(singular[0])
            self._record(times[:1], np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6, 6)))
            self.state_maps = maps[:1]
            times, efforts = times[1:], efforts[1:]
            momentum, coriolis, jacobian, maps = momentum[1:], coriolis[1:], jacobian[1:], \
                maps[1:]
            singular = singular[1:]
            if not len(times):
                return
        p0, c0, j0 = self.terms
        dt = np.diff(np.concatenate([[self.time], times]))
        was_singular = np.concatenate([[self._singular], singular[:-1]])
        dt_break = np.where(singular | was_singular, np.inf, dt)  # a break, as a gap
        self._singular = bool(singular[-1])
        mean = 0.5 * (np.concatenate([j0[None], jacobian[:-1]]) + jacobian)
        # the contact wrench impulse on the robot, world about c0, is
        # X J^-T (dp - tau dt - C^T v dt): the target receives its opposite
        mapped = shift @ np.linalg.inv(np.transpose(mean, (0, 2, 1)))
        lost, periods, standin, roughness = self.held.steps(dt, efforts)
        broken = self.gaps(dt_break, times)
        kept = np.where(broken, 0.0, dt - lost * periods)
        bridged = np.where(broken, 0.0, lost * periods)
        torque = kept[:, None] * efforts + bridged[:, None] * standin
        dp = momentum - np.concatenate([p0[None], momentum[:-1]])
        ctv = 0.5 * dt[:, None] * (np.concatenate([c0[None], coriolis[:-1]]) + coriolis)
        balance = np.where(broken[:, None], 0.0, dp - ctv)
        variance = (kept**2)[:, None, None] * self.cov + \
            (bridged * periods)[:, None, None] * (roughness[:, :, None] * np.eye(6))
        self.terms = (momentum[-1], coriolis[-1], jacobian[-1])
        self._record(times, self.k + np.cumsum(np.einsum('nab,nb->na', mapped, torque), 0),
                     self.rest - np.cumsum(np.einsum('nab,nb->na', mapped, balance), 0),
                     self.walk + np.cumsum(mapped @ variance @ np.transpose(mapped, (0, 2, 1)),
                                           axis=0))
        self.state_maps = maps


class RowBuilder:
    """Sensor streams in, rows out: the reference point, the impulses of every source and
    the target's regressor with its noise basis, at the navigation stamps."""

    def __init__(self, robot: RobotModel, sources: tuple[str, ...],
                 wrench_sigma: np.ndarray, effort_sigma: np.ndarray,
                 max_gap: float = 0.05) -> None:
        unknown = [s for s in sources if s not in SOURCES]
        if unknown or not sources or len(set(sources)) != len(sources):
            raise ValueError(f'sources: must be one or both of {", ".join(SOURCES)} '
                             f'(got {list(sources)!r})')
        joints = len(robot.arm_v_index)
        if 'joint_effort' in sources and joints != EFFORT_JOINTS:
            raise ValueError(f'sources: joint_effort resolves the contact wrench from the '
                             f"arm's joint efforts, which takes an arm of {EFFORT_JOINTS} "
                             f'joints (this robot has {joints}: {list(robot.joint_names)}); '
                             'select base_wrench')
        self.robot = robot
        self.joints = joints
        self.model = robot.model
        self.data = robot.model.createData()
        self.names = tuple(s for s in SOURCES if s in sources)  # a fixed order
        self._args = (wrench_sigma, effort_sigma, max_gap)
        # the arm rows of M from pinocchio's upper triangle: M[i, j] = M[min, max]
        rows, cols = np.meshgrid(robot.arm_v_index, np.arange(self.model.nv), indexing='ij')
        self._mass_index = (np.minimum(rows, cols), np.maximum(rows, cols))
        self.reset()

    def reset(self) -> None:
        wrench_sigma, effort_sigma, max_gap = self._args
        makers = {'base_wrench': lambda: BaseWrenchSource(self.robot, wrench_sigma, max_gap),
                  'joint_effort': lambda: JointEffortSource(self.robot, effort_sigma,
                                                            max_gap)}
        self.sources = [makers[name]() for name in self.names]
        self.c0: np.ndarray | None = None
        self.shift: np.ndarray | None = None
        self.streams = {name: _Stream(name) for name in ('joints', 'base', 'wrench',
                                                         'navigation')}
        self.row_stamp: float | None = None  # the last row made
        # (last sample before, first after) of every gap longer than max_gap in a stream
        # the rows need: a navigation sample inside one makes no row (the robot's state and
        # impulse are unknown there)
        self.holes: list[tuple[float, float]] = []
        self.dropped = 0  # navigation samples that fell inside such a gap
        self._momentum: tuple | None = None  # (times, h_R, state maps) at joint samples
        self._base_tail: tuple | None = None  # the last base sample integrated

    # ------------------------------------------------------------------ streams
    def _needs(self) -> tuple[str, ...]:
        base = any(isinstance(s, BaseWrenchSource) for s in self.sources)
        return ('joints', 'base') + (('wrench',) if base else ())

    @property
    def bridged(self) -> int:
        """Samples lost inside bridged gaps (the most any source bridged)."""
        return max(s.held.bridged for s in self.sources)

    def _set_reference(self, position: np.ndarray, stamp: float) -> None:
        """c0, the first navigation position; the robot's data before it is not needed."""
        self.c0 = np.array(position, float)
        self.shift = np.eye(6)
        self.shift[3:, :3] = -pin.skew(self.c0)  # about the origin -> about c0
        for name in self._needs():
            self.streams[name].drop_before(stamp)

    def check(self, stamp: float) -> None:
        """ValueError unless `stamp` is after the last sample of every stream."""
        for stream in self.streams.values():
            stream.check(stamp)

    def add_reading(self, reading: Reading, in_contact: bool = True) -> None:
        """One sensor's message, on its own stream; ValueError (nothing changed) if it is
        not after the last of that stream. `in_contact` marks a navigation sample."""
        v = reading.values
        if reading.sensor == 'joint_states':
            name, value = 'joints', (v['joint_position'], v['joint_velocity'],
                                     v['joint_effort'])
        elif reading.sensor == 'base_odom':
            name, value = 'base', (v['base_position'], v['base_orientation'],
                                   v['base_twist'])
        elif reading.sensor == 'base_wrench':
            name, value = 'wrench', v['base_wrench']
        else:  # target_odom, or target_pose (no twist: zeros, flagged)
            twist = v.get('target_twist')
            has_twist = twist is not None
            name, value = 'navigation', (v['target_position'], v['target_orientation'],
                                         twist if has_twist else _NO_TWIST,
                                         v['target_pose_sigma'],
                                         v['target_twist_sigma'] if has_twist else _NO_TWIST,
                                         (1.0 if in_contact else 0.0, float(has_twist)))
        stream = self.streams[name]
        last = stream.last
        stream.push(reading.stamp, value)
        if name != 'navigation' and last is not None and \
                reading.stamp - last > self._args[2]:
            self.holes.append((last, reading.stamp))
        if name == 'navigation' and self.c0 is None:
            self._set_reference(v['target_position'], reading.stamp)

    def pending(self) -> list[float]:
        """Navigation stamps waiting to become rows."""
        return self.streams['navigation'].times

    def ready(self, stamp: float) -> bool:
        """Whether every stream has data at or past `stamp` (rows up to it can be made)."""
        return all(self.streams[name].covers(stamp) for name in self._needs())

    # ------------------------------------------------------------------ rows
    def _robot_states(self, joints: tuple, base: tuple) -> tuple:
        """(q, v) of the robot at the joint samples (the base interpolated to them)."""
        times, values = joints
        b = _base_at(base[0], base[1], times)
        n = self.joints  # values: [positions, rates, efforts] of the joints
        q = np.hstack([b[:, _POSITION], b[:, 3:7], values[:, :n]])
        v = np.hstack([b[:, _TWIST], values[:, n:2 * n]])
        return q, v

    def dynamics(self, q: np.ndarray, v: np.ndarray) -> dict:
        """What the sources need of pinocchio at each robot state."""
        model, data = self.model, self.data
        arm, joint = self.robot.arm_v_index, self.robot.last_body_joint
        effort = any(isinstance(s, JointEffortSource) for s in self.sources)
        n = len(q)
        ag, com = np.empty((n, 6, model.nv)), np.empty((n, 3))
        out = {'ag': ag, 'com': com}
        if not effort:
            for i in range(n):
                ag[i] = pin.computeCentroidalMap(model, data, q[i])
                com[i] = data.com[0]
            return out
        # whole matrices in the loop, the arm's rows and columns picked once after it
        nv, world = model.nv, pin.WORLD
        coriolis, mass, jacobian = np.empty((n, nv, nv)), np.empty((n, nv, nv)), \
            np.empty((n, 6, nv))
        for i in range(n):
            qi, vi = q[i], v[i]
            coriolis[i] = pin.computeCoriolisMatrix(model, data, qi, vi)
            ag[i] = pin.ccrba(model, data, qi, vi)
            com[i] = data.com[0]
            mass[i] = pin.crba(model, data, qi)  # the upper triangle, see _mass_index
            # (crba leaves the joint Jacobians of q in data, test_rows.py checks it)
            jacobian[i] = pin.getJointJacobian(model, data, joint, world)
        rows, cols = self._mass_index
        coriolis, jacobian = np.take(coriolis, arm, axis=2), np.take(jacobian, arm, axis=2)
        mass = np.ascontiguousarray(mass[:, rows, cols])  # (the layout einsum sums in)
        out.update(mass=mass, jacobian=jacobian,
                   coriolis=np.einsum('nja,nj->na', coriolis, v))  # (C^T v) arm rows
        return out

    def rows(self, until: float, knot_step: float | None = None) -> RowBatch | None:
        """The rows of every navigation sample up to `until` (every stream must cover it:
        `ready`), integrating what the streams hold up to there; with `knot_step`, also
        rows (impulses and rests, no regressor: `measured` False) at the multiples of it
        since the last row, the knots the motion model integrates the target's momentum
        over (docs/estimator.md, E11)."""
        nav = self.streams['navigation']
        count = sum(1 for t in nav.times if t <= until + 1e-12)
        if not count or self.c0 is None:
            return None
        navigation = _stack(nav.values[:count])
        stamps = np.array(nav.times[:count])
        del nav.times[:count], nav.values[:count]
        if self.holes:
            inside = np.zeros(len(stamps), bool)
            for before, after in self.holes:
                inside |= (stamps > before + 1e-12) & (stamps < after - 1e-12)
            self.holes = [h for h in self.holes if h[1] > stamps[-1] + 1e-12]
            if inside.any():
                self.dropped += int(inside.sum())
                navigation, stamps = navigation[~inside], stamps[~inside]
                if not len(stamps):
                    return None
        end = stamps[-1]
        measured = np.ones(len(stamps), bool)
        if knot_step is not None:
            start = stamps[0] if self.row_stamp is None else self.row_stamp
            grid = np.arange(np.floor(start / knot_step) + 1, np.floor(end / knot_step) + 1)
            grid = grid * knot_step
            grid = grid[(grid > start + 1e-9) & (grid < end - 1e-9)]
            grid = grid[np.min(np.abs(grid[:, None] - stamps[None]), axis=1) > 1e-9] \
                if len(grid) else grid
            every = np.concatenate([stamps, grid])
            order = np.argsort(every, kind='stable')
            measured = np.concatenate([measured, np.zeros(len(grid), bool)])[order]
            filler = np.repeat(navigation[-1:], len(grid), axis=0)
            navigation = np.concatenate([navigation, filler])[order]
            stamps = every[order]
        joints = self.streams['joints'].take_through(end)
        wrench = self.streams['wrench'].take_through(end) if 'wrench' in self._needs() \
            else None
        latest = max(joints[0][-1], wrench[0][-1] if wrench is not None else -np.inf)
        base = self.streams['base'].take_through(latest)
        if self._base_tail is not None:  # the last base sample before: for interpolation
            base = (np.concatenate([[self._base_tail[0]], base[0]]),
                    np.vstack([self._base_tail[1], base[1]]))
        self._base_tail = (float(base[0][-1]), base[1][-1].copy())
        q, v = self._robot_states(joints, base)
        dyn = self.dynamics(q, v)
        # the robot's momentum about c0 at the joint samples, and how its noise enters
        shift = np.tile(np.eye(6), (len(q), 1, 1))
        shift[:, 3:, :3] = skews(dyn['com'] - self.c0)
        velocity_map = -shift @ dyn['ag']
        rest = np.einsum('nab,nb->na', velocity_map, v)
        position_map = np.zeros((len(q), 6, 3))
        position_map[:, 3:] = skews(-rest[:, :3])
        base_map = np.concatenate([position_map, velocity_map], axis=2)
        self._momentum = self._joined(self._momentum, (joints[0], rest, base_map))
        impulses, rests, walks, broken, maps = [], [], [], [], []
        for source in self.sources:
            if isinstance(source, BaseWrenchSource):
                source.integrate(wrench[0], wrench[1],
                                 _base_at(base[0], base[1], wrench[0]), self.shift)
                k, _, walk = source.at(stamps)
                times, rest_hist, map_hist = self._momentum
                rests.append(_interpolate(times, rest_hist, stamps))
                maps.append(_interpolate(times, map_hist, stamps))
            else:
                source.integrate(joints[0], joints[1][:, 2 * self.joints:3 * self.joints],
                                 np.einsum('nab,nb->na', dyn['mass'], v), dyn['coriolis'],
                                 dyn['jacobian'], dyn['mass'], self.shift)
                k, rest_i, walk = source.at(stamps)
                rests.append(rest_i)
                maps.append(_interpolate(joints[0], source.state_maps, stamps)
                            if len(source.state_maps) == len(joints[0]) else
                            np.repeat(source.state_maps[-1:], len(stamps), axis=0))
            impulses.append(k)
            start = np.zeros((6, 6)) if source.walk_at_row is None else source.walk_at_row
            walks.append(np.diff(np.concatenate([start[None], walk]), axis=0))
            source.walk_at_row = walk[-1]
            broken.append(source.broken_between(self.row_stamp, stamps))
        self.row_stamp = end
        twists = navigation[:, 7:13]
        has_twist = navigation[:, 26].astype(bool) & measured
        regressor, basis = np.zeros((len(stamps), 6, 10)), np.zeros((len(stamps), 12, 6, 10))
        if has_twist.any():  # (the momentum rows need a measured twist)
            duals = dual_actions(navigation[has_twist, :3] - self.c0,
                                 navigation[has_twist, 3:7])
            regressor[has_twist] = momentum_regressors(duals, twists[has_twist])
            basis[has_twist] = noise_bases(duals, twists[has_twist])
        return RowBatch(stamps, regressor, basis,
                        navigation[:, 13:25], np.stack(impulses, 1), np.stack(rests, 1),
                        np.stack(walks, 1), np.stack(broken, 1),
                        navigation[:, 25].astype(bool), np.stack(maps, 1),
                        navigation[:, :7], twists, measured, has_twist)

    @staticmethod
    def _joined(history: tuple | None, new: tuple) -> tuple:
        """The last sample of the earlier batch and the new ones (for interpolation)."""
        if history is None:
            return new
        return tuple(np.concatenate([old[-1:], fresh]) for old, fresh in zip(history, new,
                                                                             strict=True))
