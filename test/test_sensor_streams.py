"""Sensor streams at their own rates and latencies (docs/design.md, "Time").

Checked: the scenario's `sensors` are validated in one line naming the key; the sim samples
each sensor at its rate (inside control periods too), stamps it with the time it measured
and publishes it `latency` later, the efforts and wrenches being means over the sensor's
own period; the stamp-ordered merge gives one sequence whatever the interleaving; the
controller's inputs are brought forward to the step; the estimator and the closed loop
work on any mix of stamps.
"""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from space_id_common.measurements import Command, Reading, readings_of
from space_id_common.merge import ReadingMerger
from space_id_common.scenario import (
    SENSORS,
    ScenarioError,
    load_scenario,
    parse_scenario,
    with_overrides,
)
from space_id_common.schedule import SensorSchedule
from space_id_control.inputs import ControllerInputs, IdentificationReports
from space_id_sim.simulator import Simulator

REALISTIC = {'joint_states': {'rate': 500.0}, 'base_odom': {'rate': 100.0},
             'base_wrench': {'rate': 200.0}, 'target_odom': {'rate': 10.0, 'latency': 0.1}}


@pytest.fixture(scope='module')
def paper_cube(repo_root):
    return load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')


def _scenario(paper_cube, sensors='realistic', **changes):
    return replace(with_overrides(paper_cube, sensors=sensors), **changes)


# ------------------------------------------------------------------ the scenario key
@pytest.mark.parametrize('sensors, message', [
    ({'joint_states': {'rate': 300.0}}, 'sensors.joint_states.rate: must divide the '
     'physics rate 1000 Hz (1 / physics_dt) (got 300.0)'),
    ({'target_odom': {'rate': 10.0, 'latency': -0.05}}, 'sensors.target_odom.latency: must '
     'be >= 0 (got -0.05)'),
    ({'star_tracker': {'rate': 10.0}}, 'sensors.star_tracker: '),
    ({'base_odom': {'rate': 100.0, 'jitter': 0.01}}, 'sensors.base_odom.jitter: '),
    ({'base_odom': 100.0}, 'sensors.base_odom: must be a mapping {rate, latency} (got '
     '100.0)'),
    ('fast', "sensors: must be one of ideal, realistic, pose_only or a mapping of sensor "
     "to {rate, latency} (got 'fast')"),
    ({'joint_states': {'rate': 4000.0}}, 'sensors.joint_states.rate: must divide the '
     'physics rate 1000 Hz (1 / physics_dt) (got 4000.0)'),
])
def test_bad_sensor_streams_are_refused_in_one_line_naming_the_key(sensors, message):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({'target': {'mass': 100.0, 'com': [0.5, 0.5, 0.5],
                                   'inertia': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]},
                        'sensors': sensors})
    text = str(info.value)
    assert '\n' not in text and text.startswith(message.split(' ')[0]), text
    assert message in text, text


def test_sensor_streams_default_to_every_control_step_and_read_a_preset(paper_cube):
    schedule = SensorSchedule(paper_cube)
    assert schedule.is_lockstep_default
    assert all(s.period_ns == 5_000_000 and s.latency_ns == 0
               for s in schedule.streams.values())
    real = SensorSchedule(_scenario(paper_cube))
    assert not real.is_lockstep_default
    assert real.streams['target_odom'].period_ns == 100_000_000
    assert real.streams['target_odom'].latency_ns == 100_000_000
    assert real.streams['joint_states'].period_ns == 2_000_000
    same = SensorSchedule(_scenario(paper_cube, REALISTIC))
    assert same.streams == real.streams


