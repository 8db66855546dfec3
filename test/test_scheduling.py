"""Realtime scheduling of the control loop's nodes (space_id_ros/realtime.py): every thread
or none, and a clear refusal without the privilege (the nodes' parameter: test_graph.py)."""

import errno
import os
import subprocess
import sys

import pytest

from space_id_ros import realtime
from space_id_ros.realtime import realtime_allowed, use_realtime

# run in a child process: the test process itself is never made realtime
CHILD = """
import gc, os, threading
from space_id_ros.realtime import use_realtime
stop = threading.Event()
worker = threading.Thread(target=stop.wait)  # a thread made before (as the middleware's)
worker.start()
got = use_realtime(10)
late = threading.Thread(target=stop.wait)  # and one made after, by a realtime thread
late.start()
policies = {int(t): os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}
stop.set()
print(got.applied, got.detail, sorted(set(policies.values())), len(policies),
      gc.get_freeze_count() > 0, sep='|')
"""


def test_every_thread_goes_to_sched_fifo_or_none_does():
    out = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip()
    applied, detail, policies, threads, frozen = out.split('|')
    assert int(threads) >= 3
    if realtime_allowed(10):  # root or an rtprio limit: said before, seen in the child
        assert applied == 'True' and detail == 'SCHED_FIFO 10'
        assert policies == f'[{os.SCHED_FIFO}]'  # the thread made later inherited it
        assert frozen == 'True'
    else:
        assert applied == 'False' and 'refused' in detail and 'rtprio' in detail
        assert policies == f'[{os.SCHED_OTHER}]'


def test_a_refusal_undoes_the_threads_already_set_and_says_what_is_needed(monkeypatch):
    """Each thread set before the refusal goes back to the policy it had (here: one started
    under `chrt -f 10`, one batch, one normal)."""
    calls = []
    had = {1: (os.SCHED_FIFO, 10), 2: (os.SCHED_BATCH, 0), 3: (os.SCHED_OTHER, 0)}

    def setscheduler(tid, policy, param):
        calls.append((tid, policy, param.sched_priority))
        if policy == os.SCHED_FIFO and param.sched_priority == 50 and tid == 2:
            raise PermissionError(errno.EPERM, 'Operation not permitted')

    monkeypatch.setattr(realtime, '_threads', lambda: [1, 2, 3])
    monkeypatch.setattr(os, 'sched_setscheduler', setscheduler)
    monkeypatch.setattr(os, 'sched_getscheduler', lambda tid: had[tid][0])
    monkeypatch.setattr(os, 'sched_getparam', lambda tid: os.sched_param(had[tid][1]))
    got = use_realtime(50)
    assert not got.applied and got.priority == 50
    assert str(got) == ('normal (SCHED_FIFO 50 refused: Operation not permitted; needs root, '
                        'CAP_SYS_NICE or an rtprio limit, `ulimit -r`)')
    assert calls == [(1, os.SCHED_FIFO, 50), (2, os.SCHED_FIFO, 50),
                     (1, os.SCHED_FIFO, 10), (2, os.SCHED_BATCH, 0)]


def test_priority_zero_changes_nothing_and_a_bad_one_is_named(monkeypatch):
    monkeypatch.setattr(os, 'sched_setscheduler', lambda *a: pytest.fail('changed'))
    got = use_realtime(0)
    assert not got.applied and got.priority == 0
    for bad in (-1, 100):
        with pytest.raises(ValueError, match=rf'realtime_priority: .*\(got {bad}\)'):
            use_realtime(bad)
