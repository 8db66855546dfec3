"""Load (issue 6, item 5): measurements at 10x the nominal rate for 60 s. The estimator
node's memory stays bounded, its estimate is the one the core computes from the same
samples, and it reports the overload."""

import json
import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph import SideNode, free_domain
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_bad_messages import _measurement

from space_id_bringup.graph import Graph, private_environment
from space_id_common import contract
from space_id_common.conversions import measurement_messages
from space_id_common.diagnostics import values_of
from space_id_common.measurement_stream import MeasurementAssembler
from space_id_common.node_tools import publish_reliably
from space_id_common.robot import load_robot_model
from space_id_estimator.estimator import EstimatorConfig, MomentumEstimator

pytestmark = [pytest.mark.ros, pytest.mark.slow]
NOMINAL_HZ = 200.0
LOAD = 10.0
# the 60 s in a full run (SPACE_ID_LOAD_SECONDS=60, figures in the README); the
# suite runs 20 s to stay within its time budget
SECONDS = float(os.environ.get('SPACE_ID_LOAD_SECONDS', '20'))


def _rss_kib(pid: int) -> int:
    with open(f'/proc/{pid}/status') as f:
        return next(int(line.split()[1]) for line in f if line.startswith('VmRSS'))


def test_ten_times_the_nominal_rate_for_a_minute(tmp_path):
    robot = load_robot_model()
    domain = free_domain()
    side = SideNode('load', domain)
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    pubs = {t: side.node.create_publisher(k, t, contract.MEASUREMENT_QOS)
            for t, k in kinds.items()}
    diagnostics = []
    side.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.append(
        values_of(m, '/estimator')), 100)
    rss = []
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {'noise': 'nominal'})
            pid = graph.procs['estimator'][0].pid
            assert side.wait_for(lambda: all(p.get_subscription_count() >= 1
                                             for p in pubs.values()), 30)
            time.sleep(0.5)
            msgs = {t: k() for t, k in kinds.items()}
            start = time.monotonic()
            step = retries = 0
            next_sample = start + 10.0
            while (now := time.monotonic()) < start + SECONDS:
                due = int((now - start) * NOMINAL_HZ * LOAD)
                while step < due:
                    measurement_messages(_measurement(step), step * 5_000_000,
                                         robot.joint_names, msgs)
                    for topic, msg in msgs.items():
                        retries += publish_reliably(pubs[topic], msg)
                    step += 1
                if now >= next_sample:
                    rss.append(_rss_kib(pid))
                    next_sample += 10.0
                time.sleep(0.001)
            published, wall = step, time.monotonic() - start
            answer = None
            for _ in range(600):
                result = side.call(Trigger, 'estimator/solve')
                answer = json.loads(result.message) if result else None
                if answer and answer['samples'] >= published:
                    break
                time.sleep(0.2)
            rss.append(_rss_kib(pid))
            graph.check()
    finally:
        side.close()
    # reliable keep-all: the estimator's back-pressure holds the source to what it takes
    # (README: about 2x the nominal rate on this machine, not the 10x attempted)
    achieved = published / wall / NOMINAL_HZ
    print(f'source attempted {LOAD:.0f}x, achieved {achieved:.2f}x the nominal rate; '
          f'estimator RSS {rss[0] / 1024:.1f} -> {max(rss) / 1024:.1f} MiB; '
          f'{retries} publishes retried')
    # (the achieved rate is a property of the machine, reported, not asserted)
    assert answer['samples'] == published  # nothing lost
    # memory: after the first 10 s, no growth worth the name (bounded queues)
    assert max(rss) - rss[0] < 30 * 1024, rss
    seen = [d for d in diagnostics if d]
    assert any(d['overloaded'] == 'True' for d in seen)
    # not corrupted: the core on the same samples gives the same estimate
    core = MomentumEstimator(robot, EstimatorConfig(wrench_sigma=(0.5, 0.5)))
    assembler = MeasurementAssembler(robot.joint_names, 5_000_000, core.ingest,
                                     on_wrench=core.ingest_wrench)
    for k in range(published):  # through the same conversions as the node
        measurement_messages(_measurement(k), k * 5_000_000, robot.joint_names, msgs)
        for topic, msg in msgs.items():
            assembler.add(topic, msg)
    estimate = core.solve()
    if estimate is None:  # nothing identifiable in this synthetic motion: neither says one
        assert 'theta' not in answer
    else:
        theta = estimate.theta
        assert np.max(np.abs(np.asarray(answer['theta']) - theta)) <= 1e-9 * np.max(
            np.abs(theta))
