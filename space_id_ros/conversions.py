"""Standard messages to and from the plain data the cores exchange (measurements.py).

Conversions are exact (float64 fields, integer-nanosecond stamps), so the node graph and
the in-process loop carry the same numbers. Reading a message checks it first: a message
that is not finite, has the wrong size, names other joints or frames, or carries a
quaternion that is not unit length is refused with a MessageError that says why; the
caller counts the reason and keeps its state.

Reading uses only attribute access, so it works on rclpy messages and on the messages
rosbags deserialises from a bag alike.
"""

import math

import numpy as np

from space_id_common.measurements import Command, Measurement, TargetTruth
from space_id_common.timebase import join, split
from space_id_ros import contract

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


def _quat(q) -> np.ndarray:
    return np.array([q.x, q.y, q.z, q.w], float)


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise MessageError('not_finite', f'{name} has NaN or infinite values')
    return values


def _unit(name: str, quaternion: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(quaternion))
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
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]


def tf_message(m: Measurement, ns: int, message_class):
    """/tf of a step: world -> base_link and world -> target, the poses the odometry of the
    same step carries (`message_class` is tf2_msgs' TFMessage, where it imports)."""
    from geometry_msgs.msg import TransformStamped

    transforms = []
    for child, position, orientation in ((contract.BASE_FRAME, m.base_position,
                                          m.base_orientation),
                                         (contract.TARGET_FRAME, m.target_position,
                                          m.target_orientation)):
        t = TransformStamped()
        set_stamp(t.header, ns, contract.WORLD_FRAME)
        t.child_frame_id = child
        _set_vec(t.transform.translation, position)
        r = t.transform.rotation
        r.x, r.y, r.z, r.w = (float(x) for x in orientation)
        transforms.append(t)
    return message_class(transforms=transforms)


def fill_odometry(msg, ns: int, child: str, position, orientation, twist,
                  pose_sigma=None, twist_sigma=None) -> None:
    set_stamp(msg.header, ns, contract.WORLD_FRAME)
    msg.child_frame_id = child
    _set_vec(msg.pose.pose.position, position)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in orientation)
    _set_vec(msg.twist.twist.linear, twist[:3])
    _set_vec(msg.twist.twist.angular, twist[3:])
    if pose_sigma is not None:
        msg.pose.covariance = np.diag(np.square(pose_sigma)).ravel().tolist()
    if twist_sigma is not None:
        msg.twist.covariance = np.diag(np.square(twist_sigma)).ravel().tolist()


def fill_wrench(msg, ns: int, frame: str, wrench) -> None:
    set_stamp(msg.header, ns, frame)
    _set_vec(msg.wrench.force, wrench[:3])
    _set_vec(msg.wrench.torque, wrench[3:])


def measurement_messages(m: Measurement, ns: int, joint_names, msgs: dict) -> dict:
    """Fill the four measurement messages (JointState, base Odometry, base WrenchStamped,
    target Odometry; passed in `msgs` by topic) from a measurement stamped `ns`."""
    fill_joint_state(msgs[contract.JOINT_STATES], ns, joint_names, m.joint_position,
                     m.joint_velocity, m.joint_effort)
    fill_odometry(msgs[contract.BASE_ODOM], ns, contract.BASE_FRAME, m.base_position,
                  m.base_orientation, m.base_twist)
    fill_wrench(msgs[contract.BASE_WRENCH], ns, contract.BASE_FRAME, m.base_wrench)
    fill_odometry(msgs[contract.TARGET_ODOM], ns, contract.TARGET_FRAME, m.target_position,
                  m.target_orientation, m.target_twist, m.target_pose_sigma,
                  m.target_twist_sigma)
    return msgs


def _joint_arrays(msg, joint_names, fields) -> list[np.ndarray]:
    names = list(msg.name)
    if names != list(joint_names):
        raise MessageError('joint_names', f'joints {names} do not match {list(joint_names)}')
    return [_array(f'{field}', getattr(msg, field), len(joint_names)) for field in fields]


def _odometry(name: str, msg, child: str) -> tuple:
    _frame(f'{name} header', msg.header.frame_id, contract.WORLD_FRAME)
    _frame(f'{name} child', msg.child_frame_id, child)
    position = _finite(f'{name} position', _vec(msg.pose.pose.position))
    orientation = _unit(f'{name} orientation',
                        _finite(f'{name} orientation', _quat(msg.pose.pose.orientation)))
    twist = _finite(f'{name} twist', np.concatenate([_vec(msg.twist.twist.linear),
                                                     _vec(msg.twist.twist.angular)]))
    return position, orientation, twist


def _sigma(name: str, covariance) -> np.ndarray:
    matrix = _array(name, covariance, 36).reshape(6, 6)
    diagonal = np.diag(matrix)
    if np.any(diagonal < 0):
        raise MessageError('covariance', f'{name} has a negative variance')
    return np.sqrt(diagonal)


