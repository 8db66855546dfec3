"""The measurement topics of one stamp, gathered and converted (controller, estimator).

A thin ROS-edge helper: subscribes to the four measurement topics with keep-all reliable
QoS, synchronises them by stamp and hands complete, checked Measurements to a callback.
Refused messages are counted by reason; nothing of a refused message reaches the core.
"""

from collections import Counter
from collections.abc import Callable

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState

from space_id_common import contract
from space_id_common.conversions import MessageError, measurement_from_messages, stamp_ns
from space_id_common.measurements import Measurement
from space_id_common.sync import StampSynchronizer

TYPES = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
         contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}


class MeasurementAssembler:
    """Calls `on_measurement(m)` once per complete, valid stamp, in stamp order (no ROS:
    the offline estimate of a bag uses it directly)."""

    def __init__(self, joint_names, period_ns: int,
                 on_measurement: Callable[[Measurement], None], logger=None) -> None:
        self.joint_names = tuple(joint_names)
        self.period_ns = period_ns
        self.on_measurement = on_measurement
        self.sync = StampSynchronizer(contract.MEASUREMENT_TOPICS)
        self.rejected: Counter = Counter()
        self.accepted = 0
        self.last_stamp_ns: int | None = None
        self._logger = logger

    def add(self, topic: str, msg) -> None:
        """One message of `topic` (also the entry point for tests and bag replay)."""
        for stamp, group in self.sync.add(topic, stamp_ns(msg.header), msg):
            try:
                m = measurement_from_messages(stamp // self.period_ns, group, self.joint_names)
            except MessageError as exc:
                self.rejected[exc.reason] += 1
                if self._logger is not None:
                    self._logger.warn(f'measurement rejected: {exc}',
                                      throttle_duration_sec=2.0)
                continue
            self.accepted += 1
            self.last_stamp_ns = stamp
            self.on_measurement(m)

    def counters(self) -> dict[str, int]:
        """Rejections by reason (conversion and synchronisation)."""
        out = Counter(self.rejected)
        out.update(self.sync.rejected)
        return {f'rejected_{k}': v for k, v in sorted(out.items())}


class MeasurementStream(MeasurementAssembler):
    """The assembler fed by subscriptions of `node` to the four measurement topics."""

    def __init__(self, node: Node, joint_names, period_ns: int,
                 on_measurement: Callable[[Measurement], None]) -> None:
        super().__init__(joint_names, period_ns, on_measurement, node.get_logger())
        for topic, kind in TYPES.items():
            node.create_subscription(kind, topic, self._callback(topic),
                                     contract.MEASUREMENT_QOS)

    def _callback(self, topic: str):
        def receive(msg) -> None:
            self.add(topic, msg)
        return receive
