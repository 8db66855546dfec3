"""Pose-only relative navigation (scenario `sensors: target_pose`, the `pose_only` set).

Checked: a scenario's navigation is target_odom or target_pose, both together and a rate
<= 0 refused in one line naming the key; the `pose_only` set; the sensors a run and its row
sources have (one navigation sensor); PoseWithCovarianceStamped to and from its reading,
exact, an all-zero covariance read as unknown and a malformed one refused with its reason;
the sim's pose readings at 5 Hz, 100 ms late, no odometry, the same noise draws as an
odometry run's pose; the twist fitted to poses, exact on a constant-twist screw; the
controller's inputs from poses; /tf and the bag's navigation from target/pose.
"""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from space_id_bringup import cli
from space_id_common.measurements import (
    FIELDS,
    SOURCE_SENSORS,
    Command,
    Reading,
    measurement_of,
    sensors_for,
    streams_of,
)
from space_id_common.noise import PRESETS
from space_id_common.scenario import (
    SENSOR_PRESETS,
    SENSORS,
    ScenarioError,
    SensorSpec,
    load_scenario,
    parse_scenario,
    with_overrides,
)
from space_id_common.schedule import SensorSchedule
from space_id_control.inputs import ControllerInputs
from space_id_control.pose_twist import PoseTwistFilter
from space_id_ros import contract
from space_id_ros.assembly import ReadingAssembler
from space_id_ros.conversions import (
    MessageError,
    SensorWires,
    reading_from_message,
    reading_message,
    tf_message,
)
from space_id_sim.simulator import Simulator

TARGET = {'mass': 100.0, 'com': [0.5, 0.5, 0.5],
          'inertia': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]}
NAMES = [f'joint{i}' for i in range(1, 7)]
MS = 1_000_000


@pytest.fixture(scope='module')
def paper_cube(repo_root):
    return load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')


def _refusal(sensors) -> str:
    with pytest.raises(ScenarioError) as info:
        parse_scenario({'target': TARGET, 'sensors': sensors})
    text = str(info.value)
    assert '\n' not in text, text
    return text


# ------------------------------------------------------------------ the scenario key
def test_odometry_and_pose_only_navigation_are_alternatives_refused_together():
    text = _refusal({'target_odom': {'rate': 10.0}, 'target_pose': {'rate': 5.0}})
    assert text.startswith('sensors: target_odom and target_pose are alternatives (the '
                           'navigation with a twist, or pose only): give one'), text
    assert 'target_pose' in text
    _refusal({'target_odom': {}, 'target_pose': {}})  # however little each says


@pytest.mark.parametrize('rate', [0, 0.0, -5.0])
def test_a_rate_not_above_zero_is_refused_naming_the_key(rate):
    text = _refusal({'target_pose': {'rate': rate, 'latency': 0.1}})
    assert text == f'sensors.target_pose.rate: must be > 0 (got {rate!r})', text


def test_the_navigation_is_target_pose_when_the_sensors_name_it():
    default = parse_scenario({'target': TARGET})
    assert default.navigation == 'target_odom'
    assert default.streams == ('joint_states', 'base_odom', 'base_wrench', 'target_odom')
    pose = parse_scenario({'target': TARGET, 'sensors': {'target_pose': {}}})
    assert pose.navigation == 'target_pose'
    assert pose.streams == ('joint_states', 'base_odom', 'base_wrench', 'target_pose')
    assert pose.sensor('target_pose') == SensorSpec(200.0, 0.0)  # the control rate
    assert SENSORS[-2:] == ('target_odom', 'target_pose')


def test_the_pose_only_set_is_realistic_with_poses_at_5_hz_100_ms_late(paper_cube):
    realistic, pose_only = SENSOR_PRESETS['realistic'], SENSOR_PRESETS['pose_only']
    assert pose_only == {**{k: v for k, v in realistic.items() if k != 'target_odom'},
                         'target_pose': SensorSpec(5.0, 0.1)}
    scenario = with_overrides(paper_cube, sensors='pose_only')
    assert scenario.navigation == 'target_pose'
    schedule = SensorSchedule(scenario)
    assert set(schedule.streams) == set(scenario.streams)
    assert schedule.streams['target_pose'].period_ns == 200 * MS
    assert schedule.streams['target_pose'].latency_ns == 100 * MS
    # the estimate of 1 s is solved at its pose of 1 s, published 0.1 s later
    assert schedule.report_ns(1_000 * MS) == 1_100 * MS
    # the pose noise is the presets' target pose figures (2 mm, 2 mrad nominal)
    np.testing.assert_array_equal(PRESETS['nominal'].target_pose_sigma, np.full(6, 2e-3))


