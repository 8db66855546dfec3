"""Scenario files: the schema of docs/design.md, validated so that bad input names its key."""

import math
import numbers
import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from space_id_common.noise import PRESETS


class _Loader(yaml.SafeLoader):
    """YAML 1.2 floats: PyYAML alone reads `1.0e6` (no exponent sign) as a string."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+$'),
    list('-+0123456789.'),
)


def read_yaml(text: str):
    """Parse YAML as scenario files are read: YAML 1.2 floats (`1.0e6` is a number)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the key and the value."""


@dataclass(frozen=True)
class TargetSpec:
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # about the CoM, target axes
    size: np.ndarray = field(default_factory=lambda: np.ones(3))
    gap: float = 0.05
    position: np.ndarray | None = None
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    linear_velocity: np.ndarray = field(default_factory=lambda: np.array([-0.1, 0.0, 0.0]))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.array([0.15, 0.04, 0.04]))


@dataclass(frozen=True)
class ContactSpec:
    stiffness: float = 1.0e6
    damping: float = 100.0
    exponent: float = 1.5
    friction: float = 0.3
    slip_speed: float = 1.0e-3


MANOEUVRES = ('sweep',)


@dataclass(frozen=True)
class ManoeuvreSpec:
    """An identification manoeuvre during the maintained contact (docs/control.md): `sweep`
    slides the tip over the touched face along a figure-eight, so the momentum the contact
    takes out passes off the centre of mass (angular momentum for the inertia)."""

    kind: str = 'sweep'
    amplitude: float = 0.2  # m, half-width of the figure-eight on the face
    period: float = 20.0  # s, of one figure-eight
    start: float = 6.0  # s after the first contact (once its own exchange has settled)
    cycles: float = 2.0  # figure-eights, then back at the touched point
    ramp: float = 3.0  # s of smooth start and end


@dataclass(frozen=True)
class ControllerSpec:
    damping: float = 100.0
    stiffness: float = 0.0
    kp: float = 100.0
    kd: float = 20.0
    preload: float = 3.0  # N, contact-keeping preload along the approach axis (0: the paper)
    follow_base: bool = True  # the base reference follows the pair (docs/control.md)
    release_when_identified: bool = False  # release once estimator.accuracy is reached
    release_manipulability: float = 0.3  # release below this share of the start's
    release_joint_margin: float = 0.15  # rad: release when a joint comes this near its limit
    release_travel: float = 0.3  # m: release when the wrist has this little travel left
    backoff_speed: float = 0.03  # m/s of the tip away from the face while releasing
    manoeuvre: ManoeuvreSpec | None = None  # off by default: the paper's experiment


@dataclass(frozen=True)
class AccuracySpec:
    """The accuracy asked for (3 sigma): relative mass, CoM in m, relative inertia (Frobenius
    norm about the CoM)."""

    mass: float
    com: float
    inertia: float


# below these no run of this robot gets (a tenth of the smallest Cramér-Rao bounds measured
# on targets A, B, C with both row sources, docs/estimator.md): asking for less is refused
ACCURACY_FLOOR = {'mass': 1e-4, 'com': 1e-4, 'inertia': 5e-4}


@dataclass(frozen=True)
class EstimatorSpec:
    rows: str = 'all'
    # every source whose inputs the streams carry: the sim publishes the joint efforts, so
    # both, fused (base_wrench alone is the paper's)
    sources: tuple[str, ...] = ('base_wrench', 'joint_effort')
    accuracy: AccuracySpec | None = None  # None: no accuracy asked for


SENSORS = ('joint_states', 'base_odom', 'base_wrench', 'target_odom', 'target_pose')
# the target's relative navigation, one of two: nav_msgs/Odometry (pose and twist, the
# default) or a pose alone (geometry_msgs/PoseWithCovarianceStamped: what vision or lidar
# navigation of a noncooperative target measures); a run simulates and publishes one
NAVIGATION_SENSORS = ('target_odom', 'target_pose')


@dataclass(frozen=True)
class SensorSpec:
    """One sensor's stream (docs/design.md, "Time"): it samples every
    1 / rate s, stamps each message with the time it measured, and publishes it `latency`
    s later. rate None: the control rate."""

    rate: float | None = None  # Hz, a divisor of 1 / physics_dt
    latency: float = 0.0  # s


# s: the largest physics step that keeps every conservation and contact check within its
# bound and divides both the control period and the 500 Hz joint states (docs/step_size.md;
# docs/design.md shows 0.5 ms, which costs twice as much for errors well inside the same bounds)
PHYSICS_DT = 0.001

# named sets of sensor streams (scenario `sensors: NAME`, `space-id run --sensors NAME`):
# ideal, every sensor at every control step (the default); realistic, a servicer's
# relative navigation at 10 Hz arriving 100 ms late, joint states at 500 Hz; pose_only,
# the same robot streams with a navigation that measures the target's pose alone, at 5 Hz
# and 100 ms late (docs/graph.md)
_ROBOT_STREAMS = {'joint_states': SensorSpec(500.0), 'base_odom': SensorSpec(100.0),
                  'base_wrench': SensorSpec(200.0)}
SENSOR_PRESETS = {
    'ideal': {},
    'realistic': {**_ROBOT_STREAMS, 'target_odom': SensorSpec(10.0, 0.1)},
    'pose_only': {**_ROBOT_STREAMS, 'target_pose': SensorSpec(5.0, 0.1)},
}


@dataclass(frozen=True)
class Scenario:
    target: TargetSpec
    name: str = 'scenario'
    duration: float = 60.0
    physics_dt: float = PHYSICS_DT
    control_dt: float = 0.005
    seed: int = 1
    noise: str = 'nominal'
    contact: ContactSpec = field(default_factory=ContactSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    estimator: EstimatorSpec = field(default_factory=EstimatorSpec)
    # by sensor (SENSORS); a sensor left out samples at every control step, no latency;
    # naming target_pose makes the navigation pose only (no target_odom)
    sensors: dict = field(default_factory=dict)

    @property
    def navigation(self) -> str:
        """The target's navigation sensor: 'target_pose' when `sensors` names it (pose
        only), else 'target_odom' (pose and twist)."""
        return 'target_pose' if 'target_pose' in self.sensors else 'target_odom'

    @property
    def streams(self) -> tuple[str, ...]:
        """The sensors a run of this scenario simulates and publishes, in SENSORS order:
        the robot's and its one navigation sensor."""
        return tuple(s for s in SENSORS
                     if s not in NAVIGATION_SENSORS or s == self.navigation)

    def sensor(self, name: str) -> SensorSpec:
        """The stream of one sensor, its rate filled in (the control rate by default)."""
        spec = self.sensors.get(name, SensorSpec())
        return spec if spec.rate is not None else replace(spec, rate=1.0 / self.control_dt)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def steps(self) -> int:
        """Control periods in the run."""
        return int(round(self.duration / self.control_dt))


