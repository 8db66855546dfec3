"""The target's twist from its poses alone, for a pose-only navigation (no ROS).

Relative navigation of a noncooperative target often measures its pose only (vision, lidar:
5 Hz, 100 ms late with the `pose_only` sensors); the controller's chase, gap and alignment
loops want its twist as well. `PoseTwistFilter` fits one constant body twist xi to the
poses of the last `window` seconds: with T_n the latest pose, a constant body twist moves
the target as T_k = T_n exp(xi (t_k - t_n)), so log6(T_n^-1 T_k) = xi (t_k - t_n) exactly,
and xi is the least-squares slope of those logs against time. The fit has an intercept
(the noise of T_n itself is fitted, not put into every log), and the fitted line at t_n
gives the pose the controller goes on from, smoother than the latest pose alone.

Why a windowed least-squares fit and not an alpha-beta filter on SE(3): it is exact from the
second pose on for a constant-twist motion (free flight, a softly pushed target), it has no
gains to tune against the sample rate, it forgets an outage or a change of motion after one
window, and its noise has a closed form. With N poses dt apart, each with position noise
sigma, the slope's noise is sigma sqrt(12 / (N (N^2 - 1))) / dt and the fitted pose's at the
latest stamp sigma sqrt(1 / N + 3 (N - 1) / (N (N + 1))): 1.4 s of 5 Hz poses (N = 8) at the
`nominal` 2 mm and 2 mrad gives 1.5 mm/s and 1.5 mrad/s, and 1.3 mm and 1.3 mrad. The price
is lag: the fit is the window's mean twist, half a window behind a twist that changes (the
3 N preload on a 1000 kg target changes its speed by 3 mm/s per second: 2 mm/s short).

The window sets the twist's noise against its lag: 1.4 s (N = 8) gives the 1.5 mm/s above,
1.0 s (N = 6) 2.4 mm/s. Both kept contact on A, B and C, pose_only, nominal noise, seeds
1-5 (60 s, 15 of 15 runs: 1 impact, no separation after settling); 1.4 s is kept for its
lower noise, which the chase's margin is set against (controller.py, `pose_chase_force`).
The lag is why the controller keeps part of its preload while it chases a face with poses
alone, and why its gap loop reads each pose at its own stamp instead of this fit brought
forward (gap.py, docs/control.md). The rotation over one window must stay below
pi (log6's range): 1.4 s at the targets' 0.2 rad/s is 0.3 rad.
"""

from collections import deque

import numpy as np
import pinocchio as pin

WINDOW = 1.4  # s of poses the twist is fitted to
MAX_POSES = 29  # poses kept over the window at most (a fast stream is thinned to these)


class PoseTwistFilter:
    """A constant body twist [v, w] (target axes, as Odometry's) fitted to the latest poses,
    and the fitted pose at the latest stamp (`position`, `orientation`: world, x y z w);
    all None until two poses have come (one pose tells no motion)."""

    def __init__(self, window: float = WINDOW, max_poses: int = MAX_POSES) -> None:
        if not window > 0:
            raise ValueError(f'window: must be > 0 s (got {window!r})')
        if max_poses < 2:
            raise ValueError(f'max_poses: must be >= 2 (got {max_poses!r})')
        self.window_ns = int(round(window * 1e9))
        # poses closer than this to the last one kept are not kept (the latest is still used)
        self.spacing_ns = self.window_ns // (max_poses - 1)
        self._kept: deque[tuple[int, pin.SE3]] = deque()
        self.latest: tuple[int, pin.SE3] | None = None  # (stamp ns, pose) as measured
        self.twist: np.ndarray | None = None
        self.position: np.ndarray | None = None
        self.orientation: np.ndarray | None = None
        self.fitted = 0  # poses the twist was fitted to

    def add(self, stamp_ns: int, position, orientation) -> None:
        """One pose (position in world, unit quaternion x, y, z, w) measured at `stamp_ns`,
        after the last one (ValueError otherwise, nothing changed); refits the twist."""
        if self.latest is not None and stamp_ns <= self.latest[0]:
            raise ValueError(f'stamp_ns: {stamp_ns} is not after the last pose '
                             f'({self.latest[0]})')
        pose = pin.XYZQUATToSE3(np.concatenate([position, orientation]))
        self.latest = (int(stamp_ns), pose)
        kept = self._kept
        if not kept or stamp_ns - kept[-1][0] >= self.spacing_ns:
            kept.append(self.latest)
        while kept[0][0] < stamp_ns - self.window_ns:
            kept.popleft()
        samples = list(kept) if kept[-1][0] == stamp_ns else [*kept, self.latest]
        if len(samples) >= 2:
            self._fit(samples)

    def _fit(self, samples: list[tuple[int, pin.SE3]]) -> None:
        """The least-squares line through the logs of `samples` relative to the latest
        pose: its slope the twist, its value at the latest stamp the fitted pose."""
        stamp, anchor = self.latest
        inverse = anchor.inverse()
        age = np.array([(ns - stamp) * 1e-9 for ns, _ in samples])
        logs = np.array([pin.log6(inverse * pose).vector for _, pose in samples])
        mean_age, mean_log = age.mean(), logs.mean(axis=0)
        age -= mean_age
        self.twist = age @ (logs - mean_log) / (age @ age)
        fitted = pin.SE3ToXYZQUAT(anchor * pin.exp6(pin.Motion(mean_log
                                                               - mean_age * self.twist)))
        self.position, self.orientation = fitted[:3], fitted[3:]
        self.fitted = len(samples)

    def reset(self) -> None:
        """Forget every pose."""
        self._kept.clear()
        self.latest = self.twist = self.position = self.orientation = None
        self.fitted = 0


__all__ = ['MAX_POSES', 'WINDOW', 'PoseTwistFilter']
