"""The controller's view of the sensor streams: the latest message of each sensor, brought
forward to the control step it acts at (no ROS).

Each stream comes at its own rate and latency (docs/design.md, "Time"). The
controller runs at its own period on the latest of each, predicted over its age: the joints
by their rates, the base and the target by their body twists (a constant-twist screw; the
target is in free flight or pushed softly, so over a navigation latency of 0.1 s the error
is well under a millimetre). A message as fresh as the step is used as it is. A pose-only
navigation (target/pose) has no twist: a twist and a pose are fitted to the latest poses
(pose_twist.py) and used as the odometry's would be. Before the first navigation sample
(with poses alone, before the second: one pose tells no motion) the target fields are None:
the controller holds the arm (with nothing to hold it, the actuation noise alone would set
the tip moving, and that motion would read as the first contact).
"""

import bisect

import numpy as np
import pinocchio as pin

from space_id_common.measurements import FIELDS, Measurement, Reading
from space_id_common.schedule import SensorSchedule
from space_id_common.timebase import to_seconds
from space_id_control.pose_twist import PoseTwistFilter

NEEDED = ('joint_states', 'base_odom')  # the law needs these; the target and the wrench not


def _screw(position: np.ndarray, orientation: np.ndarray, twist: np.ndarray,
           age: float) -> tuple[np.ndarray, np.ndarray]:
    """A pose moved on for `age` s with its body twist held."""
    pose = pin.XYZQUATToSE3(np.concatenate([position, orientation]))
    moved = pin.SE3ToXYZQUAT(pose * pin.exp6(pin.Motion(twist * age)))
    return moved[:3], moved[3:]


class ControllerInputs:
    """The latest reading of each sensor; `measurement` gives the controller's input. The
    target's motion comes from target_odom where it comes, else from the target_pose
    readings through `poses` (a twist fitted to them)."""

    def __init__(self, poses: PoseTwistFilter | None = None) -> None:
        self.latest: dict[str, Reading] = {}
        self.poses = poses or PoseTwistFilter()

    def refusal(self, reading: Reading) -> str | None:
        """Why `reading` would be refused (not after the last of its sensor), or None."""
        last = self.latest.get(reading.sensor)
        if last is not None and reading.stamp_ns <= last.stamp_ns:
            return 'duplicate' if reading.stamp_ns == last.stamp_ns else 'out_of_order'
        return None

    def add(self, reading: Reading) -> str | None:
        """Keep `reading` as its sensor's latest; returns the reason it was refused, or None
        (a refused one changes nothing)."""
        reason = self.refusal(reading)
        if reason is None:
            self.latest[reading.sensor] = reading
            if reading.sensor == 'target_pose':
                self.poses.add(reading.stamp_ns, reading.target_position,
                               reading.target_orientation)
        return reason

    def _target(self) -> tuple | None:
        """(stamp ns, position, orientation, twist, pose sigma, twist sigma) of the target:
        the latest odometry's, else (pose only) the pose and twist fitted to the latest
        poses at the latest one's stamp, with no twist sigma; None before there is one."""
        odometry = self.latest.get('target_odom')
        if odometry is not None:
            return (odometry.stamp_ns, odometry.target_position, odometry.target_orientation,
                    odometry.target_twist, odometry.target_pose_sigma,
                    odometry.target_twist_sigma)
        pose, fit = self.latest.get('target_pose'), self.poses
        if pose is None or fit.twist is None:
            return None
        return (pose.stamp_ns, fit.position, fit.orientation, fit.twist,
                pose.target_pose_sigma, None)

    def pose_sample(self) -> tuple[int, pin.SE3] | None:
        """The latest target pose as measured (stamp ns, placement) where the target's
        motion comes from poses alone; None with odometry (its pose is brought forward
        along a measured twist) and before the twist is fitted."""
        pose = self.latest.get('target_pose')
        if 'target_odom' in self.latest or pose is None or self.poses.twist is None:
            return None
        return self.poses.latest

    def measurement(self, step: int, stamp_ns: int) -> Measurement | None:
        """Every sensor's latest, predicted to `stamp_ns`; None before the robot's own
        sensors have spoken once, the target fields None before the first navigation
        sample."""
        if any(name not in self.latest for name in NEEDED):
            return None
        joints, base = (self.latest[name] for name in NEEDED)
        position = joints.joint_position
        age = to_seconds(stamp_ns - joints.stamp_ns)
        if age > 0:
            position = position + age * joints.joint_velocity
        base_position, base_orientation = base.base_position, base.base_orientation
        age = to_seconds(stamp_ns - base.stamp_ns)
        if age > 0:
            base_position, base_orientation = _screw(base_position, base_orientation,
                                                     base.base_twist, age)
        fields = dict.fromkeys(FIELDS['target_odom'])
        target = self._target()
        if target is not None:
            measured_ns, position_t, orientation_t, twist, pose_sigma, twist_sigma = target
            age = to_seconds(stamp_ns - measured_ns)
            if age > 0:
                position_t, orientation_t = _screw(position_t, orientation_t, twist, age)
            fields.update(target_position=position_t, target_orientation=orientation_t,
                          target_twist=twist, target_pose_sigma=pose_sigma,
                          target_twist_sigma=twist_sigma)
        wrench = self.latest.get('base_wrench')
        return Measurement(
            step=step, stamp=to_seconds(stamp_ns), joint_position=position,
            joint_velocity=joints.joint_velocity, joint_effort=joints.joint_effort,
            base_position=base_position, base_orientation=base_orientation,
            base_twist=base.base_twist,
            base_wrench=wrench.base_wrench if wrench is not None else np.zeros(6), **fields)


class IdentificationReports:
    """The estimator's reports (stamp, reached), each handed to the controller at the step
    the in-process loop hands it over: the first after the one at which it can exist
    (`SensorSchedule.report_ns`). On the graph a report can come while the controller has
    yet to answer that step (the estimator ahead of it); applied at once, it would release
    a step earlier than in-process."""

    def __init__(self, schedule: SensorSchedule) -> None:
        self.schedule = schedule
        self._pending: list[tuple[int, bool]] = []  # in stamp order

    def add(self, stamp_ns: int, reached: bool) -> None:
        bisect.insort(self._pending, (int(stamp_ns), bool(reached)))

    def due(self, step_ns: int) -> list[tuple[int, bool]]:
        """The reports the controller has at the step stamped `step_ns` (taken off)."""
        count = 0
        while count < len(self._pending) and \
                step_ns > self.schedule.report_ns(self._pending[count][0]):
            count += 1
        due, self._pending = self._pending[:count], self._pending[count:]
        return due


__all__ = ['NEEDED', 'ControllerInputs', 'IdentificationReports']
