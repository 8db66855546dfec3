"""Realtime mode on the four shipped scenarios, a minute each, through `space-id demo --mode
realtime`: the graph (sim, controller, estimator, recorder as processes) paced by the wall
clock keeps the contact figures of the lockstep loop and misses no deadline that the host's
own stalls do not explain.

Beside each run a probe on every CPU (stalls.py) notes each wake-up the host delayed by more
than a quarter of a millisecond, and when. A miss needs the host to take milliseconds from
the loop (its round trip is about a third of its period): a miss the sim saw with no stall
of the host just before it is the code's, and fails. A run whose misses each follow a
stall says nothing about the code; it is skipped, naming the stalls. A run without a miss
must keep the lockstep loop's impacts and separations and the wall clock's pace. Nothing
here asserts how fast the machine is.
"""

import pytest
from rosgraph import short_scenario
from stalls import StallProbe

from space_id_bringup.closed_loop import run_closed_loop
from space_id_bringup.demo import run_demo
from space_id_bringup.graph import REALTIME_PRIORITY, random_domain
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_ros.realtime import realtime_allowed

SCENARIOS = ('paper_cube', 'target_a', 'target_b', 'target_c')
DURATION = 60.0  # s of each scenario


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.realtime
@pytest.mark.parametrize('name', SCENARIOS)
def test_realtime_keeps_the_lockstep_contact_and_every_deadline(name, tmp_path):
    if not realtime_allowed(REALTIME_PRIORITY):
        pytest.skip(f'SCHED_FIFO {REALTIME_PRIORITY} is not allowed here (no root, '
                    'CAP_SYS_NICE or rtprio limit): realtime mode has no guarantee to test')
    path = short_scenario(tmp_path, DURATION, base=name)
    scenario = load_scenario(path)
    lockstep = run_closed_loop(scenario, load_robot_model(), progress=False).contact
    with StallProbe() as probe:
        report = run_demo(str(path), tmp_path / 'run', mode='realtime', progress=False,
                          domain=random_domain())
    assert probe.fifo, 'the probe did not get its realtime priority'
    timing = report['timing']
    misses, period = timing['deadline_misses'], scenario.control_dt
    # the sim keeps the times of its latest misses; more than that is no realtime run
    assert misses <= len(timing['miss_times']), f'{misses} deadline misses: {probe.summary()}'
    unexplained = probe.unexplained(timing['miss_times'], period)
    assert not unexplained, (f'{len(unexplained)} of {misses} deadline misses with no stall '
                             f'of the host before them ({probe.summary()})')
    if misses:
        pytest.skip(f'{misses} deadline misses, each after a stall of the host '
                    f'({probe.summary()}): nothing to say about the code')
    contact = report['contact']
    assert (contact['impacts'], contact['separations']) == (
        lockstep['impacts'], lockstep['separations']), (contact, lockstep)
    assert report['ending']['ending'] == 'duration'
    assert abs(report['timing']['sim_real_time_factor'] - 1.0) <= 0.01, report['timing']
    assert report['live_samples'] == report['offline_samples'] == scenario.steps
