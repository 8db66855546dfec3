"""The measurement topics of a node, assembled into Measurements (controller, estimator).

Subscribes to the measurement topics (the four a node's work reads; the controller to both
navigation topics, target/odom and target/pose, whichever the stack publishes) with
keep-all reliable QoS (overridable with the standard `qos_overrides.` parameters) and feeds
the assembler (assembly.py), which checks every message and hands its reading to a
callback; it also tracks the input rate and how busy the node is.
"""

import time
from collections.abc import Callable

from geometry_msgs.msg import PoseWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState

from space_id_common.measurements import Reading
from space_id_ros import contract
from space_id_ros.assembly import InputRate, ReadingAssembler
from space_id_ros.qos import profile

TYPES = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
         contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry,
         contract.TARGET_POSE: PoseWithCovarianceStamped}


class MeasurementStream(ReadingAssembler):
    """The assembler fed by subscriptions of `node` to the measurement topics `topics` (by
    default every one); the input rate is that of joint_states against `nominal_hz`."""

    def __init__(self, node: Node, joint_names, nominal_hz: float,
                 on_reading: Callable[[Reading], None],
                 refusal: Callable[[Reading], str | None] | None = None,
                 require_effort: bool = True, topics=tuple(TYPES),
                 frames: contract.Frames = contract.DEFAULT_FRAMES) -> None:
        super().__init__(joint_names, on_reading, node.get_logger(), refusal, require_effort,
                         frames)
        self.input = InputRate(nominal_hz)
        self.topics = tuple(topics)  # only what the node's work reads is subscribed to
        for topic, kind in ((t, TYPES[t]) for t in self.topics):
            # reliable keep-all unless the user overrides it (a best-effort sensor, say):
            # qos_overrides.<topic>.subscription.{reliability,history,depth,durability}
            node.create_subscription(
                kind, topic, self._callback(topic), profile(contract.MEASUREMENT_QOS),
                qos_overriding_options=QoSOverridingOptions.with_default_policies())

    def _callback(self, topic: str):
        def receive(msg) -> None:
            start = time.perf_counter()
            if topic == contract.JOINT_STATES:
                self.input.tick()
            self.add(topic, msg)
            self.input.spent(time.perf_counter() - start)
        return receive

    def counters(self) -> dict:
        return {**super().counters(), **self.input.values()}
