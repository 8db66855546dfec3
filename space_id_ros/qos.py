"""rclpy QoS profiles of the contract's plain QoS specs (contract.py)."""

from functools import cache

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from space_id_ros.contract import QosSpec

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}
_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}


@cache
def profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a spec (one object per spec: rclpy copies it anyway)."""
    return QoSProfile(reliability=_RELIABILITY[spec.reliability],
                      durability=_DURABILITY[spec.durability],
                      history=_HISTORY[spec.history], depth=max(spec.depth, 1))
