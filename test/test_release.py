"""A contact that lasts and ends well: the workspace monitor, the base that follows, the gap
to the touched face, the estimator's progress and the release (in-process)."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from space_id_bringup.closed_loop import run_closed_loop
from space_id_common.paths import scenario_path
from space_id_common.robot import load_robot_model
from space_id_common.scenario import AccuracySpec, load_scenario, with_overrides
from space_id_control.controller import ContactController
from space_id_control.gap import FaceGap
from space_id_control.workspace import (
    BaseFollower,
    FollowConfig,
    ReleaseLimits,
    WorkspaceMonitor,
)
from space_id_estimator.estimator import MomentumEstimator, identification
from space_id_estimator.session import estimator_config
from space_id_experiments.envelope import (
    COM_OFFSET,
    DRIFT,
    EDGE,
    MASS,
    SPIN,
    generate_scenarios,
)

NAMES = ('joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6')
LOWER, UPPER = np.full(6, -2.8), np.full(6, 2.8)


def _monitor(**limits) -> WorkspaceMonitor:
    return WorkspaceMonitor(LOWER, UPPER, NAMES, ReleaseLimits(**limits), (1.8, 1.8), elbow=2)


def test_workspace_monitor_names_the_margin_that_runs_low():
    monitor = _monitor()
    assert monitor.reach[1] == pytest.approx(3.6)
    assert monitor.reach[0] == pytest.approx(3.6 * np.cos(1.4), rel=1e-6)  # elbow at 2.8
    joints = np.zeros(6)
    monitor.update(np.ones(6), joints, 2.4)
    assert monitor.low() is None
    monitor.update(np.full(6, 0.8), joints, 2.4)  # det 0.26 of the start's
    assert monitor.low().startswith('manipulability 0.262')
    monitor.update(np.ones(6), np.array([0, 0, 2.7, 0, 0, 0]), 2.4)
    assert monitor.low() == 'joint3 margin 0.100 rad < 0.15 rad'
    monitor.update(np.ones(6), joints, 3.45)  # nearly straight
    assert monitor.low() == 'wrist travel left 0.150 m < 0.3 m'
    assert monitor.min_manipulability == pytest.approx(0.8**6)
    assert monitor.min_travel_left == pytest.approx(0.15)


def test_base_follower_moves_slowly_toward_the_pose_that_restores_the_arm():
    follower = BaseFollower(FollowConfig(time_constant=10.0, max_speed=0.05), 0.005)
    base, tool = pin.SE3.Identity(), pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.0]))
    follower.start(base, tool)
    moved = pin.SE3(np.eye(3), np.array([3.2, 0.0, 0.0]))  # the tip yielded 0.2 m outward
    reference, twist = follower.step(moved, follow=True)
    assert reference.translation == pytest.approx(np.zeros(3))
    assert twist[:3] == pytest.approx([0.02, 0.0, 0.0])  # 0.2 m / 10 s
    far = pin.SE3(np.eye(3), np.array([5.0, 0.0, 0.0]))
    _, twist = follower.step(far, follow=True)
    assert np.linalg.norm(twist[:3]) == pytest.approx(0.05)  # rate-limited
    held, twist = follower.step(far, follow=False)
    assert not twist.any()
    assert follower.reference.translation == pytest.approx(held.translation)


# fingertip corners of the tool (urdf: 0.3 m ahead of the tool origin, 0.15 m to each side)
CORNERS = np.array([[0.3, y, z] for y in (-0.15, 0.15) for z in (-0.15, 0.15)])


def _tips(tool: pin.SE3) -> np.ndarray:
    return np.array([tool.act(c) for c in CORNERS])


def test_face_gap_sees_a_face_that_recedes_and_not_one_that_slides():
    gap = FaceGap(0.005, filter_time=0.005)  # unfiltered
    tool = pin.SE3(np.eye(3), np.array([2.7, 0.0, 0.0]))  # approach axis +x, tips at x = 3
    target = pin.SE3(np.eye(3), np.array([3.0, -0.5, -0.5]))  # its -x face at x = 3
    assert gap.update(target, _tips(tool)) == 0.0  # untouched
    gap.touch(target, tool, _tips(tool))
    slid = pin.SE3(np.eye(3), np.array([3.0, -0.4, -0.6]))
    assert gap.update(slid, _tips(tool)) == pytest.approx(0.0)
    receded = pin.SE3(np.eye(3), np.array([3.004, -0.5, -0.5]))
    assert gap.update(receded, _tips(tool)) == pytest.approx(0.004)
    # the face turned about the target's z axis through its origin: the lowest fingertip
    # (y = 0.15, 0.65 m from that axis along the face) is now inside the turned plane
    turned = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.1])), target.translation)
    assert gap.update(turned, _tips(tool)) == pytest.approx(-0.65 * np.sin(0.1), abs=1e-9)


def test_face_gap_reads_no_gap_when_a_tilted_touch_turns_flat():
    """The first contact made on one fingertip, the tool tilted 2 degrees; the tool then
    turns flat onto the face about that fingertip: the gap stays 0 (the tool origin's height
    changes by about 0.15 sin 2 deg = 5 mm, which a gap of the tool origin would read)."""
    gap = FaceGap(0.005, filter_time=0.005)
    target = pin.SE3(np.eye(3), np.array([3.0, -0.5, -0.5]))  # its -x face at x = 3
    flat = pin.SE3(np.eye(3), np.array([2.7, 0.0, 0.0]))
    tilt = pin.SE3(pin.exp3(np.array([0.0, 0.0, np.radians(2.0)])), np.zeros(3))
    pivot = flat.act(CORNERS[0])  # the fingertip that touches first stays where it is
    tilted = pin.SE3(tilt.rotation @ flat.rotation,
                     pivot - tilt.rotation @ flat.rotation @ CORNERS[0])
    gap.touch(target, tilted, _tips(tilted))
    assert gap.update(target, _tips(flat)) == pytest.approx(0.0, abs=1e-12)
    assert abs(target.actInv(flat.translation)[0] - target.actInv(tilted.translation)[0]) > 4e-3


def test_face_gap_takes_the_face_level_from_the_mean_of_its_settling_samples():
    """A touch read through one noisy pose, or while the impact still compresses the
    contact, would carry its error for the whole run: the level is the mean over the
    settling window after the delay (the touch's own reading, 5 cm off here, is not kept),
    and the gap reads 0 until the window has passed."""
    rng = np.random.default_rng(3)
    gap = FaceGap(0.005, filter_time=0.005, settle=1.0, delay=0.5)  # 200 averaged after 100
    tool = pin.SE3(np.eye(3), np.array([2.7, 0.0, 0.0]))
    truth = np.array([3.0, -0.5, -0.5])

    def measured():
        return pin.SE3(np.eye(3), truth + rng.normal(0.0, 2e-3, 3))  # 2 mm per sample

    gap.touch(pin.SE3(np.eye(3), truth - [0.05, 0.0, 0.0]), tool, _tips(tool))  # compressed
    readings = [gap.update(measured(), _tips(tool)) for _ in range(300)]
    assert not any(readings)  # settling: no gap yet
    exact = pin.SE3(np.eye(3), truth)
    assert abs(gap.update(exact, _tips(tool))) < 3 * 2e-3 / np.sqrt(200)


def test_face_gap_from_poses_at_their_own_stamps_counts_time_not_updates():
    """Poses alone come at 5 Hz: each is taken once, at its stamp; the delay and the level's
    mean are in seconds from the touch, and the low-pass gain is the time since the last
    pose over the filter time."""
    gap = FaceGap(0.005, filter_time=0.5, settle=1.0, delay=2.0)
    tool = pin.SE3(np.eye(3), np.array([2.7, 0.0, 0.0]))
    target = pin.SE3(np.eye(3), np.array([3.0, -0.5, -0.5]))
    gap.touch(target, tool, _tips(tool), stamp=0.5)
    high = pin.SE3(np.eye(3), np.array([3.01, -0.5, -0.5]))  # the face 1 cm on
    assert gap.update_sample(high, _tips(tool), 2.3) == 0.0  # within the delay: not kept
    for k, stamp in enumerate(np.arange(2.5, 3.5, 0.2)):  # the level: alternately 0, +2 mm
        face = pin.SE3(np.eye(3), target.translation + [2e-3 * (k % 2), 0.0, 0.0])
        assert gap.update_sample(face, _tips(tool), stamp) == 0.0
    # the level is their mean, 0.8 mm (two of five at 2 mm); one pose 0.2 s later with the
    # face 4.8 mm on moves the gap 0.2 / 0.5 of the way to 4 mm
    receded = pin.SE3(np.eye(3), target.translation + [4.8e-3, 0.0, 0.0])
    assert gap.update_sample(receded, _tips(tool), 3.5) == pytest.approx(0.4 * 4e-3)


@pytest.mark.slow
def test_the_gap_from_poses_alone_reads_the_true_distance_after_the_impact(monkeypatch):
    """Poses alone (5 Hz, 100 ms late), no noise: the twist fitted to them lags the motion
    the impact changes, and a pose brought forward along it was 4 mm off along the face
    normal when the face's level was taken, a 7.7 mm gap read for the rest of the run that
    the gap loop answered by pushing the target away. Each pose compared with the
    fingertips at its own stamp reads the gap within a millimetre of the truth (the
    contact's compression when the level was taken, 0.4 mm, included)."""
    scenario = with_overrides(load_scenario(scenario_path('target_b')), noise='none',
                              sensors='pose_only', duration=8.0)
    gaps = []
    original = ContactController.update

    def update(controller, m, *sample):
        command = original(controller, m, *sample)
        gaps.append((m.stamp, controller.gap.gap))
        return command

    monkeypatch.setattr(ContactController, 'update', update)
    result = run_closed_loop(scenario, load_robot_model(), progress=False)
    t, distance = result.history['t'], result.history['distance']
    late = [(stamp, gap) for stamp, gap in gaps if stamp > 5.0]
    assert len(late) > 400
    for stamp, gap in late:
        true = distance[min(np.searchsorted(t, stamp), len(t) - 1)]
        assert abs(gap - true) < 1e-3, (stamp, gap, true)


def test_generated_targets_are_seeded_valid_and_within_the_envelope():
    first, again = generate_scenarios(12, 7), generate_scenarios(12, 7)
    assert [s.target.mass for s in first] == [s.target.mass for s in again]
    assert [s.target.mass for s in generate_scenarios(12, 8)] != [s.target.mass
                                                                   for s in first]
    for s in first:
        t = s.target
        assert MASS[0] <= t.mass <= MASS[1]
        assert np.all((EDGE[0] <= t.size) & (t.size <= EDGE[1]))
        assert np.linalg.norm(t.com - t.size / 2) <= COM_OFFSET + 1e-9
        assert np.linalg.norm(t.angular_velocity) <= SPIN + 1e-9
        assert np.linalg.norm(t.linear_velocity) <= DRIFT + 1e-9
        assert t.linear_velocity[0] < 0  # toward the robot


@pytest.fixture(scope='module')
def identified_run():
    """8 s of target A whose controller releases once the mass, CoM and inertia are known to
    the (loose) accuracy asked for."""
    scenario = load_scenario(scenario_path('target_a'))
    accuracy = AccuracySpec(mass=0.05, com=0.05, inertia=0.5)
    scenario = replace(scenario, duration=8.0,
                       estimator=replace(scenario.estimator, accuracy=accuracy),
                       controller=replace(scenario.controller, release_when_identified=True))
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    return scenario, estimator, run_closed_loop(scenario, robot, estimator=estimator,
                                                progress=False)


def test_controller_releases_when_identified_and_the_run_ends_well(identified_run):
    scenario, estimator, result = identified_run
    assert result.ending['ending'] == 'released'
    assert result.ending['reason'].startswith('identified (estimate of t = ')
    ctrl = result.controller
    identified, released = ctrl['identified_at'], ctrl['release_time']
    assert identified is not None and released == pytest.approx(identified + 0.005)
    assert result.timing['sim_s'] == pytest.approx(released + 2.0)  # backed off 2 s
    assert result.timing['sim_s'] < scenario.duration
    # the release made the separation it is for; it is not counted as a lost contact
    assert result.contact['impacts'] == 1
    assert result.contact['separations_after_settle'] == 0
    assert not result.contact['in_contact_at_end']
    assert result.history['distance'][-1] > 0.01
    # the estimate it ends with has the accuracy asked for
    progress = identification(estimator.solve(), scenario.estimator.accuracy)
    assert progress['reached']


def test_identification_asks_every_group_to_reach_its_accuracy(identified_run):
    _, estimator, _ = identified_run
    estimate = estimator.solve()
    three = identification(estimate, None)['three_sigma']
    assert not identification(estimate, None)['reached']  # nothing asked for
    assert identification(None, AccuracySpec(1, 1, 1)) == {'stamp': None, 'reached': False,
                                                            'three_sigma': None}
    loose = AccuracySpec(2 * three['mass'], 2 * three['com'], 2 * three['inertia'])
    assert identification(estimate, loose)['reached']
    for group in ('mass', 'com', 'inertia'):
        tight = replace(loose, **{group: 0.5 * three[group]})
        assert not identification(estimate, tight)['reached']


def test_sweep_starts_and_ends_at_the_touched_point_smoothly():
    from space_id_common.scenario import ManoeuvreSpec
    from space_id_control.manoeuvre import Sweep

    sweep = Sweep(ManoeuvreSpec(amplitude=0.2, period=20.0, start=1.0, cycles=2.0, ramp=3.0))
    for t in (0.5, 1.0, 41.0, 45.0):
        offset, rate = sweep.reference(t)
        assert np.allclose(offset, 0.0, atol=1e-12) and np.allclose(rate, 0.0, atol=1e-12)
    assert not sweep.active(0.5) and sweep.active(1.0) and not sweep.active(41.5)
    times = np.arange(1.0, 41.0, 0.005)
    offsets = np.array([sweep.reference(t)[0] for t in times])
    rates = np.array([sweep.reference(t)[1] for t in times])
    assert np.abs(offsets).max(axis=0) == pytest.approx([0.2, 0.1], rel=0.02)
    # the rate is the offset's derivative (what the controller feeds forward)
    np.testing.assert_allclose(np.gradient(offsets, times, axis=0)[1:-1], rates[1:-1],
                               atol=2e-4)


def test_the_sweep_moves_the_tip_over_the_face_and_keeps_contact(monkeypatch):
    from space_id_common.scenario import ManoeuvreSpec

    scenario = load_scenario(scenario_path('target_a'))
    spec = ManoeuvreSpec(amplitude=0.15, period=10.0, start=1.0, cycles=1.0, ramp=2.0)
    scenario = replace(scenario, duration=12.0,
                       controller=replace(scenario.controller, manoeuvre=spec))
    offsets = []
    update = ContactController.update

    def spy(self, m, *sample):
        command = update(self, m, *sample)
        offsets.append(self.gap.offset(m.target_pose, self.data.oMf[self.robot.tool_frame]))
        return command

    monkeypatch.setattr(ContactController, 'update', spy)
    result = run_closed_loop(scenario, progress=False)
    reach = np.abs(np.array(offsets)).max(axis=0)
    assert reach[0] > 0.1 and reach[1] > 0.04  # it went where the figure-eight goes
    assert result.contact['impacts'] == 1
    assert result.contact['separations_after_settle'] == 0