_TOP_KEYS = {'name', 'duration', 'physics_dt', 'control_dt', 'seed', 'noise', 'target',
             'contact', 'controller', 'estimator', 'sensors'}
_SECTIONS = {'target': TargetSpec, 'contact': ContactSpec, 'controller': ControllerSpec,
             'estimator': EstimatorSpec}
_REQUIRED_TARGET = ('mass', 'com', 'inertia')


def _fail(key: str, value: Any, why: str) -> ScenarioError:
    return ScenarioError(f'{key}: {why} (got {value!r})')


def _is_number(value: Any) -> bool:
    """A real number; booleans (YAML `true`) and numeric strings (`'1.0'`) are not."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _to_float(value: Any, key: str) -> float:
    try:
        result = float(value)
    except OverflowError:  # an integer beyond the float range
        raise _fail(key, value, 'must be finite') from None
    if not math.isfinite(result):
        raise _fail(key, value, 'must be finite')
    return result


def _number(value: Any, key: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if not _is_number(value):
        raise _fail(key, value, 'must be a number')
    result = _to_float(value, key)
    if positive and result <= 0:
        raise _fail(key, value, 'must be > 0')
    if nonneg and result < 0:
        raise _fail(key, value, 'must be >= 0')
    return result


def _shape(value: Any) -> tuple[int, ...] | None:
    """Shape of nested lists (a scalar is ()); None when ragged."""
    if not isinstance(value, list | tuple):
        return ()
    shapes = {_shape(item) for item in value}
    if len(shapes) > 1 or None in shapes:
        return None
    return (len(value), *(shapes.pop() if shapes else ()))


def _leaves(value: Any) -> list:
    if isinstance(value, list | tuple):
        return [leaf for item in value for leaf in _leaves(item)]
    return [value]


def _array(value: Any, key: str, shape: tuple[int, ...]) -> np.ndarray:
    nested = value.tolist() if isinstance(value, np.ndarray) else value
    if _shape(nested) != shape:
        raise _fail(key, value, f'must be a list of numbers of shape {list(shape)}')
    leaves = _leaves(nested)
    if not all(_is_number(leaf) for leaf in leaves):
        raise _fail(key, value, 'must contain only numbers')
    return np.array([_to_float(leaf, key) for leaf in leaves]).reshape(shape)


def _check_keys(section: dict, allowed: set[str], prefix: str) -> None:
    unknown = sorted(set(section) - allowed, key=repr)  # keys need not all be strings
    if unknown:
        first = unknown[0]
        name = first if isinstance(first, str) and first.isidentifier() else repr(first)
        raise _fail(f'{prefix}{name}', section[first],
                    f'unknown key; allowed: {", ".join(sorted(allowed))}')


def _target(raw: dict) -> TargetSpec:
    for key in _REQUIRED_TARGET:
        if key not in raw:
            raise ScenarioError(f'target.{key}: required key is missing')
    mass = _number(raw['mass'], 'target.mass', positive=True)
    size = _array(raw.get('size', [1.0, 1.0, 1.0]), 'target.size', (3,))
    if np.any(size <= 0):
        raise _fail('target.size', raw.get('size'), 'every edge length must be > 0')
    com = _array(raw['com'], 'target.com', (3,))
    if np.any(com < 0) or np.any(com > size):
        raise _fail('target.com', raw['com'], f'must lie inside the box [0, {size.tolist()}]')
    inertia = _array(raw['inertia'], 'target.inertia', (3, 3))
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-9 * max(1.0, np.abs(inertia).max())):
        raise _fail('target.inertia', raw['inertia'], 'must be symmetric')
    principal = np.linalg.eigvalsh(inertia)
    if principal[0] <= 0:
        raise _fail('target.inertia', raw['inertia'], 'must be positive definite')
    a, b, c = principal / principal[2]  # scaled: no overflow for huge moments
    if a + b < c * (1 - 1e-9):
        raise _fail('target.inertia', raw['inertia'],
                    f'principal moments {principal.round(6).tolist()} violate the triangle '
                    'inequality (no rigid body has them)')
    gap = _number(raw.get('gap', 0.05), 'target.gap')
    position = raw.get('position')
    if position is not None:
        position = _array(position, 'target.position', (3,))
    orientation = _array(raw.get('orientation', [0, 0, 0, 1]), 'target.orientation', (4,))
    norm = np.linalg.norm(orientation)
    if abs(norm - 1.0) > 1e-6:
        raise _fail('target.orientation', raw.get('orientation'),
                    f'must be a unit quaternion x, y, z, w (norm {norm:.6g})')
    return TargetSpec(
        mass=mass, com=com, inertia=0.5 * inertia + 0.5 * inertia.T, size=size, gap=gap,
        position=position, orientation=orientation / norm,
        linear_velocity=_array(raw.get('linear_velocity', [-0.1, 0, 0]),
                               'target.linear_velocity', (3,)),
        angular_velocity=_array(raw.get('angular_velocity', [0.15, 0.04, 0.04]),
                                'target.angular_velocity', (3,)),
    )


def _flag(value: Any, key: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise _fail(key, value, 'must be true or false')
    return bool(value)


def _simple_section(raw: dict, cls: type, prefix: str, rules: dict[str, dict]) -> Any:
    """A section of numbers and flags (a field whose default is a bool is a flag)."""
    flags = {f.name for f in fields(cls) if isinstance(f.default, bool)}
    values = {}
    for key, value in raw.items():
        if key in flags:
            values[key] = _flag(value, f'{prefix}.{key}')
        else:
            values[key] = _number(value, f'{prefix}.{key}', **rules.get(key, {}))
    return cls(**values)


def _manoeuvre(value: Any) -> ManoeuvreSpec | None:
    """controller.manoeuvre: a known kind and positive sizes; null or absent: none."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise _fail('controller.manoeuvre', value, 'must be a mapping (kind, amplitude, '
                    'period, start, cycles, ramp)')
    _check_keys(value, {f.name for f in fields(ManoeuvreSpec)}, 'controller.manoeuvre.')
    kind = value.get('kind', 'sweep')
    if kind not in MANOEUVRES:
        raise _fail('controller.manoeuvre.kind', kind, f'must be one of {", ".join(MANOEUVRES)}')
    numbers = {key: _number(value[key], f'controller.manoeuvre.{key}', positive=key != 'start',
                            nonneg=key == 'start')
               for key in ('amplitude', 'period', 'start', 'cycles', 'ramp') if key in value}
    spec = ManoeuvreSpec(kind=kind, **numbers)
    if 2 * spec.ramp > spec.cycles * spec.period:
        raise _fail('controller.manoeuvre.ramp', spec.ramp,
                    f'must be at most half of cycles x period ({spec.cycles * spec.period} s)')
    return spec


