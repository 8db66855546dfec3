"""What crosses the graph between nodes, as plain data: the content of the ROS messages.

The in-process loop passes these objects directly; the nodes convert them to and from the
standard messages of docs/design.md, so both paths carry exactly the same numbers.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from space_id_common.parameters import physical_vector, theta_of
from space_id_common.scenario import NAVIGATION_SENSORS, SENSORS
from space_id_common.timebase import to_ns, to_seconds


class _once:  # noqa: N801 - used as a decorator, like the functools one it replaces
    """functools.cached_property without its lock (Python 3.11 takes one on every first
    access, which here is every access: each measurement's properties are read once or
    twice, by one thread)."""

    def __init__(self, function) -> None:
        self.function = function
        self.name = function.__name__
        self.__doc__ = function.__doc__

    def __get__(self, instance, owner=None):
        if instance is None:
            return self
        value = instance.__dict__[self.name] = self.function(instance)
        return value


@dataclass(frozen=True)
class Measurement:
    """Everything the sim publishes at one control step (noisy, as a sensor would)."""

    step: int
    stamp: float  # s, simulation time
    joint_position: np.ndarray  # (6,) rad
    joint_velocity: np.ndarray  # (6,) rad/s
    joint_effort: np.ndarray  # (6,) N m, applied over the period ending at `stamp`
    base_position: np.ndarray  # (3,) world
    base_orientation: np.ndarray  # (4,) x, y, z, w
    base_twist: np.ndarray  # (6,) [v, w] in base_link
    base_wrench: np.ndarray  # (6,) [f, tau] in base_link about its origin, period ending at stamp
    # the target's (None in the controller's input before the first navigation sample;
    # the twist and its sigma None in a pose-only run's, whose navigation has no twist)
    target_position: np.ndarray | None  # (3,) target frame origin, world
    target_orientation: np.ndarray | None  # (4,) x, y, z, w
    target_twist: np.ndarray | None  # (6,) [v, w] of the target frame, in target axes
    target_pose_sigma: np.ndarray | None  # (6,) position m, attitude rad (covariance sqrt)
    target_twist_sigma: np.ndarray | None  # (6,)

    @_once
    def robot_q(self) -> np.ndarray:
        """The robot's configuration [base p, base quaternion, arm joints] (pinocchio's)."""
        return np.concatenate([self.base_position, self.base_orientation, self.joint_position])

    @_once
    def robot_v(self) -> np.ndarray:
        """The robot's velocity [base body twist, arm joint rates] (pinocchio's)."""
        return np.concatenate([self.base_twist, self.joint_velocity])

    @_once
    def base_pose(self) -> pin.SE3:
        """The measured base placement in `world`."""
        return pin.XYZQUATToSE3(np.concatenate([self.base_position, self.base_orientation]))

    @_once
    def target_pose(self) -> pin.SE3:
        """The measured target frame placement in `world`."""
        return pin.XYZQUATToSE3(np.concatenate([self.target_position,
                                                self.target_orientation]))


# the fields of a Measurement each sensor's message carries (scenario.SENSORS' names)
FIELDS = {
    'joint_states': ('joint_position', 'joint_velocity', 'joint_effort'),
    'base_odom': ('base_position', 'base_orientation', 'base_twist'),
    'base_wrench': ('base_wrench',),
    'target_odom': ('target_position', 'target_orientation', 'target_twist',
                    'target_pose_sigma', 'target_twist_sigma'),
    # pose-only navigation: no twist
    'target_pose': ('target_position', 'target_orientation', 'target_pose_sigma'),
}
SENSOR_ORDER = {name: i for i, name in enumerate(SENSORS)}  # ties of equal stamps: this order
assert tuple(FIELDS) == SENSORS
# the sensors each row source of the estimator reads: base-wrench rows the whole robot and
# its base wrench, joint-effort rows the arm's efforts (in the joint states) and no wrench;
# each either navigation (a run has one: Scenario.navigation)
SOURCE_SENSORS = {'base_wrench': SENSORS,
                  'joint_effort': ('joint_states', 'base_odom', *NAVIGATION_SENSORS)}


def streams_of(navigation: str = 'target_odom') -> tuple[str, ...]:
    """The sensors of a run whose navigation is `navigation` (Scenario.streams), in sensor
    order: the robot's and that one navigation sensor."""
    if navigation not in NAVIGATION_SENSORS:
        raise ValueError(f'navigation: must be one of {", ".join(NAVIGATION_SENSORS)} '
                         f'(got {navigation!r})')
    return tuple(s for s in SENSORS if s not in NAVIGATION_SENSORS or s == navigation)