def test_the_schedule_says_when_a_stamp_is_published_and_what_a_step_has():
    scenario = parse_scenario({'target': {'mass': 100.0, 'com': [0.5, 0.5, 0.5],
                                          'inertia': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]},
                               'sensors': {**REALISTIC, 'target_odom': {
                                   'rate': 10.0, 'latency': 0.102}}})
    s = SensorSchedule(scenario)
    ms = 1_000_000
    assert s.publish_ns('target_odom', 100 * ms) == 205 * ms  # 202 ms: the next step
    assert s.publish_ns('joint_states', 6 * ms) == 10 * ms
    assert list(s.samples_between('joint_states', 5 * ms, 10 * ms)) == [6 * ms, 8 * ms,
                                                                       10 * ms]
    # the 4 ms joint sample is the last the 5 ms step gets; the 10 ms one, the 10 ms step's
    assert s.complete_until('joint_states', 4 * ms) == 5 * ms
    assert s.complete_until('joint_states', 10 * ms) == 10 * ms
    # no navigation yet: every step before the first one's publication is complete
    assert s.complete_until('target_odom', None) == 100 * ms
    # the estimate of 1 s is solved at its navigation sample, published 0.102 s later
    assert s.report_ns(1_000 * ms) == 1_105 * ms


@pytest.mark.parametrize('sensors', [{}, REALISTIC])
def test_the_sampling_instants_of_a_period_are_every_sensors_stamps_in_it(paper_cube, sensors):
    """The default streams' answer (every sensor at every step) is the general one's."""
    s = SensorSchedule(_scenario(paper_cube, sensors))
    for start in range(0, 400 * s.control_ns, s.control_ns):
        end = start + s.control_ns
        stamps = {t for name in s.streams for t in s.samples_between(name, start, end)}
        assert s.instants_between(start, end) == sorted(stamps)
        for stamp in stamps:
            assert s.samples_at(stamp) == tuple(name for name, stream in s.streams.items()
                                                if stamp % stream.period_ns == 0)


def test_a_report_reaches_the_controller_at_the_step_after_the_one_it_can_exist_at():
    """As in-process: the estimate of 1 s exists at the 1.105 s step, the controller has it
    from the 1.110 s step on, however early it came; in stamp order."""
    scenario = parse_scenario({'target': {'mass': 100.0, 'com': [0.5, 0.5, 0.5],
                                          'inertia': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]},
                               'sensors': {**REALISTIC, 'target_odom': {
                                   'rate': 10.0, 'latency': 0.102}}})
    reports = IdentificationReports(SensorSchedule(scenario))
    ms = 1_000_000
    reports.add(1_100 * ms, True)  # came first, though later
    reports.add(1_000 * ms, False)
    assert reports.due(1_000 * ms) == []
    assert reports.due(1_105 * ms) == []
    assert reports.due(1_110 * ms) == [(1_000 * ms, False)]
    assert reports.due(1_110 * ms) == []  # taken off
    assert reports.due(1_210 * ms) == [(1_100 * ms, True)]


# ------------------------------------------------------------------ the sim
def _run(scenario, steps, torque=lambda k: np.zeros(6), keep_truth=False):
    sim = Simulator(scenario, keep_truth=keep_truth)
    published = [(0, sim.readings())]
    for k in range(steps):
        sim.apply(Command(k, sim.time, torque(k), np.zeros(6)))
        sim.advance()
        published.append((sim.time_ns, sim.readings()))
    return sim, published


def test_each_sensor_samples_at_its_rate_and_publishes_latency_later(paper_cube):
    scenario = _scenario(paper_cube, noise='none')
    _, published = _run(scenario, 60)
    stamps = {name: [] for name in SENSORS}
    for step_ns, readings in published:
        assert [r.key for r in readings] == sorted(r.key for r in readings)
        for r in readings:
            stamps[r.sensor].append(r.stamp_ns)
            latency = 100_000_000 if r.sensor == 'target_odom' else 0
            # published at the first control step at or after stamp + latency
            assert step_ns - 5_000_000 < r.stamp_ns + latency <= step_ns
    ms = 1_000_000
    assert stamps['joint_states'] == list(range(0, 300 * ms + 1, 2 * ms))
    assert stamps['base_odom'] == list(range(0, 300 * ms + 1, 10 * ms))
    assert stamps['base_wrench'] == list(range(0, 300 * ms + 1, 5 * ms))
    assert stamps['target_odom'] == [0, 100 * ms, 200 * ms]  # 300 ms comes at 400 ms


