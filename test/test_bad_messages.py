"""Bad messages: every malformed measurement is refused with its reason and
leaves the estimator's state exactly as it was; the next good one is taken."""

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from space_id_common.measurements import ODOMETRY_STREAMS, Measurement, Reading, readings_of
from space_id_common.robot import load_robot_model
from space_id_common.timebase import to_ns
from space_id_estimator.estimator import EstimatorConfig, MomentumEstimator, preset_config
from space_id_estimator.session import EstimationSession
from space_id_ros import contract
from space_id_ros.assembly import ReadingAssembler
from space_id_ros.conversions import (
    MessageError,
    measurement_messages,
    reading_from_message,
    stamp_ns,
)

PERIOD = 0.005
ROBOT = load_robot_model()
NAMES = ROBOT.joint_names


def _measurement(step: int) -> Measurement:
    t = step * PERIOD
    return Measurement(
        step=step, stamp=t, joint_position=np.linspace(-0.5, 0.5, 6),
        joint_velocity=np.full(6, 1e-3), joint_effort=np.full(6, 2.0),
        base_position=np.zeros(3), base_orientation=np.array([0, 0, 0, 1.0]),
        base_twist=np.zeros(6), base_wrench=np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3]),
        target_position=np.array([4.0 - 0.1 * t, 0.1, -0.2]),
        target_orientation=np.array([0, 0, math.sin(0.01 * t), math.cos(0.01 * t)]),
        target_twist=np.array([-0.1, 0.01, 0, 0.15, 0.04, 0.04]),
        target_pose_sigma=np.full(6, 2e-3), target_twist_sigma=np.full(6, 1e-3))


def _messages(step: int) -> dict:
    msgs = {contract.JOINT_STATES: JointState(), contract.BASE_ODOM: Odometry(),
            contract.BASE_WRENCH: WrenchStamped(), contract.TARGET_ODOM: Odometry()}
    return measurement_messages(_measurement(step), to_ns(step * PERIOD), NAMES, msgs)


def _state(estimator: MomentumEstimator) -> bytes:
    return estimator.snapshot()


def _same(a: bytes, b: bytes) -> bool:
    return a == b


# ------------------------------------------------------------------ corruptions
def _nan(value):
    return st.sampled_from([math.nan, math.inf, -math.inf])


CORRUPTIONS = {
    # name: (topic, how, expected reason)
    'joint_position_nan': (contract.JOINT_STATES, 'position', 'not_finite'),
    'joint_velocity_nan': (contract.JOINT_STATES, 'velocity', 'not_finite'),
    'joint_effort_nan': (contract.JOINT_STATES, 'effort', 'not_finite'),
    'joint_position_size': (contract.JOINT_STATES, 'position_size', 'size'),
    'joint_names_twice': (contract.JOINT_STATES, 'names_twice', 'joint_names'),
    'joint_names_unknown': (contract.JOINT_STATES, 'names_unknown', 'joint_names'),
    'base_position_nan': (contract.BASE_ODOM, 'position', 'not_finite'),
    'base_quaternion': (contract.BASE_ODOM, 'quaternion', 'quaternion'),
    'base_frame': (contract.BASE_ODOM, 'frame', 'frame'),
    'wrench_nan': (contract.BASE_WRENCH, 'force', 'not_finite'),
    'wrench_frame': (contract.BASE_WRENCH, 'frame', 'frame'),
    'target_twist_nan': (contract.TARGET_ODOM, 'twist', 'not_finite'),
    'target_quaternion': (contract.TARGET_ODOM, 'quaternion', 'quaternion'),
    'target_child_frame': (contract.TARGET_ODOM, 'child', 'frame'),
    'target_covariance_size': (contract.TARGET_ODOM, 'covariance_size', 'size'),
    'target_covariance_negative': (contract.TARGET_ODOM, 'covariance_negative',
                                   'covariance'),
}


