"""Load: measurements at 10x the nominal rate for 60 s. The estimator
node's memory stays bounded, its estimate is the one the core computes from the same
samples and still the target's, and it reports the overload.

The stream is a real closed-loop run of the paper cube (20 s, nominal noise), replayed in a
loop with its stamps running on and a 100 ms hole between laps: the hole is more than the
estimator bridges, so each lap is its own chain of rows and all of them are true of the
same target. (A stream of unrelated states made every solve a 0.6 s projection of a wild
estimate, so the test measured the projection instead of the node's intake.)"""

import os
import struct
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph import ROBOT_PARAMS, SideNode, short_scenario
from sensor_msgs.msg import JointState
from streams import record_measurements

from space_id_bringup.graph import Graph, private_environment, random_domain
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_common.timebase import split
from space_id_estimator.estimator import MomentumEstimator
from space_id_estimator.session import EstimationSession, config_from
from space_id_ros import contract
from space_id_ros.assembly import ReadingAssembler
from space_id_ros.conversions import measurement_messages
from space_id_ros.diagnostics import values_of
from space_id_ros.node_tools import publish_reliably
from space_id_ros.qos import profile

pytestmark = [pytest.mark.ros, pytest.mark.slow]
NOMINAL_HZ = 200.0
LOAD = 10.0
# 60 s in a full run (SPACE_ID_LOAD_SECONDS=60, figures in docs/hardening.md); the
# suite runs 20 s to stay within its time budget
SECONDS = float(os.environ.get('SPACE_ID_LOAD_SECONDS', '20'))
HOLE = 20  # stamps left out between laps: 100 ms, more than the estimator bridges


def _lap_index(stream, step):
    """Index in `stream` of the sample published at `step` (None inside the hole between
    laps)."""
    k = step % (len(stream) + HOLE)
    return k if k < len(stream) else None


def _serialized_laps(stream, joint_names, kinds):
    """Every sample's four messages as CDR, once: a lap is published by writing the step's
    stamp into the header (the first field of each), so the source costs little CPU."""
    frames = []
    for m, _ in stream:
        msgs = measurement_messages(m, 0, joint_names, {t: k() for t, k in kinds.items()})
        frames.append({t: bytearray(serialize_message(msg)) for t, msg in msgs.items()})
    assert all(data[1] == 1 for data in frames[0].values())  # little-endian CDR
    return frames


def _stamped(data: bytearray, ns: int) -> bytes:
    struct.pack_into('<iI', data, 4, *split(ns))
    return bytes(data)


def _rss_kib(pid: int) -> int:
    with open(f'/proc/{pid}/status') as f:
        return next(int(line.split()[1]) for line in f if line.startswith('VmRSS'))


def test_ten_times_the_nominal_rate_for_a_minute(tmp_path):
    robot = load_robot_model()
    scenario = load_scenario(short_scenario(tmp_path, 20.0))
    stream, _ = record_measurements(scenario, robot)
    domain = random_domain()
    side = SideNode('load', domain)
    kinds = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
             contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}
    pubs = {t: side.node.create_publisher(k, t, profile(contract.MEASUREMENT_QOS))
            for t, k in kinds.items()}
    diagnostics = []
    side.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.append(
        values_of(m, '/estimator')), 100)
    rss = []
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {'noise': 'nominal', **ROBOT_PARAMS})
            pid = graph.procs['estimator'][0].pid
            assert side.wait_for(lambda: all(p.get_subscription_count() >= 1
                                             for p in pubs.values()), 30)
            time.sleep(0.5)
            frames = _serialized_laps(stream, robot.joint_names, kinds)
            start = time.monotonic()
            step = retries = sent = 0
            next_sample = start + 10.0
            while (now := time.monotonic()) < start + SECONDS:
                due = int((now - start) * NOMINAL_HZ * LOAD)
                while step < due:
                    k = _lap_index(stream, step)
                    if k is not None:
                        for topic, data in frames[k].items():
                            retries += publish_reliably(pubs[topic],
                                                        _stamped(data, step * 5_000_000))
                        sent += 1
                    step += 1
                if now >= next_sample:
                    rss.append(_rss_kib(pid))
                    next_sample += 10.0
                time.sleep(0.001)
            published, wall = sent, time.monotonic() - start
            # (a backlog drains before ~/solve is answered: 60 s was outlasted beside a graph
            # run on the two cores)
            answer = side.solve_until(published, stall=180.0)
            behind = time.monotonic() - start - wall  # the estimator's backlog at the end
            rss.append(_rss_kib(pid))
            graph.check()
    finally:
        side.close()
    # reliable keep-all: the estimator's back-pressure holds the source to what it takes
    achieved = step / wall / NOMINAL_HZ
    print(f'source attempted {LOAD:.0f}x, achieved {achieved:.2f}x the nominal rate; '
          f'estimator RSS {rss[0] / 1024:.1f} -> {max(rss) / 1024:.1f} MiB; '
          f'{retries} publishes retried; estimator done {behind:.1f} s after the source')
    # (the achieved rate is a property of the machine, reported, not asserted)
    assert answer['samples'] == published  # nothing lost
    # memory: after the first 10 s, no growth worth the name (bounded queues)
    assert max(rss) - rss[0] < 30 * 1024, rss
    seen = [d for d in diagnostics if d]
    assert any(d['overloaded'] == 'True' for d in seen)
    # with an estimate, the diagnostics carry the floor of its information
    assert any(float(d.get('bound_mass_rel', 'nan')) > 0 for d in seen)
    # not corrupted: the core on the same samples gives the same estimate
    core = MomentumEstimator(robot, config_from({'noise': 'nominal'}))  # the node's
    session = EstimationSession(core, 1_000_000_000)
    assembler = ReadingAssembler(robot.joint_names, session.add, refusal=session.refusal)
    msgs = {t: k() for t, k in kinds.items()}
    for k in range(step):  # through the same conversions as the node
        index = _lap_index(stream, k)
        if index is not None:
            measurement_messages(stream[index][0], k * 5_000_000, robot.joint_names, msgs)
            for topic, msg in msgs.items():
                assembler.add(topic, msg)
    theta = core.solve().theta
    assert np.max(np.abs(np.asarray(answer['theta']) - theta)) <= 1e-9 * np.max(np.abs(theta))
    # and still the target's: the nominal mass (0.5 %) and CoM (5 mm) bounds
    target = scenario.target
    assert abs(theta[0] - target.mass) <= 0.005 * target.mass
    assert np.linalg.norm(theta[1:4] / theta[0] - np.asarray(target.com)) <= 0.005
