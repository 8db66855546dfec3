"""What crosses the graph between nodes, as plain data: the content of the ROS messages.

The in-process loop passes these objects directly; the nodes convert them to and from the
standard messages of DESIGN.md, so both paths carry exactly the same numbers.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from space_id_common.parameters import physical_vector, theta_of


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
    target_position: np.ndarray  # (3,) target frame origin, world
    target_orientation: np.ndarray  # (4,) x, y, z, w
    target_twist: np.ndarray  # (6,) [v, w] of the target frame, in target axes
    target_pose_sigma: np.ndarray  # (6,) position m, attitude rad (covariance diagonal sqrt)
    target_twist_sigma: np.ndarray  # (6,)

    @cached_property
    def robot_q(self) -> np.ndarray:
        """The robot's configuration [base p, base quaternion, arm joints] (pinocchio's)."""
        return np.concatenate([self.base_position, self.base_orientation, self.joint_position])

    @cached_property
    def robot_v(self) -> np.ndarray:
        """The robot's velocity [base body twist, arm joint rates] (pinocchio's)."""
        return np.concatenate([self.base_twist, self.joint_velocity])

    @cached_property
    def base_pose(self) -> pin.SE3:
        """The measured base placement in `world`."""
        return pin.XYZQUATToSE3(np.concatenate([self.base_position, self.base_orientation]))

    @cached_property
    def target_pose(self) -> pin.SE3:
        """The measured target frame placement in `world`."""
        return pin.XYZQUATToSE3(np.concatenate([self.target_position,
                                                self.target_orientation]))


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
