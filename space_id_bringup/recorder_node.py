"""bag_recorder_node: writes the graph's topics to a rosbag2 (MCAP by default, or sqlite3).

Subscriptions take the serialized messages (raw) with the QoS each topic is published with
(keep-all reliable for measurements and commands, transient-local for the truth, the robot
description and the latest estimate), each read keep-all, and write them unchanged. A
message's log time is its own stamp (the header, or the clock of /clock) read straight from
the CDR bytes, else the latest stamp seen: a bag replays in simulated time whatever the
order of arrival. The bag is closed, so complete and readable, on SIGINT, SIGTERM and when
the node is destroyed; on a signal it first takes what the middleware already holds (until
0.2 s pass without a message), then exits with 130 (SIGINT) or 0 (SIGTERM). The `output`
path is checked at start-up (not there yet, in a folder that exists or can be made and is
writable): a bad one is a one-line error naming the parameter, exit status 2.
"""

import functools
import importlib.util
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from space_id_bringup.bags.cdr import STAMPED_FIRST, leading_stamp_ns
from space_id_bringup.bags.tf import TF_TYPE, tf_from_odometry, tf_from_pose
from space_id_bringup.bags.writer import STORAGES, BagWriter, TopicSpec
from space_id_common.exit_codes import ExitCode
from space_id_common.paths import check_writable
from space_id_ros import contract
from space_id_ros.diagnostics import OK, diagnostic_array
from space_id_ros.node_tools import Param, StartupError, declare, run
from space_id_ros.qos import profile

PARAMS = (
    Param('output', '', 'bag folder to create (must not exist); empty: bags/<timestamp>'),
    Param('storage', 'mcap', 'rosbag2 storage plugin', choices=STORAGES),
    Param('diagnostics_period', 1.0, 'wall seconds between diagnostics', low=0.01),
)


def writable_output(output: str) -> Path:
    """The bag folder `output` names, checked at start-up (its parent made if needed) so
    that a bad path is a one-line StartupError naming the parameter, not a failure at the
    end of a run."""
    try:
        return check_writable('output', output, create_parent=True)
    except ValueError as exc:
        raise StartupError(f'parameter {exc}') from None


class RecorderNode(Node):
    """Records GRAPH_TOPICS under this node's namespace."""

    NODE_NAME = 'bag_recorder'

    def __init__(self, **kwargs) -> None:
        """`kwargs`: rclpy Node's (node_name, namespace, parameter_overrides, context, ...),
        so the node composes into a process of the user's."""
        super().__init__(kwargs.pop('node_name', self.NODE_NAME), **kwargs)
        self.params = declare(self, PARAMS)
        output = self.params['output'] or f"bags/{time.strftime('%Y%m%d-%H%M%S')}"
        self.path = writable_output(output)
        try:
            self.writer = BagWriter(self.path, self.params['storage'])
        except (ValueError, OSError) as exc:
            raise StartupError(f'parameter output: {output!r}: {exc}') from None
        self.exit_code = ExitCode.OK
        self._closed = False
        self.received = 0  # messages taken (the drain on stop watches it)
        self.tf_failures = 0  # poses that gave no /tf (malformed)
        self.sim_time_ns: int | None = None
        namespace = self.get_namespace()
        self.topics = {}
        # /tf: recorded as the sim publishes it where tf2_msgs imports, else made here from
        # the odometry and the target's poses (bags/tf.py)
        live_tf = importlib.util.find_spec('tf2_msgs') is not None
        topics = contract.GRAPH_TOPICS + ((contract.TF_TOPIC,) if live_tf else ())
        # the pose-only navigation names no child frame: the target frame of a graph of
        # ours under this namespace (the sim's frame_prefix, run_config.py)
        target_frame = contract.frame_prefix_of(namespace) + contract.TARGET_FRAME
        for topic in topics:
            name = contract.resolve(namespace, topic.name)
            self.writer.add_topic(TopicSpec(name, topic.msgtype, topic.qos.as_dict()))
            self.topics[name] = topic
            kind = contract.message_class(topic.msgtype)
            stamped = topic.msgtype in STAMPED_FIRST
            tf = None
            if not live_tf and topic.name in (contract.BASE_ODOM, contract.TARGET_ODOM):
                tf = tf_from_odometry
            elif not live_tf and topic.name == contract.TARGET_POSE:
                tf = functools.partial(tf_from_pose, child_frame=target_frame)
            # every message kept until taken, the latched ones too (their writers keep the
            # latest only: a reader of depth 1 that fell behind lost estimates)
            self.create_subscription(kind, topic.name, self._writer_for(name, stamped, tf),
                                     profile(replace(topic.qos, history='keep_all')),
                                     raw=True)
        if not live_tf:
            self.writer.add_topic(TopicSpec(contract.TF_TOPIC.name, TF_TYPE,
                                            contract.TF_TOPIC.qos.as_dict()))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.create_timer(self.params['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(f'recording {len(self.topics)} topics to {self.path}')

    def _writer_for(self, name: str, stamped: bool,
                    tf: Callable[[bytes], bytes] | None = None) -> Callable[[bytes], None]:
        """The callback that writes `name`'s messages; `tf` (serialized message -> a
        serialized TFMessage) also writes the /tf it states."""
        def write(data: bytes) -> None:
            if self._closed:
                return
            self.received += 1
            if stamped and len(data) >= 12:
                stamp = leading_stamp_ns(data)
                self.sim_time_ns = max(stamp, self.sim_time_ns or 0)
            else:
                stamp = self.sim_time_ns or 0
            self.writer.write(name, stamp, data)
            if tf is not None:
                try:
                    self.writer.write(contract.TF_TOPIC.name, stamp, tf(data))
                except (ValueError, IndexError, KeyError, AssertionError) as exc:
                    self.tf_failures += 1
                    self.get_logger().warn(f'no /tf from {name}: {exc}',
                                           throttle_duration_sec=5.0)
        return write

    def _publish_diagnostics(self) -> None:
        counts = self.writer.counts
        values = {'bag': str(self.path), 'messages': sum(counts.values()),
                  'tf_failures': self.tf_failures,
                  **{f'count{topic}': n for topic, n in sorted(counts.items())}}
        self.diag_pub.publish(diagnostic_array(self.sim_time_ns or 0,
                                               self.get_fully_qualified_name(),
                                               'space_id_bringup', OK, 'recording', values))

    def close(self) -> None:
        """Close the bag once (SIGINT, SIGTERM, destruction all end here)."""
        if self._closed:
            return
        self._closed = True
        self.writer.close()
        counts = self.writer.counts
        self.get_logger().info(f'bag closed: {self.path} ({sum(counts.values())} messages)')


def main(args: list[str] | None = None) -> int:
    return run(RecorderNode, args, drain=True)


__all__ = ['RecorderNode', 'main', 'writable_output']

if __name__ == '__main__':
    raise SystemExit(main())