def test_a_sample_is_the_state_of_its_instant_and_the_mean_of_what_acted(paper_cube):
    """The physics does not depend on the sensors: at a common stamp a realistic reading is
    the ideal one bit for bit; inside a period it is the state of then; an effort is the
    mean of the torques that acted over the sensor's own period."""
    def torque(k):
        return np.full(6, 0.5 * (k % 3))

    ideal, ideal_published = _run(replace(paper_cube, noise='none'), 40, torque)
    real, real_published = _run(_scenario(paper_cube, noise='none'), 40, torque)
    ideal_at = {(r.sensor, r.stamp_ns): r for _, rs in ideal_published for r in rs}
    inside = 0
    for _, readings in real_published:
        for r in readings:
            twin = ideal_at.get((r.sensor, r.stamp_ns))
            if twin is None:
                inside += 1
                continue
            if r.sensor == 'joint_states':
                continue  # the effort's period differs (2 ms, 5 ms)
            for name, value in r.values.items():
                np.testing.assert_array_equal(value, twin.values[name], err_msg=name)
    assert inside > 0
    joints = {r.stamp_ns: r for _, rs in real_published for r in rs
              if r.sensor == 'joint_states'}
    # 6 ms: 1 ms of the period from 0 (torque of step 0) and 1 ms of the one from 5 ms
    np.testing.assert_allclose(joints[6_000_000].joint_effort,
                               0.5 * (torque(0) + torque(1)), atol=1e-12)
    np.testing.assert_array_equal(joints[8_000_000].joint_effort, torque(1))
    np.testing.assert_array_equal(joints[0].joint_effort, np.zeros(6))
    # a joint sample inside a period: the state at that physics step, between its ends
    position = {k: r.joint_position for k, r in joints.items()}
    between = position[6_000_000]
    assert not np.array_equal(between, position[4_000_000])


def test_the_truth_readings_share_the_instants_of_the_noisy_ones(paper_cube):
    _, published = _run(_scenario(paper_cube), 30, keep_truth=True)
    for _, pairs in published:
        for noisy, truth in pairs:
            assert (noisy.sensor, noisy.stamp_ns) == (truth.sensor, truth.stamp_ns)


# ------------------------------------------------------------------ the merge
def _streams(seed: int = 0) -> list[Reading]:
    rng = np.random.default_rng(seed)
    out = []
    for sensor, period in (('joint_states', 2), ('base_odom', 10), ('base_wrench', 5),
                           ('target_odom', 100)):
        out += [Reading(sensor, t * 1_000_000, {'x': rng.standard_normal(1)})
                for t in range(0, 400, period)]
    return out


@settings(max_examples=40, deadline=None)
@given(order=st.randoms(use_true_random=False))
def test_the_merge_releases_one_sequence_whatever_the_interleaving(order):
    readings = _streams()
    by_sensor = {}
    for r in readings:
        by_sensor.setdefault(r.sensor, []).append(r)
    interleaved = []  # each stream in order, the streams shuffled against each other
    queues = {k: list(v) for k, v in by_sensor.items()}
    while queues:
        sensor = order.choice(sorted(queues))
        interleaved.append(queues[sensor].pop(0))
        if not queues[sensor]:
            del queues[sensor]
    merger = ReadingMerger()
    out = [r for reading in interleaved for r in merger.add(reading)]
    expected = sorted(readings, key=lambda r: r.key)
    released = len(out)
    assert [r.key for r in out] == [r.key for r in expected[:released]]
    # what is held is only what some stream has not yet passed: after 300 ms everything
    # up to the last navigation stamp is out
    assert all(r.key in {e.key for e in expected[:released]} for r in out)
    assert {r.key for r in expected if r.stamp_ns <= 300_000_000} <= {r.key for r in out}
    assert [r.key for r in merger.flush()] == [r.key for r in expected[released:]]


