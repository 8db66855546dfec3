"""Noise presets of docs/design.md: white, seeded, one sigma per channel.

*Measurement* noise is what a sensor adds to what acts; *actuation* error is how far what
acts is from what was commanded. So no published quantity, measurement or command, equals
the true base wrench or joint torque: what acts = (1 + scale error) command + actuation
noise; what is published = (1 + scale bias) what acts + measurement noise.
"""

from dataclasses import dataclass, fields, replace

import numpy as np

# joints 4-6 (the wrist) have smaller torque sensors
_WRIST = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class NoisePreset:
    """Standard deviations per sample, SI units; the `*_scale_*` fields are relative."""

    name: str
    joint_position: float = 0.0
    joint_velocity: float = 0.0
    joint_effort: float = 0.0  # measured, joints 1-3
    wrist_effort: float = 0.0  # measured, joints 4-6
    base_position: float = 0.0
    base_attitude: float = 0.0
    base_linear_velocity: float = 0.0
    base_angular_velocity: float = 0.0
    base_force: float = 0.0  # measured
    base_torque: float = 0.0  # measured
    target_position: float = 0.0
    target_attitude: float = 0.0
    target_linear_velocity: float = 0.0
    target_angular_velocity: float = 0.0
    base_force_actuation: float = 0.0  # thrusters
    base_torque_actuation: float = 0.0  # thrusters / wheels
    joint_actuation: float = 0.0
    wrench_scale_bias: float = 0.0  # measured base wrench = (1 + bias) applied
    effort_scale_bias: float = 0.0  # measured joint efforts = (1 + bias) applied
    actuation_scale_error: float = 0.0  # applied = (1 + error) commanded

    def scaled(self, name: str, factor: float, **scale_errors: float) -> 'NoisePreset':
        """Every sigma times `factor`, with the given scale biases and errors."""
        sigmas = {f.name: getattr(self, f.name) * factor for f in fields(self)
                  if f.name != 'name' and '_scale_' not in f.name}
        return replace(self, name=name, **sigmas, **scale_errors)

    @property
    def effort_sigma(self) -> np.ndarray:
        """(6,) measured joint-effort sigma, N m."""
        return self.joint_effort * _WRIST + self.wrist_effort * (1.0 - _WRIST)

    def effort_sigma_for(self, joints: int) -> np.ndarray:
        """(joints,) measured joint-effort sigma of a robot of `joints` joints, N m: ours
        (6) as `effort_sigma`; another arm's joints all at the shoulder figure."""
        return self.effort_sigma if joints == len(_WRIST) else np.full(joints,
                                                                        self.joint_effort)

    @property
    def wrench_sigma(self) -> np.ndarray:
        """(6,) measured base wrench sigma [force N, torque N m], base_link."""
        return np.repeat([self.base_force, self.base_torque], 3)

    @property
    def wrench_actuation_sigma(self) -> np.ndarray:
        return np.repeat([self.base_force_actuation, self.base_torque_actuation], 3)

    @property
    def target_pose_sigma(self) -> np.ndarray:
        """(6,) relative-navigation pose sigma [position m, attitude rad]."""
        return np.repeat([self.target_position, self.target_attitude], 3)

    @property
    def target_twist_sigma(self) -> np.ndarray:
        return np.repeat([self.target_linear_velocity, self.target_angular_velocity], 3)

    def check(self) -> None:
        """ValueError naming the first negative or non-finite figure."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != 'name' and not (np.isfinite(value) and (value >= 0 or
                                                                 '_scale_' in f.name)):
                raise ValueError(f'noise.{f.name}: must be a finite number >= 0 '
                                 f'(got {value!r})')


NONE = NoisePreset('none')
NOMINAL = NoisePreset(
    'nominal',
    joint_position=1e-5,
    joint_velocity=1e-4,
    joint_effort=0.2,
    wrist_effort=0.08,
    base_position=1e-4,
    base_attitude=1e-5,
    base_linear_velocity=1e-5,
    base_angular_velocity=1e-5,
    base_force=0.5,
    base_torque=0.5,
    target_position=2e-3,
    target_attitude=2e-3,
    target_linear_velocity=2e-3,
    target_angular_velocity=1e-3,
    base_force_actuation=0.5,
    base_torque_actuation=0.05,
    joint_actuation=0.5,
)
HARSH = NOMINAL.scaled('harsh', 5.0, wrench_scale_bias=0.01, effort_scale_bias=0.01,
                       actuation_scale_error=0.02)
PRESETS = {preset.name: preset for preset in (NONE, NOMINAL, HARSH)}
