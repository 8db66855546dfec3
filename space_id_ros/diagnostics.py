"""diagnostic_msgs/DiagnosticArray from plain status values (every node publishes one)."""

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from space_id_common.timebase import split

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _text(value) -> str:
    if isinstance(value, float):
        return f'{value:.9g}'
    return str(value)


def diagnostic_array(stamp_ns: int, name: str, hardware_id: str, level: int, message: str,
                     values: Mapping) -> DiagnosticArray:
    """One status named `name` (the node's full name) with its key-value pairs."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=_text(v)) for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp.sec, array.header.stamp.nanosec = split(stamp_ns)
    return array


def values_of(array: DiagnosticArray, name_suffix: str) -> dict[str, str] | None:
    """The key-value pairs of the first status whose name ends with `name_suffix`."""
    for status in array.status:
        if status.name.endswith(name_suffix):
            return {kv.key: kv.value for kv in status.values}
    return None
