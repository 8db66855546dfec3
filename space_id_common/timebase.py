"""Simulation time as integer nanoseconds, the form ROS stamps carry.

Every stamp is made as ns / 1e9 from an exact integer, so a time that crosses the graph as
(sec, nanosec) comes back bit for bit: the node graph, a bag and the in-process loop see the
same floats.
"""

NS_PER_S = 1_000_000_000


def to_ns(seconds: float) -> int:
    """Nearest integer nanoseconds."""
    return int(round(seconds * NS_PER_S))


def to_seconds(ns: int) -> float:
    return ns / NS_PER_S


def split(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time."""
    return ns // NS_PER_S, ns % NS_PER_S


def join(sec: int, nanosec: int) -> int:
    return int(sec) * NS_PER_S + int(nanosec)