def _corrupt(msgs: dict, kind: str, data) -> None:
    topic, how, _ = CORRUPTIONS[kind]
    msg = msgs[topic]
    index = data.draw(st.integers(0, 5))
    bad = data.draw(_nan(None))
    if topic == contract.JOINT_STATES:
        if how in ('position', 'velocity', 'effort'):
            values = list(getattr(msg, how))
            values[index] = bad
            setattr(msg, how, values)
        elif how == 'position_size':
            size = data.draw(st.sampled_from([0, 5, 7, 12]))
            msg.position = [0.0] * size
        elif how == 'names_twice':  # one joint named twice, another not at all
            names = list(msg.name)
            j = (index + data.draw(st.integers(1, 5))) % 6
            names[j] = names[index]
            msg.name = names
        else:
            names = list(msg.name)
            names[index] = data.draw(st.text(min_size=1, max_size=8).filter(
                lambda n: n not in NAMES))
            msg.name = names
    elif how == 'position':
        setattr(msg.pose.pose.position, 'xyz'[index % 3], bad)
    elif how == 'twist':
        part = msg.twist.twist.linear if index < 3 else msg.twist.twist.angular
        setattr(part, 'xyz'[index % 3], bad)
    elif how == 'force':
        setattr(msg.wrench.force if index < 3 else msg.wrench.torque, 'xyz'[index % 3], bad)
    elif how == 'quaternion':
        scale = data.draw(st.floats(0.0, 2.0).filter(lambda s: abs(s - 1) > 1e-3))
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = o.x * scale, o.y * scale, o.z * scale, o.w * scale
    elif how == 'frame':
        msg.header.frame_id = data.draw(st.sampled_from(['map', 'odom', 'tool', '']))
    elif how == 'child':
        msg.child_frame_id = data.draw(st.sampled_from(['base_link', 'world', 'target2']))
    elif how == 'covariance_size':
        # a float64[36] field refuses another length at assignment already; the reader
        # must still refuse what a bag or another middleware could carry
        msgs[topic] = _Resized(msg, data.draw(st.sampled_from([0, 6, 35, 37])))
    elif how == 'covariance_negative':
        covariance = list(msg.twist.covariance)
        covariance[7 * index] = -1e-6
        msg.twist.covariance = covariance


class _Resized:
    """An Odometry look-alike whose pose covariance has another length (as a bag read by
    another library could deliver)."""

    def __init__(self, msg, size: int) -> None:
        self._msg = msg
        self.pose = type('Pose', (), {'pose': msg.pose.pose, 'covariance': [0.0] * size})()

    def __getattr__(self, name):
        return getattr(self._msg, name)


def _assembler(estimator) -> ReadingAssembler:
    """The node's path: messages checked, then merged and ingested by a session."""
    session = EstimationSession(estimator, 1_000_000_000)
    return ReadingAssembler(NAMES, session.add, refusal=session.refusal)


