"""Bad messages to live nodes (over DDS): each is refused and counted in
/diagnostics with its reason, the node keeps running and takes the next good message."""

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph import ROBOT_PARAMS, SideNode, short_scenario
from sensor_msgs.msg import JointState
from test_bad_messages import _measurement as clean_measurement

from space_id_bringup.graph import Graph, private_environment, random_domain
from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Command
from space_id_common.robot import load_robot_model
from space_id_ros import contract
from space_id_ros.conversions import command_messages, measurement_messages
from space_id_ros.diagnostics import values_of
from space_id_ros.qos import profile

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROBOT = load_robot_model()


def _diagnostics(side, suffix, store):
    def receive(msg):
        values = values_of(msg, suffix)
        if values is not None:
            with side.lock:
                store.append(values)
    side.node.create_subscription(DiagnosticArray, '/diagnostics', receive, 100)


def _measurement_publishers(side):
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    return kinds, {t: side.node.create_publisher(k, t, profile(contract.MEASUREMENT_QOS))
                   for t, k in kinds.items()}


def _send(pubs, kinds, step, corrupt=None):
    msgs = measurement_messages(clean_measurement(step), step * 5_000_000, ROBOT.joint_names,
                                {t: k() for t, k in kinds.items()})
    if corrupt:
        corrupt(msgs)
    for topic, msg in msgs.items():
        pubs[topic].publish(msg)


def _nan_joint(msgs):
    msgs[contract.JOINT_STATES].position = [math.nan] + [0.0] * 5


def _bad_quaternion(msgs):
    msgs[contract.TARGET_ODOM].pose.pose.orientation.w = 3.0


def _wrong_joints(msgs):
    """Another robot's joints: the model's first one missing (the order alone is no fault:
    joints are matched by name)."""
    msgs[contract.JOINT_STATES].name = ['gripper', *ROBOT.joint_names[1:]]


def _accepted(values: dict) -> int:
    return int(values.get('samples', values.get('measurements', 0)))


def _until_taken(side, pubs, kinds, store, timeout: float = 60.0) -> int:
    """Good measurements, one step at a time, until the node's diagnostics show it took one:
    the publishers seeing the node's readers does not mean the readers see the publishers
    yet (a volatile reader drops what came before its side of the match, however long that
    takes on a busy machine). Returns the next step to send."""
    deadline = time.monotonic() + timeout
    step = 0
    while time.monotonic() < deadline:
        _send(pubs, kinds, step)
        step += 1
        if side.wait_for(lambda: bool(store) and _accepted(store[-1]) >= 1, 0.1):
            return step
    raise AssertionError(f'the node took none of {step} measurements in {timeout} s')


@pytest.mark.parametrize('node', ['estimator', 'contact_controller'])
def test_measurement_consumers_refuse_bad_input_and_keep_running(tmp_path, node):
    domain = random_domain()
    side = SideNode('bad_input', domain)
    kinds, pubs = _measurement_publishers(side)
    store = []
    _diagnostics(side, f'/{node}', store)
    scenario = short_scenario(tmp_path, 5.0)
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            params = {'scenario': str(scenario), 'diagnostics_period': 0.05,
                      'wait_for_command_readers': 0} \
                if node == 'contact_controller' else {'publish_period': 0.05, **ROBOT_PARAMS}
            graph.start(node, params)
            assert side.wait_for(lambda: all(p.get_subscription_count() >= 1
                                             for p in pubs.values()), 30)
            step = _until_taken(side, pubs, kinds, store)
            for corrupt in (None, _nan_joint, None, _bad_quaternion, None, _wrong_joints):
                for _ in range(5):
                    _send(pubs, kinds, step, corrupt)
                    step += 1
            _send(pubs, kinds, step)  # a duplicate stamp
            _send(pubs, kinds, step)
            for _ in range(40):  # then good ones, so the node publishes its diagnostics
                step += 1
                _send(pubs, kinds, step)
            def settled():
                last = store[-1]
                return (int(last.get('rejected_not_finite', 0)) == 5 and _accepted(last) >= 30
                        and int(last.get('rejected_duplicate', 0)) >= 1)

            assert side.wait_for(settled, 60), store[-1]
            graph.check()  # still running
            last = store[-1]
    finally:
        side.close()
    assert int(last['rejected_quaternion']) == 5
    assert int(last['rejected_joint_names']) == 5
    assert _accepted(last) >= 30  # the good ones, before and after


