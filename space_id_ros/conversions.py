"""Standard messages to and from the plain data the cores exchange (measurements.py).

Conversions are exact (float64 fields, integer-nanosecond stamps), so the node graph and
the in-process loop carry the same numbers. Reading a message checks it first: a message
that is not finite, has the wrong size, names other joints or frames, or carries a
quaternion that is not unit length is refused with a MessageError that says why; the
caller counts the reason and keeps its state.

Reading uses only attribute access, so it works on rclpy messages and on the messages
rosbags deserialises from a bag alike.
"""

import array
import math

import numpy as np

from space_id_common.measurements import Command, Measurement, Reading, TargetTruth, readings_of
from space_id_common.timebase import join, split
from space_id_ros import contract
from space_id_ros.wire import Wire

QUATERNION_TOLERANCE = 1e-6


class MessageError(ValueError):
    """A message the graph refuses; `reason` is a short key for the diagnostics counters."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f'{reason}: {detail}')
        self.reason = reason


# ------------------------------------------------------------------ small helpers
def stamp_ns(header) -> int:
    return join(header.stamp.sec, header.stamp.nanosec)


def set_stamp(header, ns: int, frame_id: str) -> None:
    header.stamp.sec, header.stamp.nanosec = split(ns)
    header.frame_id = frame_id


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], float)


def _set_vec(target, values) -> None:
    target.x, target.y, target.z = (float(x) for x in values)


def _doubles(values) -> array.array:
    """A float64 sequence field in one go: rclpy's generated setter takes an array('d') as
    it is, where a list is checked element by element (a message per sensor per step)."""
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=float).tobytes())
    return out


def _covariance(sigma) -> np.ndarray:
    """A 6 x 6 diagonal covariance as the float64 array a fixed-size field takes as it is."""
    return np.diag(np.square(np.asarray(sigma, float))).ravel()


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.isfinite(values).all():
        raise MessageError('not_finite', f'{name} has NaN or infinite values')
    return values


def _unit(name: str, quaternion: np.ndarray) -> np.ndarray:
    norm = math.sqrt(float(quaternion @ quaternion))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError('quaternion', f'{name} has norm {norm:.9g}, not 1')
    return quaternion


def _frame(name: str, actual: str, expected: str) -> None:
    if actual != expected:
        raise MessageError('frame', f'{name} is in frame {actual!r}, expected {expected!r}')


def _array(name: str, values, size: int) -> np.ndarray:
    out = np.asarray(values, float)
    if out.shape != (size,):
        raise MessageError('size', f'{name} has {out.size} values, expected {size}')
    return _finite(name, out)


# ------------------------------------------------------------------ measurements
def fill_joint_state(msg, ns: int, names, position, velocity, effort) -> None:
    set_stamp(msg.header, ns, '')
    if msg.name != list(names):  # a preallocated message keeps its names
        msg.name = list(names)
    msg.position = _doubles(position)
    msg.velocity = _doubles(velocity)
    msg.effort = _doubles(effort)


def tf_message(readings, message_class, frames: contract.Frames = contract.DEFAULT_FRAMES):
    """/tf of the poses among `readings` (the odometry, the target's pose-only
    navigation): world -> base and world -> target (`frames`), each stamped and posed as
    its message (`message_class` is tf2_msgs' TFMessage, where it imports); None when there
    is none."""
    from geometry_msgs.msg import TransformStamped

    transforms = []
    for reading in readings:
        if reading.sensor not in ('base_odom', 'target_odom', 'target_pose'):
            continue
        prefix = reading.sensor.split('_')[0]
        t = TransformStamped()
        set_stamp(t.header, reading.stamp_ns, frames.world)
        t.child_frame_id = frames.base if prefix == 'base' else frames.target
        _set_vec(t.transform.translation, reading.values[f'{prefix}_position'])
        r = t.transform.rotation
        r.x, r.y, r.z, r.w = (float(x) for x in reading.values[f'{prefix}_orientation'])
        transforms.append(t)
    return message_class(transforms=transforms) if transforms else None


def fill_odometry(msg, ns: int, child: str, position, orientation, twist,
                  pose_sigma=None, twist_sigma=None, world: str = contract.WORLD_FRAME) -> None:
    set_stamp(msg.header, ns, world)
    msg.child_frame_id = child
    _set_vec(msg.pose.pose.position, position)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in orientation)
    _set_vec(msg.twist.twist.linear, twist[:3])
    _set_vec(msg.twist.twist.angular, twist[3:])
    if pose_sigma is not None:
        msg.pose.covariance = _covariance(pose_sigma)
    if twist_sigma is not None:
        msg.twist.covariance = _covariance(twist_sigma)


def fill_pose(msg, ns: int, position, orientation, sigma=None,
              world: str = contract.WORLD_FRAME) -> None:
    """geometry_msgs/PoseWithCovarianceStamped: the pose in `world`, its covariance the
    diagonal of `sigma` squared (x, y, z, rotation about x, y, z; None: left as it is)."""
    set_stamp(msg.header, ns, world)
    _set_vec(msg.pose.pose.position, position)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in orientation)
    if sigma is not None:
        msg.pose.covariance = _covariance(sigma)


def fill_wrench(msg, ns: int, frame: str, wrench) -> None:
    set_stamp(msg.header, ns, frame)
    _set_vec(msg.wrench.force, wrench[:3])
    _set_vec(msg.wrench.torque, wrench[3:])


def reading_message(reading: Reading, joint_names, msg,
                    frames: contract.Frames = contract.DEFAULT_FRAMES) -> None:
    """Fill the message of one sensor's reading (JointState, base Odometry, base
    WrenchStamped, target Odometry or target PoseWithCovarianceStamped) in `frames`,
    stamped with the time it measured."""
    ns, v = reading.stamp_ns, reading.values
    if reading.sensor == 'joint_states':
        fill_joint_state(msg, ns, joint_names, v['joint_position'], v['joint_velocity'],
                         v['joint_effort'])
    elif reading.sensor == 'base_odom':
        fill_odometry(msg, ns, frames.base, v['base_position'],
                      v['base_orientation'], v['base_twist'], world=frames.world)
    elif reading.sensor == 'base_wrench':
        fill_wrench(msg, ns, frames.base, v['base_wrench'])
    elif reading.sensor == 'target_odom':
        fill_odometry(msg, ns, frames.target, v['target_position'],
                      v['target_orientation'], v['target_twist'], v['target_pose_sigma'],
                      v['target_twist_sigma'], frames.world)
    elif reading.sensor == 'target_pose':
        fill_pose(msg, ns, v['target_position'], v['target_orientation'],
                  v['target_pose_sigma'], frames.world)
    else:
        raise ValueError(f'sensor: {reading.sensor!r} is no measurement sensor')


# a reading's numbers by the message field they start at and how many (`Wire.view`; None:
# the whole sequence, one per joint)
_SENSOR_FIELDS = {
    'joint_states': (('position', 'joint_position', None),
                     ('velocity', 'joint_velocity', None), ('effort', 'joint_effort', None)),
    'base_odom': (('pose.pose.position.x', 'base_position', 3),
                  ('pose.pose.orientation.x', 'base_orientation', 4),
                  ('twist.twist.linear.x', 'base_twist', 6)),
    'base_wrench': (('wrench.force.x', 'base_wrench', 6),),
    'target_odom': (('pose.pose.position.x', 'target_position', 3),
                    ('pose.pose.orientation.x', 'target_orientation', 4),
                    ('twist.twist.linear.x', 'target_twist', 6),
                    ('pose.covariance', 'target_pose_sigma', 36),
                    ('twist.covariance', 'target_twist_sigma', 36)),
    'target_pose': (('pose.pose.position.x', 'target_position', 3),
                    ('pose.pose.orientation.x', 'target_orientation', 4),
                    ('pose.covariance', 'target_pose_sigma', 36)),
}
_SIGMAS = ('target_pose_sigma', 'target_twist_sigma')


def _probe(n: int) -> np.ndarray:
    """Distinct non-zero numbers, for a prototype whose layout is checked."""
    return 1.0 + 0.25 * np.arange(n)


class SensorWires:
    """The measurement messages kept serialised (wire.py): `serialized(reading)` is what
    `reading_message` fills, as the bytes rclpy would publish for it."""

    def __init__(self, joint_names, messages: dict,
                 frames: contract.Frames = contract.DEFAULT_FRAMES) -> None:
        """`messages`: an empty message of each measurement topic published (a run's
        streams: one navigation topic), by topic; `frames`: the frames they are in."""
        self.wires, self.fields = {}, {}
        for sensor, fields in _SENSOR_FIELDS.items():
            if contract.SENSOR_TOPICS[sensor] not in messages:
                continue
            # a prototype with distinct numbers in every field (its layout is checked)
            values = {key: _probe(len(joint_names) if count is None else
                                  6 if key in _SIGMAS else count) + 10 * i
                      for i, (_, key, count) in enumerate(fields)}
            for key in values:
                if key.endswith('orientation'):
                    values[key] = np.array([0.5, 0.5, 0.5, 0.5])
            msg = messages[contract.SENSOR_TOPICS[sensor]]
            reading_message(Reading(sensor, 1, values), joint_names, msg, frames)
            wire = self.wires[sensor] = Wire(msg)
            self.fields[sensor] = [(wire.view(path, count), key) for path, key, count in
                                   _SENSOR_FIELDS[sensor]]

    def serialized(self, reading: Reading) -> bytes:
        wire, values = self.wires[reading.sensor], reading.values
        wire.stamp(reading.stamp_ns)
        for view, key in self.fields[reading.sensor]:
            view[:] = _covariance(values[key]) if key in _SIGMAS else values[key]
        return wire.data()


def measurement_messages(m: Measurement, ns: int, joint_names, msgs: dict,
                         frames: contract.Frames = contract.DEFAULT_FRAMES) -> dict:
    """Fill the measurement messages (passed in `msgs` by topic: the four of a run, with
    target/odom or target/pose) of a measurement of every sensor stamped `ns`, in
    `frames`."""
    sensors = tuple(contract.TOPIC_SENSORS[topic] for topic in msgs)
    for reading in readings_of(m, ns, sensors):
        reading_message(reading, joint_names, msgs[contract.SENSOR_TOPICS[reading.sensor]],
                        frames)
    return msgs


def _joint_arrays(msg, joint_names, fields, optional: tuple[str, ...] = ()) -> list[np.ndarray]:
    """The model's joints' values of each field, matched by name: any order, extra joints
    (a gripper's, a passive one) ignored, each of the model's joints present once. A field
    in `optional` may be empty (NaN for every joint then)."""
    names = list(msg.name)
    index = None  # the model's order already (the sim's and most stacks')
    if names != list(joint_names):
        where = {name: i for i, name in enumerate(names)}
        missing = [name for name in joint_names if name not in where]
        if missing or len(where) != len(names):
            detail = f'{missing} missing' if missing else 'a joint named twice'
            raise MessageError('joint_names', f'joints {names}: {detail} (the model has '
                               f'{list(joint_names)})')
        index = [where[name] for name in joint_names]
    out = []
    for field in fields:
        values = getattr(msg, field)
        if field in optional and len(values) == 0:
            out.append(np.full(len(joint_names), np.nan))
            continue
        array = _array(field, values, len(names))
        out.append(array if index is None else array[index])
    return out


def _odometry(name: str, msg, child: str, world: str = contract.WORLD_FRAME) -> tuple:
    _frame(f'{name} header', msg.header.frame_id, world)
    _frame(f'{name} child', msg.child_frame_id, child)
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    # one array, one finiteness check (a message per sensor per step); the part that is
    # not finite is named only when one is not
    values = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w, lin.x, lin.y, lin.z, ang.x, ang.y,
                       ang.z])
    if not np.isfinite(values).all():
        for part, index in (('position', slice(0, 3)), ('orientation', slice(3, 7)),
                            ('twist', slice(7, 13))):
            _finite(f'{name} {part}', values[index])
    return values[:3], _unit(f'{name} orientation', values[3:7]), values[7:]


def _pose(name: str, msg, world: str = contract.WORLD_FRAME) -> tuple:
    """(position, unit quaternion) of a PoseWithCovarianceStamped in `world`, checked."""
    _frame(f'{name} header', msg.header.frame_id, world)
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    values = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    if not np.isfinite(values).all():
        for part, index in (('position', slice(0, 3)), ('orientation', slice(3, 7))):
            _finite(f'{name} {part}', values[index])
    return values[:3], _unit(f'{name} orientation', values[3:7])


def _sigma(name: str, covariance) -> np.ndarray | None:
    """The per-component sigma of a row-major 6 x 6 covariance, checked: symmetric, no
    negative variance, positive semi-definite; None when it is not filled (all zero, the
    ROS convention for unknown: the estimator's stated figures apply)."""
    matrix = _array(name, covariance, 36).reshape(6, 6)
    if not matrix.any():
        return None
    diagonal = np.diag(matrix)
    if (diagonal < 0).any():
        raise MessageError('covariance', f'{name} has a negative variance')
    scale = np.abs(matrix).max()
    if np.abs(matrix - matrix.T).max() > 1e-9 * scale:
        raise MessageError('covariance', f'{name} is not symmetric')
    # a diagonal one (the sim's, most stacks') is positive semi-definite already; else
    # its smallest eigenvalue says (no variance of a combination below zero)
    if np.count_nonzero(matrix) > np.count_nonzero(diagonal) and \
            np.linalg.eigvalsh(matrix)[0] < -1e-9 * scale:
        raise MessageError('covariance', f'{name} is not positive semi-definite')
    return np.sqrt(diagonal)


def reading_from_message(topic: str, msg, joint_names, require_effort: bool = True,
                         frames: contract.Frames = contract.DEFAULT_FRAMES) -> Reading:
    """The reading of one measurement message (by its topic's name in the contract), in
    `frames`; MessageError naming what is malformed (a wrong frame: the one expected and
    the one received). Joint efforts may be left empty unless `require_effort` (the
    estimator's joint-effort rows need them)."""
    ns = stamp_ns(msg.header)
    if topic == contract.JOINT_STATES:
        q, dq, effort = _joint_arrays(msg, joint_names, ('position', 'velocity', 'effort'),
                                      optional=() if require_effort else ('effort',))
        values = {'joint_position': q, 'joint_velocity': dq, 'joint_effort': effort}
    elif topic == contract.BASE_ODOM:
        values = dict(zip(('base_position', 'base_orientation', 'base_twist'),
                          _odometry('base/odom', msg, frames.base, frames.world), strict=True))
    elif topic == contract.BASE_WRENCH:
        _frame('base/wrench', msg.header.frame_id, frames.base)
        values = {'base_wrench': _finite('base/wrench', np.concatenate(
            [_vec(msg.wrench.force), _vec(msg.wrench.torque)]))}
    elif topic == contract.TARGET_ODOM:
        position, orientation, twist = _odometry('target/odom', msg, frames.target,
                                                 frames.world)
        values = {'target_position': position, 'target_orientation': orientation,
                  'target_twist': twist,
                  'target_pose_sigma': _sigma('target/odom pose covariance',
                                              msg.pose.covariance),
                  'target_twist_sigma': _sigma('target/odom twist covariance',
                                               msg.twist.covariance)}
    elif topic == contract.TARGET_POSE:
        position, orientation = _pose('target/pose', msg, frames.world)
        values = {'target_position': position, 'target_orientation': orientation,
                  'target_pose_sigma': _sigma('target/pose covariance', msg.pose.covariance)}
    else:
        raise ValueError(f'topic: {topic!r} is no measurement topic')
    return Reading(contract.TOPIC_SENSORS[topic], ns, values)


# ------------------------------------------------------------------ commands
def command_messages(command: Command, ns: int, joint_names, joint_msg, wrench_msg,
                     base_frame: str = contract.BASE_FRAME) -> None:
    """Fill the two command messages (the wrench in `base_frame`), stamped with the
    measurement time they answer."""
    fill_joint_state(joint_msg, ns, joint_names, [], [], command.joint_torque)
    fill_wrench(wrench_msg, ns, base_frame, command.base_wrench)


class CommandWires:
    """The two command messages kept serialised (wire.py): `serialized(command, ns)` gives
    the bytes of what `command_messages` fills."""

    def __init__(self, joint_names, joint_msg, wrench_msg,
                 base_frame: str = contract.BASE_FRAME) -> None:
        """`joint_msg`, `wrench_msg`: an empty JointState and WrenchStamped."""
        probe = Command(0, 0.0, _probe(len(joint_names)), _probe(6) + 9)
        command_messages(probe, 1, joint_names, joint_msg, wrench_msg, base_frame)
        self.joint, self.wrench = Wire(joint_msg), Wire(wrench_msg)
        self._torque = self.joint.view('effort')
        self._wrench = self.wrench.view('wrench.force.x', 6)

    def serialized(self, command: Command, ns: int) -> tuple[bytes, bytes]:
        self.joint.stamp(ns)
        self.wrench.stamp(ns)
        self._torque[:] = command.joint_torque
        self._wrench[:] = command.base_wrench
        return self.joint.data(), self.wrench.data()


class WrenchWire:
    """A geometry_msgs/WrenchStamped in one frame kept serialised (wire.py): `serialized`
    gives the bytes of what `fill_wrench` fills."""

    def __init__(self, msg, frame: str) -> None:
        fill_wrench(msg, 1, frame, _probe(6))
        self.wire = Wire(msg)
        self._wrench = self.wire.view('wrench.force.x', 6)

    def serialized(self, ns: int, wrench) -> bytes:
        self.wire.stamp(ns)
        self._wrench[:] = wrench
        return self.wire.data()


def joint_command_from_message(msg, joint_names) -> tuple[int, np.ndarray]:
    names = list(msg.name)
    if names != list(joint_names):
        raise MessageError('joint_names', f'joints {names} do not match {list(joint_names)}')
    return stamp_ns(msg.header), _array('effort', msg.effort, len(joint_names))


def wrench_command_from_message(msg, base_frame: str = contract.BASE_FRAME
                                ) -> tuple[int, np.ndarray]:
    _frame('base/wrench_command', msg.header.frame_id, base_frame)
    wrench = np.concatenate([_vec(msg.wrench.force), _vec(msg.wrench.torque)])
    return stamp_ns(msg.header), _finite('base/wrench_command', wrench)


# ------------------------------------------------------------------ inertia
def fill_inertia(msg, ns: int, mass: float, com, inertia,
                 frame: str = contract.TARGET_FRAME) -> None:
    """geometry_msgs/InertiaStamped: mass, CoM in the target's `frame`, inertia about the
    CoM."""
    set_stamp(msg.header, ns, frame)
    i = np.asarray(inertia, float)
    msg.inertia.m = float(mass)
    _set_vec(msg.inertia.com, com)
    msg.inertia.ixx, msg.inertia.ixy, msg.inertia.ixz = float(i[0, 0]), float(i[0, 1]), \
        float(i[0, 2])
    msg.inertia.iyy, msg.inertia.iyz, msg.inertia.izz = float(i[1, 1]), float(i[1, 2]), \
        float(i[2, 2])


def inertia_from_message(msg) -> TargetTruth:
    n = msg.inertia
    inertia = np.array([[n.ixx, n.ixy, n.ixz], [n.ixy, n.iyy, n.iyz], [n.ixz, n.iyz, n.izz]])
    return TargetTruth(float(n.m), _vec(n.com), inertia)


COVARIANCE_STAMP = 'stamp_ns='  # the label of the covariance's leading dimension, + the ns


def fill_covariance(msg, covariance: np.ndarray, layout_dim_factory,
                    labels: tuple[str, ...] | None = None, stamp_ns: int | None = None) -> None:
    """std_msgs/Float64MultiArray holding a row-major square matrix, with its layout; each
    dimension's label lists what its rows (columns) are, comma-separated, when given. With
    `stamp_ns`, the matrix is a (1, n, n) array whose leading dimension is labelled with the
    stamp of the estimate it belongs to (`stamp_ns=<ns>`): a reader pairs the two by it."""
    covariance = np.asarray(covariance, float)
    n = covariance.shape[0]
    if labels is not None and len(labels) != n:
        raise ValueError(f'labels: {len(labels)} for a {n} x {n} covariance')
    names = ','.join(labels) if labels is not None else ''
    dims = []
    if stamp_ns is not None:
        stamp = layout_dim_factory()
        stamp.label, stamp.size, stamp.stride = f'{COVARIANCE_STAMP}{int(stamp_ns)}', 1, n * n
        dims.append(stamp)
    rows, cols = layout_dim_factory(), layout_dim_factory()
    rows.label, rows.size, rows.stride = names or 'row', n, n * n
    cols.label, cols.size, cols.stride = names or 'column', n, n
    msg.layout.dim = [*dims, rows, cols]
    msg.layout.data_offset = 0
    msg.data = [x if math.isfinite(x) else float('inf') for x in covariance.ravel().tolist()]


def covariance_from_message(msg) -> tuple[int | None, tuple[str, ...], np.ndarray]:
    """(stamp ns or None, row labels, n x n matrix) of a covariance fill_covariance wrote;
    MessageError if the layout is not a square matrix."""
    dims = list(msg.layout.dim)
    stamp = None
    if dims and dims[0].label.startswith(COVARIANCE_STAMP) and dims[0].size == 1:
        stamp = int(dims.pop(0).label[len(COVARIANCE_STAMP):])
    if len(dims) != 2 or dims[0].size != dims[1].size or \
            len(msg.data) != dims[0].size ** 2 + msg.layout.data_offset:
        raise MessageError('covariance', f'layout {[d.label for d in msg.layout.dim]} is not '
                           'a square matrix')
    n = dims[0].size
    matrix = np.asarray(msg.data[msg.layout.data_offset:], float).reshape(n, n)
    return stamp, tuple(dims[0].label.split(',')), matrix
