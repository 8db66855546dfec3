"""The damping contact controller: phases, admittance, inverse kinematics, computed torque.

Only kinematic feedback is used (joint and base measurements, and the target's pose and
twist from relative navigation): no force sensor. Until the first contact is seen the robot
holds its start pose; from then on the tip follows the mass-damper of the paper (Sec. 3.2),
with the contact-keeping additions of docs/control.md; the base reference follows the pair
slowly, and holding the base to it is what produces the base control wrench. The workspace
margins or the estimator's progress end the contact with a release (workspace.py).
"""

import bisect
from collections import deque
from dataclasses import dataclass, field
from operator import itemgetter

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Command, Measurement
from space_id_common.robot import RobotModel
from space_id_common.scenario import ManoeuvreSpec, Scenario
from space_id_common.timebase import to_ns, to_seconds
from space_id_control.admittance import AdmittanceLaw
from space_id_control.computed_torque import computed_torque
from space_id_control.gap import FaceGap
from space_id_control.inputs import ControllerInputs
from space_id_control.kinematics import (
    ArmLimitError,
    as_slice,
    check_arm,
    damped_pseudo_inverse,
    norm3,
)
from space_id_control.manoeuvre import Sweep
from space_id_control.workspace import (
    BaseFollower,
    FollowConfig,
    ReleaseLimits,
    WorkspaceMonitor,
)

# release: preload off, the tip backs away from the face; released: the run is over
PHASES = ('approach', 'contact', 'maintain', 'release', 'released')
TIP_TRACK = 2.0  # s of fingertip positions kept, for a navigation pose's own instant


@dataclass(frozen=True)
class ControllerConfig:
    """Gains, limits and phase thresholds. Gains are the design's; `preload`, the following
    and the alignment are this project's additions (docs/control.md, "Departures")."""

    damping: float = 100.0  # D_e, N s/m and N m s/rad
    stiffness: float = 0.0  # K_e; > 0 only for the conventional-impedance comparison
    kp: float = 100.0  # computed-torque position gain, 1/s^2
    kd: float = 20.0  # computed-torque velocity gain, 1/s
    preload: float = 3.0  # N along the approach axis once in contact (0: the paper's law)
    follow_tangential: bool = True  # damp tangential tip velocity relative to the target face
    follow_phases: tuple[str, ...] = ('contact', 'maintain')  # phases in which the tip follows
    follow_gain: float = 1.0  # fraction of the face's sliding speed the tip follows
    follow_filter: float = 1.5  # s, low-pass time constant of the tangential reference
    gap_gain: float = 1.0  # 1/s: a measured gap to the touched face closes at this rate
    gap_deadband: float = 0.5e-3  # m of measured gap left alone (navigation noise)
    gap_filter: float = 0.5  # s, low-pass of the measured gap
    # the face's level: averaged over gap_settle s from gap_delay s after the touch (one
    # navigation sample is 2-3 mm off under `nominal`; the impact's compression relaxes
    # meanwhile; the preload holds the contact)
    gap_delay: float = 2.0
    gap_settle: float = 1.0
    # N of the preload kept on a face the tip chases, with poses alone: a margin of
    # 5 mm/s on D_e, three times the noise of the speed fitted to the poses
    pose_chase_force: float = 0.5
    align_phases: tuple[str, ...] = ('approach', 'contact', 'maintain')
    align_rate: float = 0.3  # 1/s, turn of the approach axis toward the facing face normal
    soft_hold: bool = True  # hold the start pose with the admittance itself (yields at once)
    joint_torque_limit: tuple[float, ...] | None = None  # N m per joint; None: the URDF's
    base_force_limit: float = 400.0  # N, norm
    base_torque_limit: float = 1000.0  # N m, norm
    contact_speed: float = 0.01  # m/s tip speed while holding that marks the first contact
    impact_speed: float = 0.01  # m/s unexpected tip velocity change that marks an impact
    maintain_after: float = 1.0  # s without impacts before the phase is `maintain`
    joint_margin: float = 0.05  # rad before a joint limit that ends the run
    min_singular: float = 0.05  # smallest tool-Jacobian singular value that ends the run
    follow_base: bool = True  # the base reference follows the pair (workspace.py)
    follow: FollowConfig = FollowConfig()
    release: ReleaseLimits = ReleaseLimits()  # margins that make the controller release
    release_when_identified: bool = False  # release once the estimator reports its accuracy
    backoff_speed: float = 0.03  # m/s of the tip away from the face while releasing
    release_time: float = 2.0  # s of backing off before the run is over
    manoeuvre: ManoeuvreSpec | None = None  # the identification manoeuvre (manoeuvre.py)
    manoeuvre_gain: float = 1.0  # 1/s, of the tip's face-offset tracking