def test_cli_takes_pose_only_wherever_it_takes_sensors():
    parser = cli.build_parser()
    assert parser.parse_args(['run', 'target_a', '--sensors', 'pose_only']).sensors == \
        'pose_only'
    for name in ('calibration', 'navigation'):
        args = parser.parse_args(['experiment', name, '--sensors', 'pose_only'])
        assert args.sensors == 'pose_only'


def test_a_run_and_its_row_sources_have_one_navigation_sensor():
    assert FIELDS['target_pose'] == ('target_position', 'target_orientation',
                                     'target_pose_sigma')
    assert tuple(FIELDS) == SENSORS
    assert all('target_pose' in sensors for sensors in SOURCE_SENSORS.values())
    both = ('base_wrench', 'joint_effort')
    assert sensors_for(both) == ('joint_states', 'base_odom', 'base_wrench', 'target_odom')
    assert sensors_for(both, 'target_pose') == ('joint_states', 'base_odom', 'base_wrench',
                                                'target_pose')
    assert sensors_for(('joint_effort',), 'target_pose') == ('joint_states', 'base_odom',
                                                             'target_pose')
    assert streams_of('target_pose') == sensors_for(both, 'target_pose')
    with pytest.raises(ValueError, match='navigation'):
        sensors_for(both, 'target_twist')
    assert contract.topics_of(streams_of('target_pose'))[-1] == contract.TARGET_POSE
    pose = next(t for t in contract.GRAPH_TOPICS if t.name == contract.TARGET_POSE)
    assert pose.msgtype == 'geometry_msgs/msg/PoseWithCovarianceStamped'
    assert pose.qos == contract.MEASUREMENT_QOS


def test_a_merge_given_both_navigation_sensors_waits_for_the_one_that_speaks():
    """A stand-in that takes every sensor (SENSORS: both navigations) releases a pose-only
    run's readings as the merge of its own four does."""
    from space_id_common.merge import ReadingMerger

    readings = sorted((Reading(sensor, t * MS, {}) for sensor, period in (
        ('joint_states', 2), ('base_odom', 10), ('base_wrench', 5), ('target_pose', 200))
        for t in range(0, 1000, period)),  # as they arrive: the poses 100 ms late
        key=lambda r: (r.stamp_ns + 100 * MS * (r.sensor == 'target_pose'), r.key))
    every, own = ReadingMerger(SENSORS), ReadingMerger(streams_of('target_pose'))
    released = 0
    for reading in readings:
        out = every.add(reading)
        assert [r.key for r in out] == [r.key for r in own.add(reading)]
        released += len(out)
    assert not every.rejected and released > 0 and every.pending == own.pending > 0


# ------------------------------------------------------------------ the message
def _pose_reading(ns: int = 35 * MS, sigma=None) -> Reading:
    q = np.array([0.1, -0.3, 0.2, 0.9])
    return Reading('target_pose', ns, {
        'target_position': np.array([4.25, -0.125, 1.0 / 3.0]),
        'target_orientation': q / np.linalg.norm(q),
        'target_pose_sigma': np.array([2e-3, 2e-3, 3e-3, 1e-3, 2e-3, 4e-3])
        if sigma is None else sigma})


def _pose_message(reading: Reading | None = None,
                  frames: contract.Frames = contract.DEFAULT_FRAMES):
    msg = PoseWithCovarianceStamped()
    reading_message(reading or _pose_reading(), NAMES, msg, frames)
    return msg


