"""Bags (docs/design.md, "Parts"): what BagWriter records reads back exactly, with both storages.

Messages are real rclpy messages serialized by rclpy (no DDS, no nodes); the topics, types
and QoS are the graph's contract. Readers: rosbags' AnyReader, the independent `mcap`
reader with mcap_ros2's decoder, and rclpy deserializing the stored bytes.
"""

import array
import dataclasses
import json
import math
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from bagtools import bag_qos, mcap_topic_counts, read_messages, topic_counts
from builtin_interfaces.msg import Time
from geometry_msgs.msg import InertiaStamped, PoseWithCovarianceStamped, WrenchStamped
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Writer
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from space_id_bringup.bags.writer import STORAGES, BagWriter, TopicSpec
from space_id_ros import contract

NS = '/servicer'
T0 = 1_000 * 10**9  # sim time of the first step [ns]
DT = 10**7  # 100 Hz
STEPS = 5
INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def _spec(name: str) -> TopicSpec:
    """The recorded form of a contract topic under the test namespace."""
    topic = next(t for t in contract.GRAPH_TOPICS if t.name == name)
    return TopicSpec(contract.resolve(NS, name), topic.msgtype, topic.qos.as_dict())


CLOCK = _spec(contract.CLOCK)
JOINTS = _spec(contract.JOINT_STATES)
ODOM = _spec(contract.BASE_ODOM)
WRENCH = _spec(contract.BASE_WRENCH)
POSE = _spec(contract.TARGET_POSE)  # a pose-only navigation's
TRUTH = _spec(contract.TARGET_TRUTH)
COVARIANCE = _spec(contract.INERTIA_COVARIANCE)
DESCRIPTION = _spec(contract.ROBOT_DESCRIPTION)
MARKERS = _spec(contract.ESTIMATE_MARKERS)  # added, never written
SPECS = (CLOCK, JOINTS, ODOM, WRENCH, POSE, TRUTH, COVARIANCE, DESCRIPTION, MARKERS)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def _joint_state(k: int, ns: int) -> JointState:
    msg = JointState()
    msg.header.stamp = _stamp(ns)
    msg.name = [f'joint{i}' for i in range(1, 7)]
    msg.position = [0.0, -0.8410686705679303, 1.6821373411358607, math.pi, -1e-300, 0.1 * k]
    if k % 2:  # odd steps: no velocity or effort (rmw_serialize pads those, see bags.write)
        msg.velocity = [1e-3 * i - 0.002 for i in range(6)]
        msg.effort = [600.0, -599.9999999999999, 2.5e-7, 0.0, 200.0, -0.0]
    return msg


def _odometry(k: int, ns: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = _stamp(ns)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.child_frame_id = contract.BASE_FRAME
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = 4.33 + 1e-9 * k, -0.15, 1 / 3
    q = np.array([0.1, -0.2, 0.3, 1.0]) / np.linalg.norm([0.1, -0.2, 0.3, 1.0])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = map(
        float, q)
    msg.pose.covariance = [i * 1e-6 for i in range(36)]
    msg.twist.twist.linear.x = 0.1
    msg.twist.twist.angular.z = -0.02 * k
    msg.twist.covariance = [float(-i) for i in range(36)]
    return msg


def _pose(k: int, ns: int) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = _stamp(ns)
    msg.header.frame_id = 'servicer/world'
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = 6.5 - 0.02 * k, 1e-300, -2 / 3
    q = np.array([0.3, 0.1, -0.7, 0.5]) / np.linalg.norm([0.3, 0.1, -0.7, 0.5])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = map(
        float, q)
    msg.pose.covariance = np.diag(np.repeat([4e-6, 4e-6 * (1 + k)], 3)).ravel()
    return msg


def _wrench(k: int, ns: int) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = _stamp(ns)
    msg.header.frame_id = contract.TOOL_FRAME
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = -12.5 * k, 0.0, 3e-12
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = 0.0, 1.25, -7.0
    return msg


def _truth(ns: int) -> InertiaStamped:
    msg = InertiaStamped()
    msg.header.stamp = _stamp(ns)
    msg.header.frame_id = contract.TARGET_FRAME
    msg.inertia.m = 1500.0
    msg.inertia.com.x, msg.inertia.com.y, msg.inertia.com.z = 0.05, -0.02, 0.01
    msg.inertia.ixx, msg.inertia.iyy, msg.inertia.izz = 1000.0, 1200.0, 800.0
    msg.inertia.ixy, msg.inertia.ixz, msg.inertia.iyz = -12.5, 3.0, 0.0
    return msg


def _covariance() -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='rows', size=10, stride=100),
                      MultiArrayDimension(label='cols', size=10, stride=10)]
    msg.layout.data_offset = 0
    msg.data = [1.0 / (1 + i) for i in range(100)]
    return msg


