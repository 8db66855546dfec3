"""Restart without loss (issue 6, item 3): an estimator node stopped in the middle of a run
writes a snapshot; started again with it, it continues and ends with the estimate of an
uninterrupted run."""

import json
import signal
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph import SideNode, free_domain, short_scenario
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from streams import record_measurements

from space_id_bringup.bags.writer import BagWriter, TopicSpec
from space_id_bringup.graph import Graph, private_environment
from space_id_bringup.offline import estimate_bag
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_common.timebase import to_ns
from space_id_ros import contract
from space_id_ros.conversions import measurement_messages

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def write_measurement_bag(path, scenario_path) -> int:
    """The in-process closed loop's measurements as a bag (no DDS needed); returns steps."""
    scenario = load_scenario(scenario_path)
    robot = load_robot_model()

    samples, _ = record_measurements(scenario, robot)
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    with BagWriter(path) as writer:
        for topic in contract.GRAPH_TOPICS:
            if topic.name in kinds:
                writer.add_topic(TopicSpec('/' + topic.name, topic.msgtype,
                                           topic.qos.as_dict()))
        for m, _ in samples:
            ns = to_ns(m.stamp)
            msgs = measurement_messages(m, ns, robot.joint_names,
                                        {t: k() for t, k in kinds.items()})
            for topic, msg in msgs.items():
                writer.write('/' + topic, ns, serialize_message(msg))
    return len(samples)


def _solve(side):
    result = side.call(Trigger, 'estimator/solve')
    return json.loads(result.message) if result else None


def test_estimator_resumes_from_its_snapshot(tmp_path):
    scenario = short_scenario(tmp_path, 20.0)
    bag = tmp_path / 'bag'
    steps = write_measurement_bag(bag, scenario)
    state = tmp_path / 'estimator.state'
    domain = free_domain()
    side = SideNode('restart_client', domain)
    answers = []
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            for part, (start, end) in enumerate(((0.0, 10.0), (10.0, 0.0))):
                graph.start('estimator', {'noise': 'nominal', 'state_file': str(state)})
                graph.start('bag_player', {'bag': str(bag), 'rate': 0.0, 'start': start,
                                           'end': end})
                graph.expected_exit.add('bag_player')
                assert graph.wait('bag_player', 180) == 0, graph.tail('bag_player')
                answer = None
                for _ in range(300):
                    answer = _solve(side)
                    if answer and answer['samples'] >= (steps // 2) * (part + 1):
                        break
                    time.sleep(0.2)
                answers.append(answer)
                # stop the estimator as an operator would: it writes its snapshot
                graph.procs['estimator'][0].send_signal(signal.SIGINT)
                assert graph.wait('estimator', 30) == 0, graph.tail('estimator')
                del graph.procs['estimator']
                del graph.procs['bag_player']
                assert state.is_file()
    finally:
        side.close()
    first, final = answers
    assert first['samples'] == steps // 2
    assert final['samples'] == steps
    uninterrupted = estimate_bag(bag, noise='nominal').estimate
    theta = np.asarray(final['theta'])
    assert np.all(np.abs(theta - uninterrupted.theta) <= uninterrupted.std)  # within 1 sigma
    assert np.max(np.abs(theta - uninterrupted.theta)) / np.max(np.abs(theta)) <= 1e-9