def test_a_pose_reading_survives_the_round_trip_through_its_message_exactly():
    reading = _pose_reading()
    msg = _pose_message(reading, contract.prefixed(contract.DEFAULT_FRAMES, 'servicer/'))
    assert msg.header.frame_id == 'servicer/world'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 35 * MS)
    covariance = np.asarray(msg.pose.covariance).reshape(6, 6)
    # ROS order x, y, z, rotation about x, y, z: the diagonal of sigma squared
    np.testing.assert_array_equal(covariance, np.diag(reading.target_pose_sigma ** 2))
    back = reading_from_message(contract.TARGET_POSE, deserialize_message(
        serialize_message(msg), PoseWithCovarianceStamped), NAMES,
        frames=contract.prefixed(contract.DEFAULT_FRAMES, 'servicer/'))
    assert back.sensor == 'target_pose' and back.stamp_ns == reading.stamp_ns
    assert set(back.values) == set(FIELDS['target_pose'])
    for name, value in reading.values.items():
        np.testing.assert_allclose(back.values[name], value, rtol=1e-15, atol=0,
                                   err_msg=name)


def test_the_sims_pose_wire_gives_the_bytes_of_the_filled_message():
    from test_wire import same

    frames = contract.prefixed(contract.DEFAULT_FRAMES, 'servicer/')
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped,
             contract.TARGET_POSE: PoseWithCovarianceStamped}
    assert tuple(kinds) == contract.topics_of(streams_of('target_pose'))
    wires = SensorWires(NAMES, {t: k() for t, k in kinds.items()}, frames)
    assert set(wires.wires) == set(streams_of('target_pose'))  # no odometry wire
    for ns in (0, 200 * MS, 1_234_567_891_011):
        reading = _pose_reading(ns)
        assert same(wires.serialized(reading), _pose_message(reading, frames))


def test_an_all_zero_covariance_is_unknown():
    msg = _pose_message()
    msg.pose.covariance = [0.0] * 36
    assert reading_from_message(contract.TARGET_POSE, msg, NAMES).target_pose_sigma is None


def _corrupted(how: str):
    msg = _pose_message()
    covariance = np.asarray(msg.pose.covariance).reshape(6, 6).copy()
    if how == 'asymmetric':
        covariance[0, 1] = 1e-6  # (0, 1) without (1, 0)
    elif how == 'not_psd':  # symmetric, every variance >= 0, yet a combination below zero
        covariance[0, 1] = covariance[1, 0] = 1e-5
    elif how == 'negative':
        covariance[4, 4] = -1e-6
    elif how == 'nan_covariance':
        covariance[2, 2] = np.nan
    msg.pose.covariance = covariance.ravel()
    if how == 'nan_position':
        msg.pose.pose.position.y = np.nan
    elif how == 'quaternion':
        msg.pose.pose.orientation.w *= 1.01
    elif how == 'frame':
        msg.header.frame_id = 'map'
    return msg


@pytest.mark.parametrize('how, reason, detail', [
    ('asymmetric', 'covariance', 'not symmetric'),
    ('not_psd', 'covariance', 'not positive semi-definite'),
    ('negative', 'covariance', 'negative variance'),
    ('nan_covariance', 'not_finite', 'covariance'),
    ('nan_position', 'not_finite', 'position'),
    ('quaternion', 'quaternion', 'not 1'),
    ('frame', 'frame', "'map', expected 'world'"),
])
def test_a_malformed_pose_is_refused_with_its_reason_and_counted(how, reason, detail):
    with pytest.raises(MessageError, match=detail) as info:
        reading_from_message(contract.TARGET_POSE, _corrupted(how), NAMES)
    assert info.value.reason == reason
    assert str(info.value).startswith(f'{reason}: ') and 'target/pose' in str(info.value)
    taken = []
    assembler = ReadingAssembler(NAMES, taken.append)
    assembler.add(contract.TARGET_POSE, _corrupted(how))
    assert dict(assembler.rejected) == {reason: 1} and taken == []
    assembler.add(contract.TARGET_POSE, _pose_message())  # the next good one is taken
    assert [r.sensor for r in taken] == ['target_pose']
    assert assembler.counters()[f'rejected_{reason}'] == 1


