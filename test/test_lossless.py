"""The graph under load and under a user's hands: lockstep loses nothing and gives the
in-process numbers with both cores busy, realtime counts what it lost, a reader that stops
reading slows nothing, ~/solve answers while measurements queue, and a replayed bag's last
published estimate is the offline estimate of that bag."""

import contextlib
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph import ROBOT_PARAMS, SideNode, short_scenario
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from streams import record_measurements, write_measurement_bag

from space_id_bringup.closed_loop import run_closed_loop
from space_id_bringup.demo import run_demo
from space_id_bringup.graph import Graph, private_environment, random_domain
from space_id_bringup.offline import estimate_bag
from space_id_common.measurements import ODOMETRY_STREAMS
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_estimator.estimator import MomentumEstimator
from space_id_estimator.session import estimator_config
from space_id_ros import contract
from space_id_ros.conversions import measurement_messages
from space_id_ros.node_tools import publish_reliably
from space_id_ros.qos import profile

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@contextlib.contextmanager
def busy_loops(count: int = 2):
    """`count` processes that spin for ever (one per core), stopped on leaving."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def test_lockstep_with_both_cores_busy_gives_the_in_process_estimate_bit_for_bit(tmp_path):
    """Two busy loops beside the whole graph: lockstep has no timing, so no sample is lost
    and the estimate is the in-process loop's to the bit (and the bag's)."""
    path = short_scenario(tmp_path, 10.0)
    with busy_loops():
        report = run_demo(str(path), tmp_path / 'run', progress=False)
    scenario = load_scenario(path)
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    np.testing.assert_array_equal(report['estimate']['theta'], estimator.solve().theta)
    assert report['live_offline_relative_difference'] == 0.0
    assert report['missing'] == {t: 0 for t in contract.topics_of(scenario.streams)}
    assert report['live_samples'] == report['offline_samples'] == scenario.steps
    assert report['timing']['deadline_misses'] == 0
    assert report['sources'] == ['base_wrench', 'joint_effort']


def test_realtime_with_both_cores_busy_ends_with_its_estimate_and_what_it_missed(tmp_path):
    """Realtime under load may lose measurements: the run still ends, prints its estimate
    and the samples missing per topic, and exits 0 or a documented status."""
    path = short_scenario(tmp_path, 10.0)
    with busy_loops():
        result = subprocess.run(
            [sys.executable, '-m', 'space_id_bringup.cli', 'demo', str(path), '--mode',
             'realtime', '--out', str(tmp_path / 'run'), '--json'],
            capture_output=True, text=True, timeout=600)
    assert 'Traceback' not in result.stderr, result.stderr[-3000:]
    assert result.returncode in (0, 6), result.stderr[-3000:]
    report = json.loads(result.stdout)
    assert set(report['missing']) == set(contract.topics_of(ODOMETRY_STREAMS))
    assert all(n >= 0 for n in report['missing'].values())
    assert report['estimate'] is not None and report['estimate']['mass'] > 0
    assert (tmp_path / 'run' / 'results.json').is_file()


_FROZEN_READER = """
import sys, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from geometry_msgs.msg import InertiaStamped
from std_msgs.msg import Float64MultiArray
from diagnostic_msgs.msg import DiagnosticArray
from visualization_msgs.msg import MarkerArray
rclpy.init()
node = rclpy.create_node('frozen_reader')
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
for kind, topic in ((InertiaStamped, 'target/inertia'),
                    (Float64MultiArray, 'target/inertia/covariance'),
                    (MarkerArray, 'estimator/markers'),
                    (DiagnosticArray, 'target/identification')):
    node.create_subscription(kind, topic, lambda m: None, qos)