@settings(max_examples=160, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_a_malformed_measurement_is_refused_and_changes_nothing(kind, data):
    estimator = MomentumEstimator(ROBOT, EstimatorConfig(wrench_sigma=(0.5, 0.5)))
    assembler = _assembler(estimator)
    steps = data.draw(st.integers(1, 150))
    for step in range(steps):
        for topic, msg in _messages(step).items():
            assembler.add(topic, msg)
    before, samples = _state(estimator), estimator.samples
    bad = _messages(steps)
    _corrupt(bad, kind, data)
    for topic, msg in bad.items():
        assembler.add(topic, msg)
    assert _same(before, _state(estimator)), kind
    assert assembler.rejected[CORRUPTIONS[kind][2]] == 1, (kind, dict(assembler.rejected))
    # the next good sample is taken, and the good messages of the bad one's stamp too
    for topic, msg in _messages(steps + 1).items():
        assembler.add(topic, msg)
    lost = CORRUPTIONS[kind][0] == contract.TARGET_ODOM
    assert estimator.samples == samples + (1 if lost else 2)


@settings(max_examples=60, deadline=None)
@given(back=st.integers(0, 40), topic=st.sampled_from(contract.topics_of(ODOMETRY_STREAMS)),
       steps=st.integers(45, 120))
def test_duplicate_and_out_of_order_stamps_are_refused(back, topic, steps):
    estimator = MomentumEstimator(ROBOT)
    assembler = _assembler(estimator)
    for step in range(steps):
        for name, msg in _messages(step).items():
            assembler.add(name, msg)
    before = _state(estimator)
    old = _messages(steps - 1 - back)[topic]  # same stamp (back = 0) or older
    assembler.add(topic, old)
    assert _same(before, _state(estimator))
    reason = 'duplicate' if back == 0 else 'out_of_order'
    assert dict(assembler.rejected) == {reason: 1}
    # the stream goes on: the next stamp of every topic is taken
    for name, msg in _messages(steps).items():
        assembler.add(name, msg)
    assert estimator.samples == steps + 1


def test_estimator_core_refuses_a_sample_that_does_not_advance_time():
    """A zero or negative time step reaching the core directly (not through the stamp
    checks) is refused too: the impulse would be wrong."""
    estimator = MomentumEstimator(ROBOT)
    for step in range(10):
        estimator.ingest(_measurement(step))
    before = _state(estimator)
    for stamp in (9 * PERIOD, 8 * PERIOD):
        with pytest.raises(ValueError, match='time step'):
            estimator.ingest(replace(_measurement(9), stamp=stamp))
        assert _same(before, _state(estimator))


def test_stamps_survive_the_round_trip_exactly():
    for step in (0, 1, 3, 1999, 12000, 7_200_000):
        msgs = _messages(step)
        assert stamp_ns(msgs[contract.JOINT_STATES].header) == step * 5_000_000


def test_tf_of_a_step_carries_the_poses_of_its_odometry():
    from space_id_ros.conversions import tf_message

    class TFMessage:  # tf2_msgs is not in the PyPI stack; the sim uses it where it imports
        def __init__(self, transforms):
            self.transforms = transforms

    m = _measurement(3)
    msg = tf_message(readings_of(m, 15_000_000), TFMessage)
    base, target = msg.transforms
    assert (base.header.frame_id, base.child_frame_id) == ('world', 'base_link')
    assert (target.header.frame_id, target.child_frame_id) == ('world', 'target')
    assert (target.header.stamp.sec, target.header.stamp.nanosec) == (0, 15_000_000)
    t, r = target.transform.translation, target.transform.rotation
    np.testing.assert_array_equal([t.x, t.y, t.z], m.target_position)
    np.testing.assert_array_equal([r.x, r.y, r.z, r.w], m.target_orientation)


def test_tf_of_readings_without_odometry_is_none_and_each_transform_has_its_own_stamp():
    from space_id_ros.conversions import tf_message

    class TFMessage:
        def __init__(self, transforms):
            self.transforms = transforms

    joints, base, wrench, _ = readings_of(_measurement(3), 15_000_000)
    target = readings_of(_measurement(1), 5_000_000)[3]
    assert tf_message([joints, wrench], TFMessage) is None
    stamps = [(t.child_frame_id, t.header.stamp.nanosec)
              for t in tf_message([base, target], TFMessage).transforms]
    assert stamps == [('base_link', 15_000_000), ('target', 5_000_000)]


def test_a_reading_survives_the_round_trip_through_its_message_exactly():
    from space_id_ros.conversions import reading_from_message, reading_message

    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    for reading in readings_of(_measurement(7), 35_000_000):
        topic = contract.SENSOR_TOPICS[reading.sensor]
        msg = kinds[topic]()
        reading_message(reading, NAMES, msg)
        back = reading_from_message(topic, msg, NAMES)
        assert isinstance(back, Reading) and back.sensor == reading.sensor
        assert back.stamp_ns == 35_000_000
        for name, value in reading.values.items():
            np.testing.assert_allclose(back.values[name], value, rtol=0, atol=1e-15)


def test_a_measurement_ingested_whole_equals_its_readings_one_by_one():
    """`ingest` pushes a measurement's four samples in one go; the state must be the one
    `ingest_reading` of its readings gives, and a stamp that does not advance every stream is
    refused with nothing changed (not three streams taken and the fourth refused)."""
    config = EstimatorConfig(sources=('base_wrench', 'joint_effort'), block=0.05)
    whole, by_reading = MomentumEstimator(ROBOT, config), MomentumEstimator(ROBOT, config)
    for step in range(1, 60):
        whole.ingest(_measurement(step))
        for reading in readings_of(_measurement(step)):
            by_reading.ingest_reading(reading)
    assert whole.blocks > 0
    assert _same(_state(whole), _state(by_reading))
    # the navigation stream ahead of the others: the next measurement is not after it
    ahead = readings_of(_measurement(61))[3]
    whole.ingest_reading(ahead)
    before = _state(whole)
    with pytest.raises(ValueError, match='navigation: time step'):
        whole.ingest(_measurement(60))
    assert _same(_state(whole), before)


@pytest.mark.parametrize('far', [1e3, 1e5, 1e6])
def test_weights_at_a_body_kilometres_away_are_finite(far):
    """Data that no body explains give a wild early estimate (a first run on a CPU whose
    rounding differs met one 2.6 km away); its row covariance is singular to the last bit,
    and the estimator must weigh on rather than raise out of a node's callback."""
    estimator = MomentumEstimator(ROBOT, EstimatorConfig(sources=('base_wrench',
                                                                  'joint_effort'), block=0.05))
    for step in range(1, 30):
        estimator.ingest(_measurement(step))
    estimator.hold_weights(pin.Inertia(1.0, np.array([far, 0.0, 0.0]),
                                       np.eye(3)).toDynamicParameters())
    assert all(np.all(np.isfinite(block.weight)) for block in estimator.window)
    for step in range(30, 40):
        estimator.ingest(_measurement(step))
    estimate = estimator.solve()
    assert estimate is None or np.all(np.isfinite(estimate.theta))


def test_joint_states_are_matched_by_name_in_any_order_with_extra_joints_and_no_efforts():
    """A stack's JointState: the arm's joints in another order, a gripper joint beside them,
    and (without joint-effort rows) no efforts: the same reading as the model-ordered one."""
    msg = _messages(7)[contract.JOINT_STATES]
    expected = reading_from_message(contract.JOINT_STATES, msg, NAMES)
    order = [5, 2, 0, 4, 1, 3]
    stack = _messages(7)[contract.JOINT_STATES]
    stack.name = ['gripper', *(NAMES[i] for i in order)]
    stack.position = [0.03, *(msg.position[i] for i in order)]
    stack.velocity = [0.0, *(msg.velocity[i] for i in order)]
    stack.effort = [1.0, *(msg.effort[i] for i in order)]
    got = reading_from_message(contract.JOINT_STATES, stack, NAMES)
    for key, value in expected.values.items():
        np.testing.assert_array_equal(got.values[key], value, err_msg=key)
    stack.effort = []
    with pytest.raises(MessageError, match='effort'):  # joint-effort rows need them
        reading_from_message(contract.JOINT_STATES, stack, NAMES)
    bare = reading_from_message(contract.JOINT_STATES, stack, NAMES, require_effort=False)
    np.testing.assert_array_equal(bare.values['joint_position'],
                                  expected.values['joint_position'])
    assert np.isnan(bare.values['joint_effort']).all()
    stack.name = ['gripper', *(NAMES[i] for i in order[:-1])]  # an arm joint missing
    stack.position, stack.velocity = stack.position[:-1], stack.velocity[:-1]
    with pytest.raises(MessageError, match='missing'):
        reading_from_message(contract.JOINT_STATES, stack, NAMES, require_effort=False)


def test_each_rejection_reason_is_logged_within_one_throttle_window():
    """A stack's extra-joint JointState and its map-framed odometry: two reasons, both
    logged at once (one throttle for all kept the second silent), each then throttled."""
    lines = []
    logger = type('Logger', (), {'warn': lambda self, text: lines.append(text)})()
    assembler = ReadingAssembler(NAMES, lambda reading: None, logger)
    for step in range(3):
        msgs = _messages(step)
        msgs[contract.JOINT_STATES].name = ['a', 'b', 'c', 'd', 'e', 'f']
        msgs[contract.BASE_ODOM].header.frame_id = 'map'
        for topic, msg in msgs.items():
            assembler.add(topic, msg)
    assert dict(assembler.rejected) == {'joint_names': 3, 'frame': 3}
    assert len(lines) == 2
    assert any('joint_names' in line for line in lines)
    assert any('frame' in line and 'map' in line for line in lines)


def test_the_navigation_noise_is_the_messages_covariance_or_else_the_stated_figures():
    """A filled covariance is the sigma the sample is weighed by; an empty (all zero) one
    is not a perfect sensor but the preset's stated figures; an asymmetric one is refused."""
    estimator = MomentumEstimator(ROBOT, preset_config('nominal'))
    session = EstimationSession(estimator, 1_000_000_000)
    assembler = ReadingAssembler(NAMES, session.add, refusal=session.refusal)
    for step in range(20):
        msgs = _messages(step)
        if step >= 10:
            msgs[contract.TARGET_ODOM].pose.covariance = [0.0] * 36
            msgs[contract.TARGET_ODOM].twist.covariance = [0.0] * 36
        for topic, msg in msgs.items():
            assembler.add(topic, msg)
    n = estimator.noise_from  # samples of each part (pose, twist) by where its noise came from
    assert n['pose_message'] == n['twist_message'] == 10
    assert n['pose_stated'] == n['twist_stated'] >= 9
    bad = _messages(20)[contract.TARGET_ODOM]
    covariance = list(bad.pose.covariance)
    covariance[1] = 1e-6  # (0, 1) without (1, 0)
    bad.pose.covariance = covariance
    with pytest.raises(MessageError, match='not symmetric'):
        reading_from_message(contract.TARGET_ODOM, bad, NAMES)


def test_the_frames_are_the_stacks_own_and_a_wrong_one_names_both():
    """A stack's frames (map, chaser/base, client) by parameter: its messages are taken,
    the default-framed ones refused naming the frame expected and the one received."""
    frames = contract.Frames('map', 'chaser/base', 'client')
    msgs = _messages(3)
    base, wrench, target = (msgs[t] for t in (contract.BASE_ODOM, contract.BASE_WRENCH,
                                               contract.TARGET_ODOM))
    expected = reading_from_message(contract.TARGET_ODOM, target, NAMES)
    base.header.frame_id = target.header.frame_id = 'map'
    base.child_frame_id, wrench.header.frame_id = 'chaser/base', 'chaser/base'
    target.child_frame_id = 'client'
    got = reading_from_message(contract.TARGET_ODOM, target, NAMES, frames=frames)
    np.testing.assert_array_equal(got.values['target_position'],
                                  expected.values['target_position'])
    reading_from_message(contract.BASE_ODOM, base, NAMES, frames=frames)
    reading_from_message(contract.BASE_WRENCH, wrench, NAMES, frames=frames)
    with pytest.raises(MessageError, match="'map', expected 'world'"):
        reading_from_message(contract.TARGET_ODOM, target, NAMES)