def controller_config(scenario: Scenario) -> ControllerConfig:
    """The scenario's controller section as the controller core's configuration."""
    c = scenario.controller
    return ControllerConfig(damping=c.damping, stiffness=c.stiffness, kp=c.kp, kd=c.kd,
                            preload=c.preload, follow_base=c.follow_base,
                            release=ReleaseLimits(c.release_manipulability,
                                                  ReleaseLimits.singular,
                                                  c.release_joint_margin, c.release_travel),
                            release_when_identified=c.release_when_identified,
                            backoff_speed=c.backoff_speed, manoeuvre=c.manoeuvre)


@dataclass
class ControllerStatus:
    """What the controller reports with each command (diagnostics)."""

    phase: str = 'approach'
    first_contact_time: float | None = None
    last_impact_time: float | None = None
    impacts_seen: int = 0
    saturations: int = 0
    saturated: bool = False
    smallest_singular: float = np.inf
    tip_speed: float = 0.0
    stamp: float = 0.0
    saturated_channels: list[str] = field(default_factory=list)
    release_reason: str | None = None  # why the controller released (None: it has not)
    release_time: float | None = None  # stamp the release began
    identified_at: float | None = None  # stamp of the estimate that reached the accuracy
    ending: str | None = None  # 'released' once done (a stop is ArmLimitError, raised)


