"""The managed nodes' lifecycle, in-process (rclpy, no other process): cleanup releases what
configure made, so configure after cleanup makes the same again; shutdown stops the work;
an inactive estimator publishes nothing; the node classes compose (rclpy Node keyword
arguments)."""

import json

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import String

from space_id_common.robot import urdf_path
from space_id_control.node import ControllerNode
from space_id_estimator.node import WAITING, EstimatorNode
from space_id_ros import contract
from space_id_ros.qos import profile


def _counts(node) -> dict[str, int]:
    """The node's own entities, and its estimator's reader node's subscriptions."""
    counts = {kind: len(list(getattr(node, kind))) for kind in node.KINDS}
    reader = getattr(node, '_reader', None)
    counts['reader_subscriptions'] = len(list(reader.node.subscriptions)) if reader else 0
    return counts


@pytest.fixture
def context():
    """An rclpy context of the test's own, shut down after it."""
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def _node(cls, context, **overrides):
    params = [Parameter('autostart', value=False),
              *(Parameter(k, value=v) for k, v in overrides.items())]
    return cls(context=context, namespace='/lifecycle_test', parameter_overrides=params)


ROBOT = urdf_path().read_text()


def test_configure_cleanup_configure_leaves_the_same_counts(context):
    for cls, overrides in ((EstimatorNode, {}), (EstimatorNode, {'robot_description': ROBOT}),
                           (ControllerNode, {})):
        node = _node(cls, context, **overrides)
        bare = _counts(node)
        node.trigger_configure()
        configured = _counts(node)
        assert configured != bare, cls.__name__  # configure made its work
        node.trigger_cleanup()
        assert _counts(node) == bare, cls.__name__
        node.trigger_configure()
        assert _counts(node) == configured, cls.__name__
        node.trigger_cleanup()
        node.destroy_node()


def test_shutdown_from_active_stops_the_work_and_an_inactive_node_publishes_nothing(context):
    node = _node(EstimatorNode, context)
    bare = _counts(node)
    assert node.get_name() == 'estimator'
    assert node.get_namespace() == '/lifecycle_test'
    node.trigger_configure()
    request = type('Request', (), {})()
    response = type('Response', (), {'success': None, 'message': ''})()
    published = []
    node.inertia_pub.publish = published.append  # what an inactive solve would send
    node._on_solve(request, response)
    assert published == []  # inactive: answers, publishes nothing
    node.trigger_activate()
    assert node.active
    node.trigger_shutdown()
    assert node.finalized and not node.active
    assert node.session is None and node._reader is None
    assert _counts(node) == bare  # nothing of configure's left to publish or to take
    answer = type('Response', (), {'success': None, 'message': ''})()
    node._on_solve(request, answer)
    assert answer.success is False and 'not configured' in answer.message
    node.destroy_node()


def test_a_node_class_takes_rclpy_node_arguments(context):
    node = _node(EstimatorNode, context, noise='harsh')
    renamed = EstimatorNode(node_name='estimator_two', context=context,
                            parameter_overrides=[Parameter('autostart', value=False)])
    assert node.params['noise'] == 'harsh'
    assert renamed.get_fully_qualified_name() == '/estimator_two'
    node.destroy_node()
    renamed.destroy_node()


def test_an_unwritable_state_file_fails_configure_and_leaves_nothing_made(context, tmp_path):
    """The snapshot path is checked at configure (not at shutdown, the snapshot lost): one
    under a regular file fails the transition, naming the parameter, and releases what
    configure had made up to there."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    node = _node(EstimatorNode, context, state_file=str(blocker / 'estimator.state'))
    bare = _counts(node)
    node.trigger_configure()
    assert node.session is None and 'state_file' in node.startup_error
    assert 'is not a folder' in node.startup_error
    assert _counts(node) == bare
    node.destroy_node()


def test_the_robot_from_the_latched_topic_after_a_bad_one(context):
    """No robot_description parameter: the node waits for the topic (saying so on ~/solve),
    counts a description it cannot use and keeps waiting, then builds on a good one; its
    measurement readers exist only from then."""
    node = _node(EstimatorNode, context)
    node.trigger_configure()
    assert node.waiting and node.session is None
    assert _counts(node)['reader_subscriptions'] == 0
    request = type('Request', (), {})()
    answer = type('Response', (), {'success': None, 'message': ''})()
    node._on_solve(request, answer)
    assert answer.success is False and json.loads(answer.message)['error'] == WAITING
    publisher_node = rclpy.create_node('robot_state_publisher', context=context,
                                       namespace='/lifecycle_test')
    publisher = publisher_node.create_publisher(String, contract.ROBOT_DESCRIPTION,
                                                profile(contract.LATCHED_QOS))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(publisher_node)
    publisher.publish(String(data='<robot name="broken">'))
    for _ in range(200):
        executor.spin_once(timeout_sec=0.05)
        if node.description_rejected:
            break
    assert node.description_rejected == 1 and node.session is None
    publisher.publish(String(data=ROBOT))
    for _ in range(200):
        executor.spin_once(timeout_sec=0.05)
        if node.session is not None:
            break
    assert node.session is not None and not node.waiting
    assert node.robot.joint_names == ('joint1', 'joint2', 'joint3', 'joint4', 'joint5',
                                      'joint6')
    assert _counts(node)['reader_subscriptions'] == 4
    executor.shutdown()
    node.trigger_cleanup()
    node.destroy_node()
    publisher_node.destroy_node()