def _stand_in_controller(name, store):
    """A side node in the controller's place: command writers, a reader of every measurement
    topic (the sim waits for them all), the joint_states stamps it has seen, and the sim's
    diagnostics in `store`."""
    side = SideNode(name, random_domain())
    joint_pub = side.node.create_publisher(JointState, contract.JOINT_COMMAND,
                                           profile(contract.COMMAND_QOS))
    wrench_pub = side.node.create_publisher(WrenchStamped, contract.WRENCH_COMMAND,
                                            profile(contract.COMMAND_QOS))
    stamps = []
    measurements = profile(contract.MEASUREMENT_QOS)
    side.node.create_subscription(JointState, contract.JOINT_STATES, lambda m: stamps.append(
        m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), measurements)
    for topic, kind in ((contract.BASE_ODOM, Odometry), (contract.BASE_WRENCH, WrenchStamped),
                        (contract.TARGET_ODOM, Odometry)):
        side.node.create_subscription(kind, topic, lambda m: None, measurements)
    _diagnostics(side, '/sim', store)
    return side, joint_pub, wrench_pub, stamps


def _answer(joint_pub, wrench_pub, step, ns):
    joint, wrench = JointState(), WrenchStamped()
    command_messages(Command(step, ns / 1e9, np.zeros(6), np.zeros(6)), ns, ROBOT.joint_names,
                     joint, wrench)
    joint_pub.publish(joint)
    wrench_pub.publish(wrench)


def test_sim_refuses_bad_commands_and_keeps_stepping(tmp_path):
    store = []
    side, joint_pub, wrench_pub, stamps = _stand_in_controller('bad_commands', store)
    domain = side.domain
    scenario = short_scenario(tmp_path, 5.0)
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('sim', {'scenario': str(scenario), 'diagnostics_period': 0.01})
            for k in range(20):
                assert side.wait_for(lambda k=k: len(stamps) > k, 30), graph.tail('sim')
                ns = stamps[k]
                joint, wrench = JointState(), WrenchStamped()
                command = Command(k, ns / 1e9, np.zeros(6), np.zeros(6))
                command_messages(command, ns, ROBOT.joint_names, joint, wrench)
                if k % 4 == 1:
                    joint.effort = [math.inf] + [0.0] * 5
                    joint_pub.publish(joint)  # refused: the step waits for a good one
                    joint.effort = [0.0] * 6
                if k % 4 == 2:
                    bad = WrenchStamped()
                    command_messages(command, ns, ROBOT.joint_names, JointState(), bad)
                    bad.header.frame_id = 'world'
                    wrench_pub.publish(bad)
                if k % 4 == 3:
                    old = JointState()
                    command_messages(command, ns - 5_000_000, ROBOT.joint_names, old,
                                     WrenchStamped())
                    joint_pub.publish(old)  # a command for a step already done
                joint_pub.publish(joint)
                wrench_pub.publish(wrench)
            assert side.wait_for(lambda: store and int(store[-1]['step']) >= 20, 30)
            graph.check()
            last = store[-1]
    finally:
        side.close()
    assert int(last['rejected_not_finite']) == 5
    assert int(last['rejected_frame']) == 5
    assert int(last['rejected_stale']) >= 4
    assert int(last['deadline_misses']) == 0


def test_a_controller_that_never_answers_stops_the_sim_naming_it(tmp_path):
    """Wiring of the start handshake (its policy, a slow first answer waited for without a
    deadline miss, is tested in-process in test_lockstep.py): a controller that matches but
    never answers stops the sim after `start_timeout` with the NO_PEER status."""
    store = []
    side, _, _, stamps = _stand_in_controller('silent_controller', store)
    scenario = short_scenario(tmp_path, 5.0)
    params = {'scenario': str(scenario), 'command_timeout': 0.5, 'start_timeout': 5.0}
    try:
        with Graph(private_environment(side.domain), tmp_path / 'logs') as graph:
            graph.start('sim', params)  # discovery takes well under 5 s
            assert graph.wait('sim', 30) == ExitCode.NO_PEER, graph.tail('sim')
            assert 'no command from the controller within 5.0 s' in graph.tail('sim', 10)
    finally:
        side.close()
    assert stamps == [0]  # the first measurements went out, nothing was held or stepped
