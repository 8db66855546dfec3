"""Measurement and actuation models: the seeded white noise and scale errors of a preset.

Each model draws from its own seeded generator in a fixed order, so the same scenario and
seed give the same measurements and the same actuation errors bit for bit.
"""

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement
from space_id_common.noise import NoisePreset


def perturb_attitude(quaternion_xyzw: np.ndarray, rotation_noise: np.ndarray) -> np.ndarray:
    """Rotate a unit quaternion by a small rotation vector given in the body frame."""
    if not rotation_noise.any():
        return quaternion_xyzw.copy()
    return _rotated(quaternion_xyzw, rotation_noise)


def _rotated(quaternion_xyzw: np.ndarray, rotation_noise: np.ndarray) -> np.ndarray:
    """`perturb_attitude` without its test for no rotation (the sensor model knows which
    attitudes get noise)."""
    rotation = pin.Quaternion(quaternion_xyzw).matrix() @ pin.exp3(rotation_noise)
    return pin.Quaternion(rotation).normalized().coeffs().copy()


class ActuationModel:
    """What acts, given what was commanded: (1 + scale error) command + white noise, drawn
    once per control period (the command is held over it)."""

    def __init__(self, preset: NoisePreset, seed: int) -> None:
        self.preset = preset
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 1])))
        self._sigma = np.concatenate([np.full(6, preset.joint_actuation),
                                      preset.wrench_actuation_sigma])
        self._gain = 1.0 + preset.actuation_scale_error

    def act(self, joint_torque: np.ndarray,
            base_wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint torques, base wrench) that act over the period."""
        e = self.rng.standard_normal(12) * self._sigma
        return (self._gain * np.asarray(joint_torque, float) + e[:6],
                self._gain * np.asarray(base_wrench, float) + e[6:])


class SensorModel:
    """Draws the measurement noise of one preset from a seeded generator in a fixed order.
    With `twist` False the navigation measures the target's pose only (its twist and that
    sigma None); the twist's noise is still drawn, so every other reading, and the pose's,
    is the one the same seed gives with odometry."""

    def __init__(self, preset: NoisePreset, seed: int, joints: int = 6,
                 twist: bool = True) -> None:
        self.preset = preset
        self.twist = twist
        self.rng = np.random.Generator(np.random.PCG64(seed))
        p = preset
        self._sigma = np.concatenate([
            np.full(joints, p.joint_position), np.full(joints, p.joint_velocity),
            np.full(3, p.base_position), np.full(3, p.base_attitude),
            np.full(3, p.base_linear_velocity), np.full(3, p.base_angular_velocity),
            p.wrench_sigma, p.target_pose_sigma, p.target_twist_sigma,
            p.effort_sigma[:joints],
        ])
        n = 2 * joints  # the order of the draws: joints, base, wrench, target, efforts
        self._slices = [slice(0, joints), slice(joints, n)] + [
            slice(n + a, n + b) for a, b in ((0, 3), (3, 6), (6, 12), (12, 18), (18, 21),
                                             (21, 24), (24, 30), (30, 30 + joints))]
        self.target_pose_sigma = p.target_pose_sigma
        self.target_twist_sigma = p.target_twist_sigma if twist else None
        # which attitudes get noise (a preset without it: the true attitudes, copied)
        self._turned = tuple(bool(self._sigma[self._slices[k]].any()) for k in (3, 7))

    def measure(
        self,
        step: int,
        stamp: float,
        q: np.ndarray,
        v: np.ndarray,
        arm_torque: np.ndarray,
        base_wrench: np.ndarray,
        q_target: np.ndarray,
        v_target: np.ndarray,
        arm_q_index: np.ndarray,
        arm_v_index: np.ndarray,
    ) -> Measurement:
        """One noisy measurement of the true state (robot q, v; target q, body twist) and of
        what acted over the period ending at `stamp` (joint torques, base wrench)."""
        e = self.rng.standard_normal(self._sigma.size) * self._sigma
        (position, velocity, base_p, base_r, base_v, wrench_e, target_p, target_r,
         target_v, effort_e) = (e[s] for s in self._slices)
        base_turned, target_turned = self._turned
        wrench = (1.0 + self.preset.wrench_scale_bias) * base_wrench + wrench_e
        effort = (1.0 + self.preset.effort_scale_bias) * arm_torque + effort_e
        return Measurement(
            step=step,
            stamp=stamp,
            joint_position=q[arm_q_index] + position,
            joint_velocity=v[arm_v_index] + velocity,
            joint_effort=effort,
            base_position=q[:3] + base_p,
            base_orientation=_rotated(q[3:7], base_r) if base_turned else q[3:7].copy(),
            base_twist=v[:6] + base_v,
            base_wrench=wrench,
            target_position=q_target[:3] + target_p,
            target_orientation=(_rotated(q_target[3:7], target_r) if target_turned
                                else q_target[3:7].copy()),
            target_twist=v_target + target_v if self.twist else None,
            target_pose_sigma=self.target_pose_sigma,
            target_twist_sigma=self.target_twist_sigma,
        )
