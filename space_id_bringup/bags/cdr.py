"""The stamp at the start of a CDR message, read without deserialising it (the recorder
logs every message at its own stamp; the load test stamps pre-serialised messages)."""

import struct

from space_id_common.timebase import join

# types whose CDR starts with a builtin_interfaces/Time (a Header, or Clock's clock)
STAMPED_FIRST = frozenset({
    'rosgraph_msgs/msg/Clock', 'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry',
    'geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/InertiaStamped',
    'geometry_msgs/msg/PoseWithCovarianceStamped',
    'diagnostic_msgs/msg/DiagnosticArray',
})
_HEADER = 4  # CDR encapsulation: representation id (2 bytes), options (2 bytes)
_TIME = struct.Struct('<iI'), struct.Struct('>iI')  # little-, big-endian (sec, nanosec)


def _layout(data) -> tuple[struct.Struct, int]:
    if len(data) < _HEADER + 8:
        raise ValueError(f'CDR message of {len(data)} bytes holds no stamp')
    return _TIME[0] if data[1] == 1 else _TIME[1], _HEADER


def leading_stamp_ns(data) -> int:
    """The Time that opens a CDR message (after the 4-byte encapsulation header), in ns."""
    layout, offset = _layout(data)
    sec, nanosec = layout.unpack_from(data, offset)
    return join(sec, nanosec)


def set_leading_stamp(data: bytearray, ns: int) -> None:
    """Overwrite the Time that opens a CDR message (a pre-serialised message re-sent)."""
    layout, offset = _layout(data)
    layout.pack_into(data, offset, ns // 1_000_000_000, ns % 1_000_000_000)