def test_a_full_positive_definite_covariance_is_taken():
    msg = _pose_message()
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6)) * 1e-3
    msg.pose.covariance = (a @ a.T).ravel()
    sigma = reading_from_message(contract.TARGET_POSE, msg, NAMES).target_pose_sigma
    np.testing.assert_allclose(sigma, np.sqrt(np.diag(a @ a.T)), rtol=1e-15)


def test_tf_of_a_pose_reading_is_world_to_target():
    class TFMessage:  # tf2_msgs is not in the PyPI stack; the sim uses it where it imports
        def __init__(self, transforms):
            self.transforms = transforms

    reading = _pose_reading()
    (transform,) = tf_message([reading], TFMessage).transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ('world', 'target')
    t, r = transform.transform.translation, transform.transform.rotation
    np.testing.assert_array_equal([t.x, t.y, t.z], reading.target_position)
    np.testing.assert_array_equal([r.x, r.y, r.z, r.w], reading.target_orientation)


def test_the_recorders_tf_of_a_pose_names_the_graphs_target_frame():
    from space_id_bringup.bags.tf import TF_TYPE, tf_from_pose
    from space_id_bringup.bags.typestore import jazzy_typestore

    reading = _pose_reading()
    frames = contract.prefixed(contract.DEFAULT_FRAMES, 'servicer/')
    data = serialize_message(_pose_message(reading, frames))
    (transform,) = jazzy_typestore().deserialize_cdr(
        tf_from_pose(data, frames.target), TF_TYPE).transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ('servicer/world',
                                                                      'servicer/target')
    assert transform.header.stamp.nanosec == 35 * MS
    np.testing.assert_array_equal(
        [transform.transform.translation.x, transform.transform.rotation.w],
        [reading.target_position[0], reading.target_orientation[3]])


# ------------------------------------------------------------------ the sim
def _run(scenario, steps: int):
    sim = Simulator(scenario)
    published = [(0, sim.readings())]
    for k in range(steps):
        sim.apply(Command(k, sim.time, np.zeros(6), np.zeros(6)))
        sim.advance()
        published.append((sim.time_ns, sim.readings()))
    return sim, published


def test_the_sim_publishes_poses_at_5_hz_100_ms_late_and_no_odometry(paper_cube):
    sim, published = _run(with_overrides(paper_cube, sensors='pose_only'), 240)
    stamps = {}
    for step_ns, readings in published:
        for r in readings:
            stamps.setdefault(r.sensor, []).append(r.stamp_ns)
            if r.sensor == 'target_pose':
                assert set(r.values) == set(FIELDS['target_pose'])
                assert step_ns == r.stamp_ns + 100 * MS  # on a control step: at once
    assert set(stamps) == {'joint_states', 'base_odom', 'base_wrench', 'target_pose'}
    assert stamps['target_pose'] == list(range(0, 1_100 * MS, 200 * MS))  # 1.2 s at 1.3 s
    m = sim.measure()  # at 1.2 s every stream sampled: a pose, no twist
    assert m.stamp == 1.2 and m.target_twist is None and m.target_twist_sigma is None
    sim.apply(Command(240, sim.time, np.zeros(6), np.zeros(6)))
    sim.advance()
    with pytest.raises(RuntimeError, match='readings'):
        sim.measure()  # at 1.205 s only the wrench did


def test_the_poses_are_the_odometrys_poses_of_the_same_seed(paper_cube):
    """The noise is drawn once per instant whatever the navigation measures: pose-only
    readings (here at every step) are the odometry run's pose fields bit for bit, every
    other reading the same, and the twist's noise is drawn (and dropped) all the same."""
    _, odometry = _run(paper_cube, 30)
    _, poses = _run(replace(paper_cube, sensors={'target_pose': SensorSpec()}), 30)
    for (_, a), (_, b) in zip(odometry, poses, strict=True):
        assert [r.sensor for r in a][:3] == [r.sensor for r in b][:3]
        for r, s in zip(a, b, strict=True):
            assert r.stamp_ns == s.stamp_ns
            for name, value in s.values.items():
                np.testing.assert_array_equal(value, r.values[name], err_msg=name)
        assert (a[-1].sensor, b[-1].sensor) == ('target_odom', 'target_pose')
    m = measurement_of(poses[5][1], 5)
    assert m.target_twist is None and m.target_twist_sigma is None
    assert m.target_position is not None