def _accuracy(value: Any) -> AccuracySpec | None:
    """estimator.accuracy: every group asked for, above what any run can reach."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise _fail('estimator.accuracy', value, 'must be a mapping {mass, com, inertia}')
    _check_keys(value, set(ACCURACY_FLOOR), 'estimator.accuracy.')
    out = {}
    for key, floor in ACCURACY_FLOOR.items():
        name = f'estimator.accuracy.{key}'
        if key not in value:
            raise ScenarioError(f'{name}: required key is missing')
        number = _number(value[key], name, positive=True)
        if number < floor:
            raise _fail(name, value[key], f'is unreachable: below {floor}, a tenth of the '
                        'smallest Cramér-Rao bound of the reference targets')
        out[key] = number
    return AccuracySpec(**out)


def _duration(value: Any, control_dt: float) -> float:
    duration = _number(value, 'duration', positive=True)
    steps = duration / control_dt
    if steps < 1 - 1e-9:
        raise _fail('duration', value,
                    f'must be at least one control period (control_dt = {control_dt})')
    if not math.isfinite(steps):
        raise _fail('duration', value,
                    f'is too many control periods (control_dt = {control_dt}) to count')
    return duration


def _seed(value: Any) -> int:
    if (isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral)
            or value < 0):
        raise _fail('seed', value, 'must be a non-negative integer')
    return int(value)


ROW_SOURCES = ('base_wrench', 'joint_effort')


def _sources(value: Any) -> tuple[str, ...]:
    """The estimator's row sources: a non-empty list of distinct known names."""
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list | tuple) or not value:
        raise _fail('estimator.sources', value, f'must be a list of {", ".join(ROW_SOURCES)}')
    for name in value:
        if not isinstance(name, str) or name not in ROW_SOURCES:
            raise _fail('estimator.sources', value,
                        f'unknown source {name!r}; one or both of {", ".join(ROW_SOURCES)}')
    if len(set(value)) != len(value):
        raise _fail('estimator.sources', value, 'names a source twice')
    return tuple(s for s in ROW_SOURCES if s in value)