ODOMETRY_STREAMS = streams_of('target_odom')  # the four of a run with odometry (the default)


def sensors_for(sources, navigation: str = 'target_odom') -> tuple[str, ...]:
    """The sensors the row sources `sources` read, in sensor order, with the one
    navigation sensor `navigation` (a stream merge waits for every sensor it is given, so
    never for a navigation that does not exist)."""
    streams = streams_of(navigation)
    return tuple(s for s in streams if any(s in SOURCE_SENSORS[name] for name in sources))


@dataclass(frozen=True)
class Reading:
    """One sensor's message: what it measured at `stamp_ns` (its FIELDS, by name)."""

    sensor: str
    stamp_ns: int
    values: dict  # field name -> array

    @property
    def stamp(self) -> float:
        return to_seconds(self.stamp_ns)

    @property
    def key(self) -> tuple[int, int]:
        """The order of a stamp-ordered merge: by stamp, then by sensor."""
        return self.stamp_ns, SENSOR_ORDER[self.sensor]

    def __getattr__(self, name: str):
        try:
            return self.__dict__['values'][name]
        except KeyError:
            raise AttributeError(name) from None


def readings_of(m: Measurement, stamp_ns: int | None = None,
                sensors: tuple[str, ...] = ODOMETRY_STREAMS) -> list[Reading]:
    """The messages of `sensors` that a measurement of every sensor at one stamp makes
    (stamped `stamp_ns`, by default the measurement's own; by default those of an
    odometry run: a pose-only run's names its streams)."""
    ns = to_ns(m.stamp) if stamp_ns is None else stamp_ns
    return [Reading(name, ns, {f: getattr(m, f) for f in FIELDS[name]})
            for name in sensors]


def measurement_of(readings: list[Reading], step: int) -> Measurement:
    """The measurement of every sensor at one stamp, from its four readings (a pose-only
    run's: its twist fields None)."""
    values = dict.fromkeys(FIELDS['target_odom'])
    values.update((f, value) for r in readings for f, value in r.values.items())
    return Measurement(step=step, stamp=readings[0].stamp, **values)


@dataclass(frozen=True)
class Command:
    """What the controller sends back for one step."""

    step: int
    stamp: float  # the measurement time it answers
    joint_torque: np.ndarray  # (6,) N m
    base_wrench: np.ndarray  # (6,) [f, tau] in base_link about its origin


@dataclass(frozen=True)
class TargetTruth:
    """The simulated target's real inertia, for evaluation only."""

    mass: float
    com: np.ndarray  # target frame
    inertia: np.ndarray  # about the CoM, target axes

    @classmethod
    def of(cls, target) -> 'TargetTruth':
        """The truth of a scenario's target (its `mass`, `com`, `inertia`), copied."""
        return cls(float(target.mass), np.array(target.com, float),
                   np.array(target.inertia, float))

    @property
    def parameters(self) -> np.ndarray:
        """The physical parameters [m, c, I_c] (parameters.py's order)."""
        return physical_vector(self.mass, self.com, self.inertia)

    @property
    def theta(self) -> np.ndarray:
        """The dynamic parameters about the target frame origin."""
        return theta_of(self.mass, self.com, self.inertia)
