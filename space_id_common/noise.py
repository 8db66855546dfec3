"""Measurement noise presets of DESIGN.md: white, seeded, one sigma per channel."""

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class NoisePreset:
    """Standard deviations per sample, SI units; `wrench_scale_bias` is a relative bias."""

    name: str
    joint_position: float = 0.0
    joint_velocity: float = 0.0
    base_position: float = 0.0
    base_attitude: float = 0.0
    base_linear_velocity: float = 0.0
    base_angular_velocity: float = 0.0
    base_force: float = 0.0
    base_torque: float = 0.0
    target_position: float = 0.0
    target_attitude: float = 0.0
    target_linear_velocity: float = 0.0
    target_angular_velocity: float = 0.0
    wrench_scale_bias: float = 0.0

    def scaled(self, name: str, factor: float, wrench_scale_bias: float) -> 'NoisePreset':
        """Every sigma times `factor`, with a wrench scale bias."""
        sigmas = {
            key: getattr(self, key) * factor
            for key in self.__dataclass_fields__
            if key not in ('name', 'wrench_scale_bias')
        }
        return replace(self, name=name, wrench_scale_bias=wrench_scale_bias, **sigmas)


NONE = NoisePreset('none')
NOMINAL = NoisePreset(
    'nominal',
    joint_position=1e-5,
    joint_velocity=1e-4,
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
)
HARSH = NOMINAL.scaled('harsh', 5.0, wrench_scale_bias=0.01)
PRESETS = {preset.name: preset for preset in (NONE, NOMINAL, HARSH)}
