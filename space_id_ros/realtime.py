"""Realtime scheduling for the two nodes on the control loop: the sim and the controller.

A loop that must answer within its control period on a shared machine cannot wait for the
kernel's fair share of the CPU: every thread of the process (the middleware's receive and
event threads too, made at `rclpy.init` before the node; threads made later inherit the
policy) goes to SCHED_FIFO at the priority asked for, and the objects of start-up (modules,
the robot model, messages) are frozen out of the garbage collector, so that a full
collection scans only what the run makes. As ros2_control's controller manager does with its
`thread_priority`: best effort, a node without the privilege (root, CAP_SYS_NICE or an
`rtprio` limit) says so and runs on at normal priority. docs/graph.md has the measurements.
"""

import gc
import os
import resource
from dataclasses import dataclass

PRIORITY_MAX = 99  # SCHED_FIFO priorities are 1-99 on Linux; 0 here: normal scheduling


@dataclass(frozen=True)
class Scheduling:
    """What a node asked for and got."""

    priority: int  # asked for; 0: not asked
    applied: bool
    detail: str  # for the log and the diagnostics

    def __str__(self) -> str:
        return self.detail


def _threads() -> list[int]:
    """The thread ids of this process."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:  # no /proc: this thread only
        return [0]


def realtime_allowed(priority: int) -> bool:
    """Whether this process may use SCHED_FIFO at `priority`: root (taken to hold
    CAP_SYS_NICE), or an `rtprio` limit at least that high."""
    if os.geteuid() == 0:
        return True
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return soft == resource.RLIM_INFINITY or soft >= priority


def use_realtime(priority: int) -> Scheduling:
    """SCHED_FIFO at `priority` (1-99) for every thread of this process and the start-up
    objects frozen out of the garbage collector; 0 leaves the process as it is."""
    if not 0 <= priority <= PRIORITY_MAX:
        raise ValueError(f'realtime_priority: must be 0 (off) or 1-{PRIORITY_MAX} '
                         f'(got {priority})')
    if priority == 0:
        return Scheduling(0, False, 'normal (realtime_priority 0)')
    if not hasattr(os, 'sched_setscheduler'):
        return Scheduling(priority, False, 'normal (SCHED_FIFO: not on this platform)')
    param = os.sched_param(priority)
    before = {}  # each thread's policy and parameters, to go back to on a refusal
    try:
        for tid in _threads():
            try:
                before[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:  # a thread that ended meanwhile
                continue
    except PermissionError as exc:
        for tid, (policy, was) in before.items():  # all or none: a half-realtime process
            try:                                    # is the worst of both
                os.sched_setscheduler(tid, policy, was)
            except OSError:
                continue
        return Scheduling(priority, False,
                          f'normal (SCHED_FIFO {priority} refused: {exc.strerror}; needs '
                          'root, CAP_SYS_NICE or an rtprio limit, `ulimit -r`)')
    gc.collect()
    gc.freeze()
    return Scheduling(priority, True, f'SCHED_FIFO {priority}')


def log_scheduling(node, scheduling: Scheduling) -> None:
    """Say what the node got: info when applied, a warning when asked for and refused."""
    if scheduling.applied:
        node.get_logger().info(f'scheduling: {scheduling}')
    elif scheduling.priority:
        node.get_logger().warn(f'scheduling: {scheduling}')