# ------------------------------------------------------------------ the twist from poses
XI = np.array([-0.1, 0.02, 0.005, 0.15, 0.04, -0.08])  # a tumbling target's body twist
START = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), np.array([4.0, -0.3, 0.2]))


def _pose_at(t: float, xi=XI, start=START) -> tuple[np.ndarray, np.ndarray]:
    xyzq = pin.SE3ToXYZQUAT(start * pin.exp6(pin.Motion(xi * t)))
    return xyzq[:3], xyzq[3:]


def test_the_exact_twist_of_a_constant_twist_screw_from_its_noise_free_poses():
    fit = PoseTwistFilter()
    fit.add(0, *_pose_at(0.0))
    assert fit.twist is None and fit.position is None  # one pose tells no motion
    for k in range(1, 16):  # 5 Hz, past a whole window
        fit.add(200 * MS * k, *_pose_at(0.2 * k))
        np.testing.assert_allclose(fit.twist, XI, rtol=0, atol=1e-12)
        position, orientation = _pose_at(0.2 * k)
        np.testing.assert_allclose(fit.position, position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fit.orientation, orientation, rtol=0, atol=1e-12)
    assert fit.fitted == 8  # 1.4 s of 5 Hz poses


def test_the_fit_forgets_a_change_of_motion_after_one_window_and_thins_a_fast_stream():
    fit = PoseTwistFilter(window=1.0, max_poses=11)
    other = np.array([0.05, -0.01, 0.0, -0.1, 0.2, 0.0])
    turn = START * pin.exp6(pin.Motion(XI * 1.0))
    for k in range(400):  # 200 Hz: 1 s of XI, then 1 s of `other`
        t = 0.005 * k
        pose = _pose_at(t) if k <= 200 else _pose_at(t - 1.0, other, turn)
        fit.add(5 * MS * k, *pose)
    np.testing.assert_allclose(fit.twist, other, rtol=0, atol=1e-12)
    assert fit.fitted == 11  # ten kept 0.1 s apart over the window, the latest beside them
    with pytest.raises(ValueError, match='not after'):
        fit.add(1_995 * MS, *_pose_at(2.0))
    fit.reset()
    assert fit.twist is None and fit.fitted == 0


def test_the_fits_noise_is_its_closed_form():
    """1.4 s of 5 Hz poses with 2 mm / 2 mrad: the twist's sigma 1.5 mm/s and 1.5 mrad/s,
    sigma sqrt(12 / (N (N^2 - 1))) / dt with N = 8 (pose_twist.py)."""
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(400):
        fit = PoseTwistFilter()
        for k in range(8):
            position, orientation = _pose_at(0.2 * k)
            position = position + rng.normal(0, 2e-3, 3)
            orientation = pin.Quaternion(pin.Quaternion(orientation).matrix()
                                         @ pin.exp3(rng.normal(0, 2e-3, 3))).coeffs()
            fit.add(200 * MS * k, position, orientation)
        errors.append(fit.twist - XI)
    rms = np.sqrt(np.mean(np.square(errors), axis=0))
    expected = 2e-3 * np.sqrt(12 / (8 * 63)) / 0.2
    np.testing.assert_allclose(rms, expected, rtol=0.2)