def _noise(value: Any) -> str:
    if not isinstance(value, str) or value not in PRESETS:
        raise _fail('noise', value, f'must be one of {", ".join(PRESETS)}')
    return value


def _sensors(value: Any, physics_dt: float) -> dict:
    """The `sensors` key: a preset name or a mapping of sensor name to {rate, latency}."""
    if isinstance(value, str):
        if value not in SENSOR_PRESETS:
            raise _fail('sensors', value, f'must be one of {", ".join(SENSOR_PRESETS)} or a '
                        'mapping of sensor to {rate, latency}')
        value = {name: {'rate': spec.rate, 'latency': spec.latency}
                 for name, spec in SENSOR_PRESETS[value].items()}
    if not isinstance(value, dict):
        raise _fail('sensors', value, 'must be a preset name or a mapping of sensor to '
                    '{rate, latency}')
    _check_keys(value, set(SENSORS), 'sensors.')
    if set(NAVIGATION_SENSORS) <= set(value):
        raise _fail('sensors', value, 'target_odom and target_pose are alternatives (the '
                    'navigation with a twist, or pose only): give one')
    physics_rate = 1.0 / physics_dt
    out = {}
    for name, spec in value.items():
        key = f'sensors.{name}'
        if not isinstance(spec, dict):
            raise _fail(key, spec, 'must be a mapping {rate, latency}')
        _check_keys(spec, {'rate', 'latency'}, f'{key}.')
        rate = None
        if spec.get('rate') is not None:
            rate = _number(spec['rate'], f'{key}.rate', positive=True)
            ratio = physics_rate / rate
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
                raise _fail(f'{key}.rate', spec['rate'], f'must divide the physics rate '
                            f'{physics_rate:g} Hz (1 / physics_dt)')
        latency = _number(spec.get('latency', 0.0), f'{key}.latency', nonneg=True)
        out[name] = SensorSpec(rate, latency)
    return out