def measurement_from_messages(step: int, msgs: dict, joint_names) -> Measurement:
    """A measurement from the four messages of one stamp (by topic); MessageError if any
    is malformed or the stamps differ."""
    joint = msgs[contract.JOINT_STATES]
    base = msgs[contract.BASE_ODOM]
    wrench = msgs[contract.BASE_WRENCH]
    target = msgs[contract.TARGET_ODOM]
    ns = stamp_ns(joint.header)
    for topic, msg in msgs.items():
        if stamp_ns(msg.header) != ns:
            raise MessageError('stamp', f'{topic} is stamped {stamp_ns(msg.header)} ns, '
                               f'joint_states {ns} ns')
    q, dq, effort = _joint_arrays(joint, joint_names, ('position', 'velocity', 'effort'))
    base_position, base_orientation, base_twist = _odometry('base/odom', base,
                                                            contract.BASE_FRAME)
    _frame('base/wrench', wrench.header.frame_id, contract.BASE_FRAME)
    base_wrench = _finite('base/wrench', np.concatenate([_vec(wrench.wrench.force),
                                                         _vec(wrench.wrench.torque)]))
    target_position, target_orientation, target_twist = _odometry('target/odom', target,
                                                                  contract.TARGET_FRAME)
    return Measurement(
        step=step, stamp=ns / 1e9, joint_position=q, joint_velocity=dq, joint_effort=effort,
        base_position=base_position, base_orientation=base_orientation, base_twist=base_twist,
        base_wrench=base_wrench, target_position=target_position,
        target_orientation=target_orientation, target_twist=target_twist,
        target_pose_sigma=_sigma('target/odom pose covariance', target.pose.covariance),
        target_twist_sigma=_sigma('target/odom twist covariance', target.twist.covariance))


def wrench_sample_from_messages(msgs: dict) -> tuple:
    """(stamp s, base position, base orientation, base wrench) from a stamp's base wrench
    and, if it came, base odometry (else None, None: the last base pose stands in): what the
    impulse needs when the rest of the stamp was lost."""
    wrench = msgs[contract.BASE_WRENCH]
    ns = stamp_ns(wrench.header)
    position = orientation = None
    base = msgs.get(contract.BASE_ODOM)
    if base is not None:
        if stamp_ns(base.header) != ns:
            raise MessageError('stamp', f'base/odom is stamped {stamp_ns(base.header)} ns, '
                               f'base/wrench {ns} ns')
        position, orientation, _ = _odometry('base/odom', base, contract.BASE_FRAME)
    _frame('base/wrench', wrench.header.frame_id, contract.BASE_FRAME)
    values = _finite('base/wrench', np.concatenate([_vec(wrench.wrench.force),
                                                    _vec(wrench.wrench.torque)]))
    return ns / 1e9, position, orientation, values


# ------------------------------------------------------------------ commands
def command_messages(command: Command, ns: int, joint_names, joint_msg, wrench_msg) -> None:
    """Fill the two command messages, stamped with the measurement time they answer."""
    fill_joint_state(joint_msg, ns, joint_names, [], [], command.joint_torque)
    fill_wrench(wrench_msg, ns, contract.BASE_FRAME, command.base_wrench)


def joint_command_from_message(msg, joint_names) -> tuple[int, np.ndarray]:
    names = list(msg.name)
    if names != list(joint_names):
        raise MessageError('joint_names', f'joints {names} do not match {list(joint_names)}')
    return stamp_ns(msg.header), _array('effort', msg.effort, len(joint_names))


def wrench_command_from_message(msg) -> tuple[int, np.ndarray]:
    _frame('base/wrench_command', msg.header.frame_id, contract.BASE_FRAME)
    wrench = np.concatenate([_vec(msg.wrench.force), _vec(msg.wrench.torque)])
    return stamp_ns(msg.header), _finite('base/wrench_command', wrench)


# ------------------------------------------------------------------ inertia
def fill_inertia(msg, ns: int, mass: float, com, inertia) -> None:
    """geometry_msgs/InertiaStamped: mass, CoM in `target`, inertia about the CoM."""
    set_stamp(msg.header, ns, contract.TARGET_FRAME)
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


def fill_covariance(msg, covariance: np.ndarray, layout_dim_factory,
                    labels: tuple[str, ...] | None = None) -> None:
    """std_msgs/Float64MultiArray holding a row-major square matrix, with its layout; each
    dimension's label lists what its rows (columns) are, comma-separated, when given."""
    covariance = np.asarray(covariance, float)
    n = covariance.shape[0]
    if labels is not None and len(labels) != n:
        raise ValueError(f'labels: {len(labels)} for a {n} x {n} covariance')
    names = ','.join(labels) if labels is not None else ''
    rows, cols = layout_dim_factory(), layout_dim_factory()
    rows.label, rows.size, rows.stride = names or 'row', n, n * n
    cols.label, cols.size, cols.stride = names or 'column', n, n
    msg.layout.dim = [rows, cols]
    msg.layout.data_offset = 0
    msg.data = [x if math.isfinite(x) else float('inf') for x in covariance.ravel().tolist()]