print('ready', flush=True)
rclpy.spin(node)
"""


def _replay(tmp_path, bag, domain: int, steps: int, frozen: bool) -> tuple[float, list]:
    """Play `bag` as fast as the estimator takes it, a reader that never acknowledges beside
    it when `frozen`; (wall s until the estimator had every sample, estimates received by a
    live reader)."""
    env = private_environment(domain)
    side = SideNode('listener', domain)
    received = []
    side.node.create_subscription(InertiaStamped, 'target/inertia', received.append,
                                  QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                             durability=DurabilityPolicy.TRANSIENT_LOCAL))
    reader = None
    try:
        with Graph(env, tmp_path / f'logs_{frozen}') as graph:
            graph.start('estimator', {'noise': 'nominal'})
            if frozen:
                reader = subprocess.Popen([sys.executable, '-c', _FROZEN_READER], env=env,
                                          stdout=subprocess.PIPE, text=True)
                assert reader.stdout.readline().strip() == 'ready'
                time.sleep(1.0)  # matched to the estimator's writers
                reader.send_signal(signal.SIGSTOP)  # never acknowledges from here on
            start = time.monotonic()
            graph.start('bag_player', {'bag': str(bag), 'rate': 0.0})
            graph.expected_exit.add('bag_player')
            answer = side.solve_until(steps, stall=120.0)
            wall = time.monotonic() - start
            assert answer is not None and answer['samples'] == steps
            assert side.wait_for(lambda: len(received) >= steps // 200 - 1, 30.0)
            graph.check()
    finally:
        if reader is not None:
            reader.send_signal(signal.SIGCONT)
            reader.kill()
            reader.wait()
        side.close()
    return wall, received


def test_a_reader_that_never_acknowledges_neither_slows_the_estimator_nor_changes_it(
        tmp_path):
    """A subscriber to every estimator output that stops (SIGSTOP: it never acknowledges
    again): estimates go through QoS, with no wait for any reader, so the ingest takes as
    long as without it (a wait of a second per output and estimate made it three seconds
    an estimate) and every live reader still gets the same estimates."""
    path = short_scenario(tmp_path, 20.0)
    bag = tmp_path / 'bag'
    steps = write_measurement_bag(bag, path)
    domain = random_domain()
    alone, estimates = _replay(tmp_path, bag, domain, steps, frozen=False)
    beside, estimates_beside = _replay(tmp_path, bag, domain, steps, frozen=True)
    # 19 estimates would have waited 3 s each for the stopped reader
    assert beside < 2.0 * alone + 10.0, (alone, beside)
    # the estimates of the schedule (each second; a ~/solve publishes one at its own
    # stamp too), the same with the stopped reader beside
    assert _scheduled(estimates_beside) == _scheduled(estimates)
    assert len(_scheduled(estimates)) >= steps // 200 - 2  # from 2 s on: 18


def test_solve_answers_within_a_second_while_ten_seconds_of_measurements_queue(tmp_path):
    """Measurements sent far faster than the estimator takes them: each ~/solve meanwhile is
    answered within a second (services and parameters have an executor thread of their own),
    at least one of them with more than ten seconds of measurements still queued."""
    robot = load_robot_model()
    scenario = load_scenario(short_scenario(tmp_path, 30.0))
    stream, _ = record_measurements(scenario, robot)
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    frames = [{t: serialize_message(msg) for t, msg in measurement_messages(
        m, k * 5_000_000, robot.joint_names, {t: c() for t, c in kinds.items()}).items()}
        for k, (m, _) in enumerate(stream)]
    domain = random_domain()
    side = SideNode('flood', domain)
    pubs = {t: side.node.create_publisher(k, t, profile(contract.MEASUREMENT_QOS))
            for t, k in kinds.items()}
    answers = []  # (seconds to answer, messages sent then, messages received then)
    queued = 8000  # ten seconds of the four topics at 200 Hz
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {'noise': 'nominal', **ROBOT_PARAMS})
            assert side.wait_for(lambda: all(p.get_subscription_count() >= 1
                                             for p in pubs.values()), 30)
            assert side.call(Trigger, 'estimator/solve') is not None  # the service is up
            sent = 0
            for k, msgs in enumerate(frames):
                for topic, data in msgs.items():
                    publish_reliably(pubs[topic], data)
                    sent += 1
                if k % 500 == 499:
                    asked = time.monotonic()
                    result = side.call(Trigger, 'estimator/solve', timeout=30.0)
                    took = time.monotonic() - asked
                    got = sum(json.loads(result.message)['received'].values())
                    answers.append((took, sent, got))
            answer = side.solve_until(len(frames), stall=120.0)
            graph.check()
    finally:
        side.close()
    assert answer['samples'] == len(frames)  # and nothing was lost meanwhile
    assert max(took for took, _, _ in answers) <= 1.0, answers
    assert any(sent - got >= queued for _, sent, got in answers), answers


def test_the_last_estimate_of_a_replayed_bag_is_the_offline_estimate_of_it(tmp_path):
    """The player replays a bag into the estimator; when the stream ends the estimator
    publishes the estimate of everything it took: the last target/inertia equals
    `space-id estimate` of the same bag."""
    path = short_scenario(tmp_path, 12.0)
    bag = tmp_path / 'bag'
    steps = write_measurement_bag(bag, path)
    domain = random_domain()
    side = SideNode('listener', domain)
    received = []
    side.node.create_subscription(InertiaStamped, 'target/inertia', received.append,
                                  profile(contract.ESTIMATE_QOS))
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {'noise': 'nominal'})
            graph.start('bag_player', {'bag': str(bag), 'rate': 0.0})
            graph.expected_exit.add('bag_player')
            assert graph.wait('bag_player', 300) == 0, graph.tail('bag_player')
            last_ns = (steps - 1) * 5_000_000
            assert side.wait_for(lambda: received and _ns(received[-1]) == last_ns, 60.0), \
                [_ns(m) for m in received[-3:]]
            graph.check()
    finally:
        side.close()
    offline = estimate_bag(bag)
    last = received[-1].inertia
    estimate = offline.estimate
    assert last.m == estimate.mass
    assert [last.com.x, last.com.y, last.com.z] == estimate.com.tolist()
    inertia = estimate.inertia_about_com
    assert [last.ixx, last.ixy, last.ixz, last.iyy, last.iyz, last.izz] == [
        inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2],
        inertia[2, 2]]


def _scheduled(estimates: list) -> dict:
    """Stamp -> (mass, ixx) of the estimates made on the schedule (whole seconds)."""
    return {_ns(m): (m.inertia.m, m.inertia.ixx) for m in estimates
            if _ns(m) % 1_000_000_000 == 0}


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec



def test_a_bag_recorded_at_the_root_replays_into_any_namespace(tmp_path):
    """The player publishes the graph's topics on their relative names: a bag recorded at
    the root feeds an estimator under /servicer with no remap."""
    path = short_scenario(tmp_path, 4.0)
    bag = tmp_path / 'bag'
    steps = write_measurement_bag(bag, path)
    domain = random_domain()
    side = SideNode('client', domain, namespace='/servicer')
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {'noise': 'nominal'}, '/servicer')
            graph.start('bag_player', {'bag': str(bag), 'rate': 0.0}, '/servicer')
            graph.expected_exit.add('bag_player')
            assert graph.wait('bag_player', 120) == 0, graph.tail('bag_player')
            answer = side.solve_until(steps, stall=60.0)
            graph.check()
    finally:
        side.close()
    assert answer['samples'] == steps
    assert answer['received'] == {t: steps for t in contract.topics_of(ODOMETRY_STREAMS)}