def with_overrides(scenario: Scenario, *, noise: Any = None, seed: Any = None,
                   duration: Any = None, sources: Any = None,
                   sensors: Any = None) -> Scenario:
    """The scenario with the run's noise preset, seed, duration, row sources or sensor
    streams replaced (command-line overrides), checked as the file's own keys are; None
    keeps a key."""
    changes = {}
    if sensors is not None:
        changes['sensors'] = _sensors(sensors, scenario.physics_dt)
    if sources is not None:
        changes['estimator'] = replace(scenario.estimator, sources=_sources(sources))
    if noise is not None:
        changes['noise'] = _noise(noise)
    if seed is not None:
        changes['seed'] = _seed(seed)
    if duration is not None:
        changes['duration'] = _duration(duration, scenario.control_dt)
    return replace(scenario, **changes)


def parse_scenario(data: Any, *, name: str = 'scenario') -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) and return the typed scenario."""
    if not isinstance(data, dict):
        raise ScenarioError(f'scenario: must be a mapping of keys to values (got {data!r})')
    _check_keys(data, _TOP_KEYS, '')
    for section, cls in _SECTIONS.items():
        if section in data:
            if not isinstance(data[section], dict):
                raise _fail(section, data[section], 'must be a mapping')
            _check_keys(data[section], {f.name for f in fields(cls)}, f'{section}.')
    if 'target' not in data:
        raise ScenarioError('target: required section is missing')
    target = _target(data['target'])
    contact = _simple_section(data.get('contact', {}), ContactSpec, 'contact', {
        'stiffness': {'positive': True}, 'damping': {'nonneg': True},
        'exponent': {'positive': True}, 'friction': {'nonneg': True},
        'slip_speed': {'positive': True}})
    controller_raw = dict(data.get('controller', {}))
    manoeuvre = _manoeuvre(controller_raw.pop('manoeuvre', None))
    controller = _simple_section(controller_raw, ControllerSpec, 'controller', {
        'damping': {'positive': True}, 'stiffness': {'nonneg': True},
        'kp': {'positive': True}, 'kd': {'positive': True}, 'preload': {'nonneg': True},
        'release_manipulability': {'nonneg': True}, 'release_joint_margin': {'nonneg': True},
        'release_travel': {'positive': True}, 'backoff_speed': {'positive': True}})
    controller = replace(controller, manoeuvre=manoeuvre)
    if controller.release_manipulability >= 1.0:
        raise _fail('controller.release_manipulability', controller.release_manipulability,
                    "must be < 1 (a share of the start pose's manipulability)")
    accuracy = _accuracy(data.get('estimator', {}).get('accuracy'))
    if controller.release_when_identified and accuracy is None:
        raise _fail('controller.release_when_identified', True,
                    'needs estimator.accuracy, the accuracy to release at')
    rows = data.get('estimator', {}).get('rows', 'all')
    if not isinstance(rows, str) or rows not in ('all', 'contact_only'):
        raise _fail('estimator.rows', rows, "must be 'all' or 'contact_only'")
    sources = _sources(data.get('estimator', {}).get('sources',
                                                     list(EstimatorSpec.sources)))
    scenario_name = data.get('name', name)
    if not isinstance(scenario_name, str) or not scenario_name:
        raise _fail('name', scenario_name, 'must be a non-empty string')
    physics_dt = _number(data.get('physics_dt', PHYSICS_DT), 'physics_dt', positive=True)
    control_dt = _number(data.get('control_dt', 0.005), 'control_dt', positive=True)
    ratio = control_dt / physics_dt
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise _fail('control_dt', data.get('control_dt', control_dt),
                    f'must be a whole multiple of physics_dt = {physics_dt}')
    duration = _duration(data.get('duration', 60.0), control_dt)
    seed = _seed(data.get('seed', 1))
    noise = _noise(data.get('noise', 'nominal'))
    sensors = _sensors(data.get('sensors', {}), physics_dt)
    return Scenario(
        target=target, name=scenario_name, duration=duration, physics_dt=physics_dt,
        control_dt=control_dt, seed=seed, noise=noise, contact=contact,
        controller=controller, estimator=EstimatorSpec(rows=rows, sources=sources,
                                                       accuracy=accuracy),
        sensors=sensors,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file; every failure is a ScenarioError."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f'{path}: cannot read scenario file ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise ScenarioError(f'{path}: cannot read scenario file (not UTF-8 text)') from None
    try:
        data = read_yaml(text)
    except yaml.YAMLError as exc:
        detail = ' '.join(str(exc).split())  # PyYAML's message spans several lines
        raise ScenarioError(f'{path}: not valid YAML ({detail})') from None
    try:
        return parse_scenario(data, name=path.stem)
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