def test_the_controller_inputs_take_the_target_motion_from_the_poses():
    inputs = ControllerInputs()
    robot = {
        'joint_states': {'joint_position': np.zeros(6), 'joint_velocity': np.zeros(6),
                         'joint_effort': np.zeros(6)},
        'base_odom': {'base_position': np.zeros(3), 'base_orientation': np.array(
            [0, 0, 0, 1.0]), 'base_twist': np.zeros(6)}}
    for sensor, values in robot.items():
        inputs.add(Reading(sensor, 0, values))

    def pose(k):
        position, orientation = _pose_at(0.2 * k)
        return Reading('target_pose', 200 * MS * k, {
            'target_position': position, 'target_orientation': orientation,
            'target_pose_sigma': np.full(6, 2e-3)})

    inputs.add(pose(0))
    held = inputs.measurement(20, 100 * MS)
    assert held.target_position is None and held.target_twist is None  # the arm is held
    assert inputs.pose_sample() is None  # no twist fitted yet
    inputs.add(pose(1))
    m = inputs.measurement(60, 300 * MS)  # 0.1 s after the latest pose
    np.testing.assert_allclose(m.target_twist, XI, rtol=0, atol=1e-12)
    position, orientation = _pose_at(0.3)  # brought forward along the fitted twist
    np.testing.assert_allclose(m.target_position, position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.target_orientation, orientation, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m.target_pose_sigma, np.full(6, 2e-3))
    assert m.target_twist_sigma is None
    # the gap's input: the latest pose as measured, at its own stamp, not brought forward
    stamp, sample = inputs.poses.latest
    assert inputs.pose_sample() == (stamp, sample) and stamp == 200 * MS
    np.testing.assert_allclose(pin.SE3ToXYZQUAT(sample), np.concatenate(_pose_at(0.2)),
                               rtol=0, atol=1e-12)
    assert inputs.add(pose(1)) == 'duplicate'
    inputs.add(Reading('target_odom', 400 * MS, {
        'target_position': np.zeros(3), 'target_orientation': np.array([0, 0, 0, 1.0]),
        'target_twist': np.zeros(6), 'target_pose_sigma': np.full(6, 2e-3),
        'target_twist_sigma': np.full(6, 2e-3)}))
    assert inputs.pose_sample() is None  # odometry: its pose is brought forward instead


def test_a_bags_navigation_is_target_pose_where_it_holds_poses_and_no_odometry():
    from space_id_bringup.offline import bag_navigation

    class Bag:
        def __init__(self, counts):
            self.counts = counts

    recorded = {t: contract.resolve('/servicer', t) for t in contract.MEASUREMENT_TOPICS}
    odom, pose = recorded[contract.TARGET_ODOM], recorded[contract.TARGET_POSE]
    assert bag_navigation(Bag({odom: 10, pose: 0}), recorded) == 'target_odom'
    assert bag_navigation(Bag({odom: 0, pose: 5}), recorded) == 'target_pose'
    assert bag_navigation(Bag({pose: 5}), recorded) == 'target_pose'
    assert bag_navigation(Bag({}), recorded) == 'target_odom'  # says what is missing


def test_a_pose_only_bag_reads_back_with_its_navigation(tmp_path):
    """A bag of a pose-only run (our recorder writes the target/odom topic too, empty):
    its navigation is target_pose, and the independent mcap reader decodes its poses."""
    from bagtools import mcap_topic_counts

    from space_id_bringup.bags.reader import BagReader
    from space_id_bringup.bags.writer import BagWriter, TopicSpec
    from space_id_bringup.offline import bag_navigation

    topics = {t.name: t for t in contract.GRAPH_TOPICS}
    names = {t: contract.resolve('/servicer', t) for t in contract.MEASUREMENT_TOPICS}
    frames = contract.prefixed(contract.DEFAULT_FRAMES, 'servicer/')
    with BagWriter(tmp_path / 'bag') as writer:
        for topic in (contract.TARGET_ODOM, contract.TARGET_POSE):
            writer.add_topic(TopicSpec(names[topic], topics[topic].msgtype,
                                       topics[topic].qos.as_dict()))
        for k in range(5):
            ns = 200 * MS * k
            writer.write(names[contract.TARGET_POSE], ns,
                         serialize_message(_pose_message(_pose_reading(ns), frames)))
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.counts == {names[contract.TARGET_ODOM]: 0,
                                 names[contract.TARGET_POSE]: 5}
        assert bag_navigation(reader, names) == 'target_pose'
        first = reader.deserialize(next(reader.messages({names[contract.TARGET_POSE]})))
        back = reading_from_message(contract.TARGET_POSE, first, NAMES, frames=frames)
        np.testing.assert_array_equal(back.target_position, _pose_reading().target_position)
    assert mcap_topic_counts(tmp_path / 'bag') == {names[contract.TARGET_ODOM]: 0,
                                                   names[contract.TARGET_POSE]: 5}
