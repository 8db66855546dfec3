"""How much workspace the arm has left, and a base reference that gives it back.

`WorkspaceMonitor` tracks the arm's manipulability (relative to its start pose), the margin
of every joint to its limit and the travel the wrist has left, before the arm is straight
or folded to its elbow limit; it names the first margin that runs low, which is when the
controller releases.
`BaseFollower` moves the base reference slowly toward the pose that would put the arm back
in its start configuration with the tip where it is: the pair may drift and turn while the
arm stays near the middle of its workspace. Its bandwidth (1 / `time_constant`) is far below
the contact dynamics, so the tip's damping is what the target feels.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from space_id_control.kinematics import norm3


@dataclass(frozen=True)
class Margins:
    """The arm's workspace figures at one instant."""

    manipulability: float  # |det J_arm| over its value at the start pose
    smallest_singular: float  # of the arm's tool Jacobian
    joint_margin: float  # rad, the smallest distance of a joint to its limit
    joint: str  # the joint with that margin
    travel_left: float  # m the wrist can still move out (arm straight) or in (elbow limit)


@dataclass(frozen=True)
class ReleaseLimits:
    """Margins below which the controller releases (before the hard guard stops it)."""

    manipulability: float = 0.3  # of the start pose's
    singular: float = 0.1  # smallest singular value of the tool Jacobian
    joint_margin: float = 0.15  # rad
    travel: float = 0.3  # m of wrist travel left


class WorkspaceMonitor:
    """Margins of the arm from its Jacobian, joints and reach; the smallest seen are kept.

    The reach is the shoulder-wrist distance r of the two long links L1, L2 and the elbow
    between them: r = sqrt(L1^2 + L2^2 + 2 L1 L2 cos q_elbow), from L1 + L2 (straight) down
    to the elbow limit's.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, names: tuple[str, ...],
                 limits: ReleaseLimits, links: tuple[float, float], elbow: int) -> None:
        self.lower, self.upper, self.names, self.limits = lower, upper, names, limits
        l1, l2 = links
        bend = max(abs(lower[elbow]), abs(upper[elbow]))
        self.reach = (float(np.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * np.cos(bend))),
                      float(l1 + l2))
        self._nominal_det: float | None = None
        self.latest: Margins | None = None
        self.min_manipulability = np.inf
        self.min_joint_margin = np.inf
        self.min_travel_left = np.inf

    def update(self, singular_values: np.ndarray, joints: np.ndarray,
               wrist_reach: float) -> Margins:
        det = float(np.multiply.reduce(singular_values))
        if self._nominal_det is None:
            self._nominal_det = det
        margins = np.minimum(joints - self.lower, self.upper - joints)
        worst = int(margins.argmin())
        travel_left = min(self.reach[1] - wrist_reach, wrist_reach - self.reach[0])
        self.latest = Margins(det / self._nominal_det, float(singular_values[-1]),
                              float(margins[worst]), self.names[worst], float(travel_left))
        self.min_manipulability = min(self.min_manipulability, self.latest.manipulability)
        self.min_joint_margin = min(self.min_joint_margin, self.latest.joint_margin)
        self.min_travel_left = min(self.min_travel_left, self.latest.travel_left)
        return self.latest

    def low(self) -> str | None:
        """The reason to release, if a margin has run low."""
        m, lim = self.latest, self.limits
        if m is None:
            return None
        if m.manipulability < lim.manipulability:
            return f'manipulability {m.manipulability:.3f} < {lim.manipulability}'
        if m.smallest_singular < lim.singular:
            return f'smallest singular value {m.smallest_singular:.4f} < {lim.singular}'
        if m.joint_margin < lim.joint_margin:
            return f'{m.joint} margin {m.joint_margin:.3f} rad < {lim.joint_margin} rad'
        if m.travel_left < lim.travel:
            return f'wrist travel left {m.travel_left:.3f} m < {lim.travel} m'
        return None


@dataclass(frozen=True)
class FollowConfig:
    time_constant: float = 20.0  # s: the follower's bandwidth is 1/time_constant
    max_speed: float = 0.05  # m/s of the base reference
    max_rate: float = 0.05  # rad/s of the base reference


class BaseFollower:
    """A slowly moving base reference: the pose that restores the arm's start configuration
    with the tip where it is (the *wanted* pose), followed in first order, rate-limited;
    frozen when not following. (Feeding the tip's own motion forward was tried: the base
    then chases its own imperfectly compensated motion, and contact suffers.)"""

    def __init__(self, config: FollowConfig, period: float) -> None:
        self.config, self.period = config, float(period)
        self.reference: pin.SE3 | None = None
        self.twist = np.zeros(6)  # of the reference, in its own axes
        self._base_in_tool: pin.SE3 | None = None

    def start(self, base: pin.SE3, tool: pin.SE3) -> None:
        """The reference starts at the base pose; the start configuration is the nominal."""
        self.reference = base.copy()
        self._base_in_tool = base.actInv(tool).inverse()

    def step(self, tool: pin.SE3, follow: bool) -> tuple[pin.SE3, np.ndarray]:
        """Reference pose and twist for the coming period (the twist also moves it)."""
        cfg = self.config
        if follow:
            wanted = tool * self._base_in_tool
            error = pin.log6(self.reference.actInv(wanted)).vector
            twist = error / cfg.time_constant
            for part, limit in ((slice(0, 3), cfg.max_speed), (slice(3, 6), cfg.max_rate)):
                norm = norm3(twist[part])
                if norm > limit:
                    twist[part] *= limit / norm
            self.twist = twist
        else:
            self.twist = np.zeros(6)
        reference = self.reference
        self.reference = reference * pin.exp6(self.twist * self.period)
        return reference, self.twist