def _description() -> String:
    return String(data='<robot name="space_robot"><!-- µ, ✓ --></robot>\n' * 50)


def _messages() -> list[tuple[TopicSpec, int, object]]:
    """(topic, log time ns, message) as a recorder sees them: latched topics once, the
    robot description last although it is the oldest (a late transient-local delivery)."""
    out = [(TRUTH, T0, _truth(T0)), (COVARIANCE, T0 + DT // 2, _covariance())]
    for k in range(STEPS):
        ns = T0 + k * DT
        clock = Clock(clock=_stamp(ns))
        out += [(CLOCK, ns, clock), (JOINTS, ns, _joint_state(k, ns)),
                (ODOM, ns, _odometry(k, ns)), (WRENCH, ns + 1, _wrench(k, ns))]
        if k % 2 == 0:  # the navigation at its own, slower rate
            out.append((POSE, ns, _pose(k, ns)))
    out.append((DESCRIPTION, T0 - DT, _description()))
    return out


def _plain(value):
    """A message (rclpy or rosbags) as nested dicts and lists of Python scalars."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: _plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.name != '__msgtype__'}
    if isinstance(value, list | tuple | array.array | np.ndarray):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _record(path: Path, storage: str) -> tuple[BagWriter, list]:
    """Write _messages() to a new bag; returns the writer and (spec, ns, msg, bytes sent)."""
    sent = [(spec, ns, msg, serialize_message(msg)) for spec, ns, msg in _messages()]
    with BagWriter(path, storage) as writer:
        for spec in SPECS:
            writer.add_topic(spec)
        writer.add_topic(JOINTS)  # the same spec again: no-op
        for spec, ns, _, data in sent:
            writer.write(spec.name, ns, data)
    return writer, sent


@pytest.fixture(scope='module', params=STORAGES)
def recorded(request, tmp_path_factory) -> tuple[str, Path, BagWriter, list]:
    """One bag per storage, shared by the read-back tests."""
    path = tmp_path_factory.mktemp(request.param) / 'run'
    writer, sent = _record(path, request.param)
    return request.param, path, writer, sent


def test_counts_agree(recorded):
    storage, path, writer, sent = recorded
    expected = {spec.name: 0 for spec in SPECS}
    for spec, *_ in sent:
        expected[spec.name] += 1
    assert writer.closed
    assert writer.counts == expected
    assert writer.malformed == {}
    assert topic_counts(path) == expected
    if storage == 'mcap':
        assert mcap_topic_counts(path) == expected
        assert mcap_topic_counts(path / 'run.mcap') == expected
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['message_count'] == len(sent)
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == expected


def test_read_back_exact(recorded):
    _, path, _, sent = recorded
    read = list(read_messages(path))
    stamps = [ns for _, _, ns, _ in read]
    assert stamps == sorted(stamps)  # log-time order: the late description comes first
    assert read[0][0] == DESCRIPTION.name
    for spec in SPECS:
        want = [(ns, _plain(msg)) for s, ns, msg, _ in sent if s is spec]
        got = [(ns, _plain(msg)) for topic, _, ns, msg in read if topic == spec.name]
        assert got == want, spec.name
        assert {t for n, t, _, _ in read if n == spec.name} <= {spec.msgtype}

    # the same, spelled out for two measurements the estimator depends on
    joints = [m for topic, _, _, m in read if topic == JOINTS.name]
    assert joints[3].position.tolist() == list(_joint_state(3, 0).position)
    assert joints[3].effort.tolist() == [600.0, -599.9999999999999, 2.5e-7, 0.0, 200.0, -0.0]
    assert math.copysign(1.0, joints[3].effort[5]) == -1.0  # -0.0 survives
    assert joints[2].velocity.size == 0
    odom = [m for topic, _, _, m in read if topic == ODOM.name][4]
    pose = _odometry(4, 0).pose.pose
    got = odom.pose.pose
    assert (got.position.x, got.position.y, got.position.z) == \
        (pose.position.x, pose.position.y, pose.position.z)
    assert (got.orientation.x, got.orientation.y, got.orientation.z, got.orientation.w) == \
        (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
    assert (odom.header.frame_id, odom.child_frame_id) == ('world', 'base_link')
    poses = [m for topic, _, _, m in read if topic == POSE.name]
    assert len(poses) == 3 and poses[1].header.frame_id == 'servicer/world'
    assert poses[2].pose.covariance.tolist() == list(_pose(4, 0).pose.covariance)


def test_stored_bytes(recorded):
    """The bytes sent are stored, except rmw_serialize's slack after the CDR end."""
    _, path, _, sent = recorded
    with AnyReader([path]) as reader:
        stored = {}
        for connection, _, raw in reader.messages():
            stored.setdefault(connection.topic, []).append(bytes(raw))
    for spec in SPECS:
        want = [(msg, data) for s, _, msg, data in sent if s is spec]
        got = stored.get(spec.name, [])
        assert len(got) == len(want), spec.name
        for raw, (msg, data) in zip(got, want, strict=True):
            assert data[:len(raw)] == raw, spec.name
            assert len(data) - len(raw) in (0, 4, 8), spec.name
            assert deserialize_message(raw, type(msg)) == msg, spec.name
    assert stored[DESCRIPTION.name] == [d for s, _, _, d in sent if s is DESCRIPTION]
    assert stored[ODOM.name] == [d for s, _, _, d in sent if s is ODOM]
    # JointStates without velocity and effort: rmw_serialize (rmw_fastrtps 8.4) reports its
    # size estimate, 8 bytes more than it wrote
    cut = [len(d) - len(r) for r, (s, _, _, d) in
           zip(stored[JOINTS.name], [x for x in sent if x[0] is JOINTS], strict=True)]
    assert cut[0::2] == [8] * len(cut[0::2]) and set(cut[1::2]) == {0}, cut


def test_qos_round_trip(recorded):
    """metadata.yaml, the storage's own topic table and AnyReader agree on the QoS."""
    storage, path, _, _ = recorded
    qos = bag_qos(path)
    assert set(qos) == {spec.name for spec in SPECS}
    for spec in SPECS:
        (profile,) = qos[spec.name]
        assert {key: profile[key] for key in spec.qos} == spec.qos, spec.name
        assert profile['liveliness'] == 'automatic'
        assert profile['deadline'] == profile['lifespan'] == INFINITE
        assert profile['liveliness_lease_duration'] == INFINITE
        assert profile['avoid_ros_namespace_conventions'] is False
    assert qos[DESCRIPTION.name][0]['durability'] == 'transient_local'
    assert qos[DESCRIPTION.name][0]['history'] == 'keep_last'
    assert qos[DESCRIPTION.name][0]['depth'] == 1
    assert (qos[JOINTS.name][0]['reliability'], qos[JOINTS.name][0]['history'],
            qos[JOINTS.name][0]['durability']) == ('reliable', 'keep_all', 'volatile')

    if storage == 'mcap':
        with (path / 'run.mcap').open('rb') as stream:
            channels = make_reader(stream).get_summary().channels.values()
            in_storage = {c.topic: c.metadata['offered_qos_profiles'] for c in channels}
    else:
        with sqlite3.connect(path / 'run.db3') as db:
            in_storage = dict(db.execute('SELECT name, offered_qos_profiles FROM topics'))
    assert {name: yaml.safe_load(text) for name, text in in_storage.items()} == qos

    with AnyReader([path]) as reader:
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert offered[DESCRIPTION.name][0].durability == QosDurability.TRANSIENT_LOCAL
    assert offered[JOINTS.name][0].reliability == QosReliability.RELIABLE
    assert offered[JOINTS.name][0].history == QosHistory.KEEP_ALL
    assert offered[CLOCK.name][0].history == QosHistory.KEEP_ALL
    assert offered[DESCRIPTION.name][0].history == QosHistory.KEEP_LAST
    assert offered[DESCRIPTION.name][0].depth == 1


def test_type_hashes_match_installed_interfaces(recorded):
    """A bag's type_description_hash is the one of the interfaces rclpy uses (else rosbag2
    and AnyReader would disagree with the live graph about the type)."""
    _, path, _, _ = recorded
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    share = Path(sys.prefix) / 'share'
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        description = share / f'{meta["type"]}.json'
        if not description.exists():
            pytest.skip(f'no installed type description {description}')
        hashes = json.loads(description.read_text())['type_hashes']
        want = next(h['hash_string'] for h in hashes if h['type_name'] == meta['type'])
        assert meta['type_description_hash'] == want, meta['type']


@pytest.mark.parametrize('existing', ['empty_dir', 'full_dir', 'file'])
def test_existing_path_refused(tmp_path, existing):
    path = tmp_path / 'bag'
    if existing == 'file':
        path.write_text('keep me')
    else:
        path.mkdir()
        if existing == 'full_dir':
            (path / 'metadata.yaml').write_text('keep me')
    with pytest.raises(ValueError, match='exists already'):
        BagWriter(path)
    assert path.is_file() or [p.name for p in path.iterdir()] in ([], ['metadata.yaml'])
    if existing != 'empty_dir':
        assert (path if existing == 'file' else path / 'metadata.yaml').read_text() == 'keep me'


def test_unknown_storage_refused(tmp_path):
    with pytest.raises(ValueError, match="'rosbag1'"):
        BagWriter(tmp_path / 'bag', 'rosbag1')
    assert not (tmp_path / 'bag').exists()


def test_misuse_refused(tmp_path):
    writer = BagWriter(tmp_path / 'bag', 'sqlite3')
    writer.add_topic(JOINTS)
    with pytest.raises(ValueError, match='was added as'):
        writer.add_topic(TopicSpec(JOINTS.name, 'sensor_msgs/msg/Imu', JOINTS.qos))
    with pytest.raises(ValueError, match='was added as'):
        writer.add_topic(TopicSpec(JOINTS.name, JOINTS.msgtype, {**JOINTS.qos, 'depth': 1}))
    with pytest.raises(ValueError, match='absolute'):
        writer.add_topic(TopicSpec('joint_states', JOINTS.msgtype, JOINTS.qos))
    with pytest.raises(ValueError, match='not in the ROS 2 Jazzy typestore'):
        writer.add_topic(TopicSpec('/x', 'space_id/msg/Nothing', JOINTS.qos))
    with pytest.raises(ValueError, match='qos.durability'):
        writer.add_topic(TopicSpec('/x', JOINTS.msgtype, {**JOINTS.qos, 'durability': 'x'}))
    with pytest.raises(ValueError, match='exactly the keys'):
        writer.add_topic(TopicSpec('/x', JOINTS.msgtype, {'reliability': 'reliable'}))
    with pytest.raises(ValueError, match='was not added'):
        writer.write('/nowhere', 0, b'')
    with pytest.raises(ValueError, match='stamp_ns'):
        writer.write(JOINTS.name, -1, serialize_message(JointState()))
    with pytest.raises(ValueError, match='stamp_ns'):
        writer.write(JOINTS.name, 1.5, serialize_message(JointState()))
    writer.write(JOINTS.name, np.int64(7), bytearray(serialize_message(JointState())))
    writer.write(JOINTS.name, 8, b'\x00\x01\x00\x00\x01')  # not a JointState: kept, counted
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(RuntimeError, match='closed'):
        writer.write(JOINTS.name, 0, serialize_message(JointState()))
    assert writer.malformed == {JOINTS.name: 1}
    assert topic_counts(tmp_path / 'bag') == writer.counts == {JOINTS.name: 2}


def test_storage_failure_keeps_what_was_written(tmp_path, monkeypatch):
    """A failing storage write (e.g. disk full) stops the writer, which still finishes the
    bag; every later write() raises, close() reports the failure once."""
    original = Writer.write
    calls = []

    def failing_write(self, connection, timestamp, data):
        calls.append(timestamp)
        if len(calls) > 5:
            raise OSError(28, 'No space left on device')
        original(self, connection, timestamp, data)

    monkeypatch.setattr(Writer, 'write', failing_write)
    path = tmp_path / 'bag'
    writer = BagWriter(path)
    writer.add_topic(CLOCK)
    data = serialize_message(Clock(clock=_stamp(T0)))
    for k in range(10):
        writer.write(CLOCK.name, k, data)
    with pytest.raises(RuntimeError, match='No space left'):
        writer.flush()
    with pytest.raises(RuntimeError, match='No space left'):
        writer.write(CLOCK.name, 10, data)
    writer.close()  # the failure was reported by flush() already
    writer.close()
    assert topic_counts(path) == writer.counts == {CLOCK.name: 5}


@pytest.mark.parametrize('storage', STORAGES)
def test_exception_in_with_block_keeps_the_bag(tmp_path, storage):
    path = tmp_path / 'bag'
    with pytest.raises(KeyError), BagWriter(path, storage) as writer:
        writer.add_topic(CLOCK)
        for k in range(10):
            writer.write(CLOCK.name, T0 + k, serialize_message(Clock(clock=_stamp(T0 + k))))
        raise KeyError('boom')
    assert topic_counts(path) == writer.counts == {CLOCK.name: 10}
    assert [m.clock.nanosec for _, _, _, m in read_messages(path)] == list(range(10))


@pytest.mark.parametrize('storage', STORAGES)
def test_close_from_signal_handler(tmp_path, storage):
    """A signal handler closes the bag at a random point of a busy write loop: the bag is
    complete, holds exactly `counts`, and the loop's next write is refused.

    The handler only closes, as the nodes' handlers do (they shut rclpy down). An exception
    raised from a Python signal handler is not a reliable way to stop a loop: the handler
    may run inside a gc callback or a finaliser, where the exception is discarded.
    """
    path = tmp_path / 'bag'
    writer = BagWriter(path, storage)
    writer.add_topic(JOINTS)
    data = serialize_message(_joint_state(1, T0))
    previous = signal.signal(signal.SIGALRM, lambda signum, frame: writer.close())
    written = 0
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        deadline = time.monotonic() + 5.0
        with pytest.raises(RuntimeError, match='closed'):
            while time.monotonic() < deadline:
                writer.write(JOINTS.name, T0 + written, data)
                written += 1
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert writer.closed
    counts = writer.counts
    assert 0 < counts[JOINTS.name] <= written + 1  # the signal may land before the += 1
    assert topic_counts(path) == counts
    if storage == 'mcap':
        assert mcap_topic_counts(path) == counts


_CHILD = textwrap.dedent("""
    import sys, time
    from space_id_bringup.bags.writer import BagWriter, TopicSpec
    qos = {'reliability': 'reliable', 'durability': 'volatile', 'history': 'keep_all',
           'depth': 10}
    writer = BagWriter(sys.argv[1], sys.argv[2], flush_interval=3600.0)
    writer.add_topic(TopicSpec('/s', 'std_msgs/msg/String', qos))
    data = bytes.fromhex(sys.argv[3])
    for k in range(100):
        writer.write('/s', k, data)
    writer.flush()
    for k in range(100, 150):  # never flushed
        writer.write('/s', k, data)
    time.sleep(0.2)
    print('ready', flush=True)
    time.sleep(60)
""")


@pytest.mark.parametrize('storage', STORAGES)
def test_sigkill_leaves_the_flushed_messages(tmp_path, storage, repo_root):
    """What the module docstring promises for a SIGKILLed recording (no recovery yet)."""
    path = tmp_path / 'bag'
    data = serialize_message(String(data='hello'))
    child = subprocess.Popen([sys.executable, '-c', _CHILD, str(path), storage, data.hex()],
                             cwd=repo_root, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
    finally:
        child.kill()
        child.wait(timeout=10)
    assert not (path / 'metadata.yaml').exists()
    with pytest.raises(FileNotFoundError):
        topic_counts(path)
    if storage == 'mcap':
        seen = []
        with (path / 'bag.mcap').open('rb') as stream:
            reader = NonSeekingReader(stream, decoder_factories=[DecoderFactory()])
            with pytest.raises(EndOfFile):  # no summary, no footer
                for _, channel, message, decoded in reader.iter_decoded_messages(
                        log_time_order=False):
                    seen.append((channel.topic, message.log_time, decoded.data))
        assert seen == [('/s', k, 'hello') for k in range(100)]
    else:
        with sqlite3.connect(path / 'bag.db3') as db:  # rolls the hot journal back
            rows = db.execute('SELECT timestamp, data FROM messages ORDER BY id').fetchall()
            assert db.execute('SELECT COUNT(*) FROM metadata').fetchone() == (0,)
        assert rows == [(k, data) for k in range(100)]


@pytest.mark.parametrize('storage', STORAGES)
def test_periodic_flush(tmp_path, storage):
    """Without flush() calls, data older than flush_interval is on disk while recording."""
    path = tmp_path / 'bag'
    data = serialize_message(String(data='x'))
    with BagWriter(path, storage, flush_interval=0.05) as writer:
        writer.add_topic(DESCRIPTION)
        for k in range(20):
            writer.write(DESCRIPTION.name, k, data)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            time.sleep(0.05)
            if storage == 'mcap':
                raw = (path / 'bag.mcap').read_bytes()
                if raw.count(data) == 20:
                    break
            else:
                with sqlite3.connect(f'file:{path / "bag.db3"}?mode=ro', uri=True) as db:
                    if db.execute('SELECT COUNT(*) FROM messages').fetchone() == (20,):
                        break
        else:
            pytest.fail('the writer did not flush within 5 s')
    assert topic_counts(path) == {DESCRIPTION.name: 20}