def test_the_merge_refuses_what_would_break_the_order_and_keeps_its_state():
    merger = ReadingMerger(('joint_states', 'target_odom'))
    ms = 1_000_000

    def reading(sensor, t):
        return Reading({'a': 'joint_states', 'b': 'target_odom'}[sensor], t * ms, {})

    assert merger.add(reading('a', 1)) == []
    assert [r.stamp_ns for r in merger.add(reading('b', 2))] == [ms]
    for bad, reason in ((reading('a', 1), 'duplicate'), (reading('b', 1), 'out_of_order')):
        assert merger.refusal(bad) == reason
        assert merger.add(bad) == []
    assert dict(merger.rejected) == {'duplicate': 1, 'out_of_order': 1}
    assert merger.pending == 1  # b at 2 ms waits for a
    assert [r.stamp_ns for r in merger.add(reading('a', 3))] == [2 * ms]


def test_a_silent_stream_holds_the_others_back_at_most_max_wait():
    merger = ReadingMerger(('joint_states', 'target_odom'), max_wait_ns=100)
    out = [r for t in range(0, 400, 10)
           for r in merger.add(Reading('joint_states', t, {}))]
    assert [r.stamp_ns for r in out] == list(range(0, 290, 10))  # navigation never spoke
    # it speaks late: its past is stale, its present goes on
    assert merger.refusal(Reading('target_odom', 100, {})) == 'stale'
    assert merger.add(Reading('target_odom', 395, {})) != []


# ------------------------------------------------------------------ the controller
def test_the_controller_inputs_bring_each_stream_forward_to_the_step(paper_cube):
    sim = Simulator(replace(paper_cube, noise='none'))
    m = sim.measure()
    inputs = ControllerInputs()
    joints, base, wrench, target = readings_of(m, 0)
    assert inputs.measurement(0, 0) is None  # not even the robot's own state: nothing
    for reading in (joints, base, wrench):
        inputs.add(reading)
    robot_only = inputs.measurement(0, 0)  # no navigation yet: the robot's state alone
    assert robot_only.joint_position is m.joint_position
    assert robot_only.target_position is None and robot_only.target_twist is None
    inputs.add(target)
    same = inputs.measurement(0, 0)
    for name in ('joint_position', 'base_position', 'target_position', 'target_orientation'):
        assert getattr(same, name) is getattr(m, name)  # fresh: used as it is
    later = inputs.measurement(20, 100_000_000)
    pose = pin.XYZQUATToSE3(np.concatenate([m.target_position, m.target_orientation]))
    moved = pose * pin.exp6(pin.Motion(0.1 * m.target_twist))
    np.testing.assert_allclose(later.target_position, moved.translation, atol=1e-12)
    np.testing.assert_allclose(later.joint_position, m.joint_position
                               + 0.1 * m.joint_velocity, atol=1e-15)
    assert later.stamp == 0.1 and later.step == 20
    assert inputs.add(target) == 'duplicate'


@pytest.mark.slow
def test_with_late_navigation_the_first_contact_is_taken_when_it_happens():
    """Navigation first arrives at 0.1 s: meanwhile the controller holds the arm (left
    without torque, the actuation noise set the tip moving and the controller took that for
    the first contact, 41 mm before the fingertips met the face)."""
    from space_id_bringup.closed_loop import run_closed_loop
    from space_id_common.paths import scenario_path
    from space_id_common.scenario import load_scenario, with_overrides

    scenario = replace(with_overrides(load_scenario(scenario_path('target_b')), seed=7,
                                      sensors='realistic'), duration=1.0)
    result = run_closed_loop(scenario, progress=False)
    seen, true = result.controller['first_contact_time'], result.contact['first_contact_time']
    assert true is not None and 0.3 < true < 0.8
    assert true <= seen <= true + 0.05  # the tip's jump at the impact, a few steps later