class ContactController:
    """Maps each measurement to arm torques and a base wrench for the next period."""

    def __init__(self, robot: RobotModel, config: ControllerConfig, period: float) -> None:
        self.robot = robot
        self.config = config
        self.period = float(period)
        self.model = robot.model
        self.data = self.model.createData()
        self._drift_data = self.model.createData()
        tool_in_joint = self.model.frames[robot.tool_frame].placement
        mass = robot.last_body_inertia().se3Action(tool_in_joint.inverse()).matrix()
        # K_e: `stiffness` N/m on translation, and the same natural frequency in every
        # direction (K_e = k M_e / m_e): a scalar k on the 0.3 kg m^2 roll inertia would ring at
        # 450 rad/s, far beyond what a 5 ms computed-torque loop can track.
        stiffness = config.stiffness / mass[0, 0] * mass
        self.admittance = AdmittanceLaw(mass, config.damping * np.eye(6), stiffness,
                                        self.period)
        self._preload = np.zeros(6)
        self._preload[0] = config.preload  # the tool's x axis is the approach axis
        self._reference = np.zeros(6)
        self._filtered = np.zeros(6)  # low-passed reference before the chase is rectified
        limits = config.joint_torque_limit
        self.torque_limit = (self.model.effortLimit[robot.arm_v_index] if limits is None
                             else np.asarray(limits, float))
        # the arm's entries of q and v, indexed every step
        self._arm_q, self._arm_v = as_slice(robot.arm_q_index), as_slice(robot.arm_v_index)
        self.lower = self.model.lowerPositionLimit[robot.arm_q_index]
        self.upper = self.model.upperPositionLimit[robot.arm_q_index]
        self.status = ControllerStatus()
        self._hold: np.ndarray | None = None
        self._anchor: pin.SE3 | None = None
        self._predicted_twist = np.zeros(6)
        self._zero_v = np.zeros(self.model.nv)
        self.follower = BaseFollower(config.follow, self.period)
        self.gap = FaceGap(self.period, config.gap_filter, config.gap_settle,
                           config.gap_delay)
        self._tips = np.zeros((0, 3))  # fingertip positions, world, at the latest update
        # (stamp ns, fingertips) of the recent updates: the gap from poses alone compares
        # each pose with the fingertips at its own stamp (gap.py)
        self._tip_track: deque[tuple[int, np.ndarray]] = deque(
            maxlen=max(2, round(TIP_TRACK / self.period)))
        self._pose_sample: tuple[int, pin.SE3] | None = None  # this update's (pose only)
        self._gap_sample_ns = -1  # the stamp of the last pose the gap took
        frames = self.model.frames
        tip_joints = {frames[f].parentJoint for f in robot.fingertip_frames}
        if tip_joints != {frames[robot.tool_frame].parentJoint}:
            raise ValueError("the fingertip frames must be on the tool's body")
        # the fingertips in tool coordinates (one body): the tips from the tool pose each step
        self._tips_in_tool = np.array([(tool_in_joint.actInv(frames[f].placement)).translation
                                       for f in robot.fingertip_frames])
        self.manoeuvre = Sweep(config.manoeuvre) if config.manoeuvre else None
        # the shoulder, elbow and wrist of the arm (joints 2, 3, 4): its reach
        self._reach_joints = [self.model.getJointId(n) for n in robot.joint_names[1:4]]
        zero = robot.start_configuration(np.zeros(len(robot.joint_names)))
        pin.forwardKinematics(self.model, self.data, zero)
        shoulder, elbow, wrist = (self.data.oMi[j].translation for j in self._reach_joints)
        links = (float(np.linalg.norm(elbow - shoulder)), float(np.linalg.norm(wrist - elbow)))
        self.workspace = WorkspaceMonitor(self.lower, self.upper, robot.joint_names,
                                          config.release, links, elbow=2)

    def report_identification(self, stamp: float, reached: bool) -> None:
        """The estimator's progress (through the composition layer or the graph): whether the
        estimate of `stamp` has reached the accuracy asked for."""
        if reached and self.status.identified_at is None:
            self.status.identified_at = float(stamp)

    def _release_reason(self) -> str | None:
        if self.status.phase not in ('contact', 'maintain'):
            return None
        if self.config.release_when_identified and self.status.identified_at is not None:
            return f'identified (estimate of t = {self.status.identified_at:.3f} s)'
        return self.workspace.low()

    # ---------------------------------------------------------------- helpers
    def _update_phase(self, twist: np.ndarray, stamp: float) -> None:
        status, cfg = self.status, self.config
        if status.phase in ('release', 'released'):
            if stamp - status.release_time >= cfg.release_time:
                status.phase, status.ending = 'released', 'released'
            return
        reason = self._release_reason()
        if reason is not None:
            status.phase, status.release_reason, status.release_time = 'release', reason, stamp
            return
        if status.phase == 'approach':
            if norm3(twist[:3]) > cfg.contact_speed:
                status.phase = 'contact'
                status.first_contact_time = stamp
                status.last_impact_time = stamp
                status.impacts_seen = 1
            return
        if norm3(twist[:3] - self._predicted_twist[:3]) > cfg.impact_speed:
            if status.phase == 'maintain' or stamp - status.last_impact_time > 2 * self.period:
                status.impacts_seen += 1
            status.last_impact_time = stamp
            status.phase = 'contact'
        elif stamp - status.last_impact_time >= cfg.maintain_after:
            status.phase = 'maintain'

    def _saturate(self, tau: np.ndarray) -> np.ndarray:
        cfg, status = self.config, self.status
        channels = []
        arm = tau[6:]
        over = np.abs(arm) > self.torque_limit
        if over.any():
            channels += [self.robot.joint_names[i] for i in np.flatnonzero(over)]
            tau[6:] = np.clip(arm, -self.torque_limit, self.torque_limit)
        for name, part, limit in (('base_force', slice(0, 3), cfg.base_force_limit),
                                  ('base_torque', slice(3, 6), cfg.base_torque_limit)):
            norm = norm3(tau[part])
            if norm > limit:
                channels.append(name)
                tau[part] *= limit / norm
        status.saturated = bool(channels)
        status.saturated_channels = channels
        status.saturations += int(bool(channels))
        return tau

    def _tangential_reference(self, m: Measurement, tool: pin.SE3) -> np.ndarray:
        """Reference twist of the tip (tool frame) from relative navigation: the target's
        material point at the tool origin, without the approach-axis translation and spin,
        plus a slow turn that aligns the approach axis with the facing face's normal. The tip
        damps against this sideways and in tilt, so it follows a face that slides and tilts
        under it; along the approach axis the paper's absolute damping is kept (that is what
        takes momentum out of the target); the spin about it is left to friction."""
        cfg = self.config
        phase = self.status.phase
        if not cfg.follow_tangential:
            return self._reference
        target = m.target_pose
        at_tool = tool.actInv(target.act(pin.Motion(m.target_twist))).vector
        if phase == 'approach':
            # before contact: turn with the face so that all four fingertips meet it together
            at_tool[:3] = 0.0
        else:
            # sideways: follow `follow_gain` of the face's sliding (below 1 the tip brakes the
            # rest through friction); tilt: absolute damping (takes the tumble out), plus
            # the alignment below
            at_tool[:3] *= cfg.follow_gain if phase in cfg.follow_phases else 0.0
            at_tool[3:] = 0.0
        if self.manoeuvre is not None and phase in ('contact', 'maintain'):
            # the manoeuvre: the tip slides over the face, relative to the face's motion
            since = m.stamp - self.status.first_contact_time
            if self.manoeuvre.active(since):
                offset, rate = self.manoeuvre.reference(since)
                along = rate + cfg.manoeuvre_gain * (offset - self.gap.offset(target, tool))
                at_tool[:3] += tool.rotation.T @ target.rotation @ self.gap.axes @ along
        # outward normals of the box faces, in tool axes; the facing one points back at us
        normals = tool.rotation.T @ target.rotation
        along = normals[0].tolist()  # each face's normal on the approach axis, + then -
        face = min(range(6), key=(along + [-x for x in along]).__getitem__)
        # the direction the approach axis wants
        facing = -normals[:, face] if face < 3 else normals[:, face - 3]
        if phase in cfg.align_phases:
            # x_tool cross facing = (0, -facing_z, facing_y), written out (np.cross costs
            # ~40 us on 3-vectors; its x part is zeroed below)
            at_tool[4] += cfg.align_rate * -facing[2]
            at_tool[5] += cfg.align_rate * facing[1]
        # along the approach axis: absolute damping, except that a face receding faster than
        # the preload's terminal speed f0/D_e is chased (else a drifting, tumbling target
        # escapes), and a gap opened by a face that recedes or tilts away is closed at
        # gap_gain; the spin about the axis is left to friction (rectified after the
        # low-pass: rectifying the noisy measurement would turn its noise into a steady
        # outward chase). Releasing: the tip backs away from the face instead.
        releasing = phase in ('release', 'released')
        gap = self._measure_gap(target)
        closing = 0.0 if releasing else cfg.gap_gain * max(0.0, gap - cfg.gap_deadband)
        # chasing, the contact force is D_e times the error of the face's speed: with poses
        # alone that speed is fitted (lag and noise), and part of the preload is kept
        kept = cfg.pose_chase_force if self._pose_sample is not None and not releasing \
            else 0.0
        receding = at_tool[0] - (cfg.preload - kept) / cfg.damping
        at_tool[0] = receding if phase in cfg.follow_phases or releasing else 0.0
        at_tool[3] = 0.0
        gain = min(1.0, self.period / cfg.follow_filter)
        self._filtered += gain * (at_tool - self._filtered)
        self._reference = self._filtered.copy()
        if releasing:  # back away from the face (with no preload, the face's own speed)
            self._reference[0] = (self._filtered[0] + cfg.preload / cfg.damping
                                  - cfg.backoff_speed)
        else:  # the gap is filtered already: its closing speed is added after the low-pass
            self._reference[0] = max(0.0, self._filtered[0]) + closing
        return self._reference

    def _tips_at(self, stamp_ns: int) -> np.ndarray | None:
        """The fingertips at `stamp_ns`, interpolated between the updates around it; None
        outside the track (before the first contact, or older than TIP_TRACK)."""
        track = self._tip_track
        if not track or not track[0][0] <= stamp_ns <= track[-1][0]:
            return None
        later = bisect.bisect_left(track, stamp_ns, key=itemgetter(0))  # first at or after
        if later == 0:
            return track[0][1]
        (ns0, tips0), (ns1, tips1) = track[later - 1], track[later]
        return tips0 + (stamp_ns - ns0) / (ns1 - ns0) * (tips1 - tips0)

    def _measure_gap(self, target: pin.SE3) -> float:
        """The gap: with odometry from the pose brought forward to this step; with poses
        alone from each new pose and the fingertips at its stamp (gap.py)."""
        sample = self._pose_sample
        if sample is None:
            return self.gap.update(target, self._tips)
        stamp_ns, pose = sample
        tips = None if stamp_ns <= self._gap_sample_ns else self._tips_at(stamp_ns)
        if tips is None:  # no new pose, or one from before the touch
            return self.gap.gap
        self._gap_sample_ns = stamp_ns
        return self.gap.update_sample(pose, tips, to_seconds(stamp_ns))

    # ------------------------------------------------------------------ update
    def command_at(self, inputs: ControllerInputs, step: int, stamp_ns: int) -> Command:
        """Command for control step `step` (stamped `stamp_ns`) from the latest of every
        sensor; before the robot's own sensors have spoken, nothing to act on: no torque
        and no thrust (the robot starts at rest)."""
        m = inputs.measurement(step, stamp_ns)
        if m is None:
            return Command(step, to_seconds(stamp_ns), np.zeros(len(self.robot.arm_v_index)),
                           np.zeros(6))
        return self.update(m, inputs.pose_sample())

    def update(self, m: Measurement, pose_sample: tuple[int, pin.SE3] | None = None) -> Command:
        """Command for the period that starts at the measurement's stamp; `pose_sample`
        (stamp ns, placement): the latest target pose as measured, where the navigation
        has poses alone (ControllerInputs.pose_sample)."""
        model, data, cfg, robot = self.model, self.data, self.config, self.robot
        q, v = m.robot_q, m.robot_v
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        tool = data.oMf[robot.tool_frame].copy()
        twist = pin.getFrameVelocity(model, data, robot.tool_frame, pin.LOCAL).vector
        jacobian = pin.computeFrameJacobian(model, data, q, robot.tool_frame, pin.LOCAL)
        arm_jacobian = jacobian[:, self._arm_v]
        inverse, singular = damped_pseudo_inverse(arm_jacobian)
        smallest = float(singular[-1])
        self.status.smallest_singular = smallest
        self.status.tip_speed = norm3(twist[:3])
        self.status.stamp = m.stamp
        check_arm(m.joint_position, self.lower, self.upper, cfg.joint_margin, smallest,
                  cfg.min_singular, robot.joint_names, m.stamp)
        if self._hold is None:
            self._hold = q.copy()
            self._anchor = tool
            self.follower.start(pin.XYZQUATToSE3(q[:7]), tool)
        reach = data.oMi[self._reach_joints[2]].translation - \
            data.oMi[self._reach_joints[0]].translation  # shoulder to wrist
        self.workspace.update(singular, m.joint_position, norm3(reach))
        self._update_phase(twist, m.stamp)
        phase = self.status.phase
        seen = m.target_position is not None  # the target, once navigation has spoken
        self._pose_sample = pose_sample
        if phase != 'approach':  # the gap's input, from the first contact on
            self._tips = self._tips_in_tool @ tool.rotation.T + tool.translation
            if pose_sample is not None:  # kept only where the gap reads poses (gap.py)
                self._tip_track.append((to_ns(m.stamp), self._tips))
        if phase == 'contact' and not self.gap.touched and seen:
            self.gap.touch(m.target_pose, tool, self._tips, m.stamp)

        q_des = self._hold.copy()
        v_des = np.zeros(model.nv)
        a_des = np.zeros(model.nv)
        # the base reference: follows the pair in contact, held on release
        reference, base_twist = self.follower.step(
            tool, cfg.follow_base and phase in ('contact', 'maintain'))
        q_des[:7] = pin.SE3ToXYZQUAT(reference)
        v_des[:6] = base_twist
        if phase != 'approach' or cfg.soft_hold:
            # before the first navigation sample: the start pose held, nothing followed
            wrench = cfg.damping * self._tangential_reference(m, tool) if seen else \
                np.zeros(6)
            if phase in ('contact', 'maintain'):
                wrench = wrench + self._preload
            tip = self.admittance.step(tool, twist, self._anchor, wrench)
            # the arm moves the tip as asked, less what the moving base reference carries
            carried = jacobian[:, :6] @ base_twist
            step = pin.log6(tool.actInv(tip.pose)).vector - carried * self.period
            q_des[self._arm_q] = m.joint_position + inverse @ step
            v_des[self._arm_v] = inverse @ (tip.twist - carried)
            pin.forwardKinematics(model, self._drift_data, q, v_des, self._zero_v)
            drift = pin.getFrameAcceleration(model, self._drift_data, robot.tool_frame,
                                             pin.LOCAL).vector
            a_des[self._arm_v] = inverse @ (tip.acceleration - drift)
            self._predicted_twist = tip.twist
        else:
            self._predicted_twist = np.zeros(6)
        tau = computed_torque(model, data, q, v, q_des, v_des, a_des, cfg.kp, cfg.kd)
        tau = self._saturate(tau)
        return Command(m.step, m.stamp, tau[self._arm_v].copy(), tau[:6].copy())


__all__ = ['ArmLimitError', 'ContactController', 'ControllerConfig', 'ControllerStatus',
           'PHASES', 'controller_config']
