"""The tip's gap to the face it touched, from relative navigation alone (no force sensor).

At the first contact the lowest fingertip lies on the facing face: the face's outward
normal and its level along it are kept in target coordinates. Later the gap is the height
of the lowest fingertip above that plane, the plane carried by the target's measured pose;
low-passed, since the pose is noisy (docs/design.md: 2 mm, 2 mrad under `nominal`). A positive
gap means the face has receded from the tip faster than the tip followed: the controller
closes it. The face's level is the mean over `settle` s from `delay` s after the touch (the
preload holds the contact then; one navigation sample is 2-3 mm off, which would read as
a gap, or hide one, for the rest of the run; the impact's compression, 1.5 mm at 0.2 s,
has relaxed to 0.3 mm by 2 s: measured on A and B). The fingertips, not the tool origin: the
first contact is often made tilted, on one fingertip, and the tool then turns flat onto
the face; its origin, 0.21 m from the fingertips' corners, comes 5-10 mm nearer the face
on the way (measured), which read as a gap that could never open.

With odometry the gap is measured at every control step, on the pose brought forward along
the measured twist. With poses alone the twist is fitted (pose_twist.py) and lags a changing
motion: brought forward, the pose was 10-16 mm off along the normal after the impact, still
4 mm at the level's mean and under 1 mm only after 8 s (B, `none`), which set the level
7.7 mm low, a false gap for the rest of the run. There each pose is compared, at its own
stamp, with the fingertips at that instant instead (`update_sample`): no prediction.
"""

import numpy as np
import pinocchio as pin


class FaceGap:
    """Height of the lowest fingertip above the touched face plane, filtered."""

    def __init__(self, period: float, filter_time: float, settle: float = 0.0,
                 delay: float = 0.0) -> None:
        self.gain = min(1.0, period / filter_time)
        self._delay_steps = round(delay / period)  # updates after the touch left out
        self._settle_steps = max(1, round(settle / period))  # then averaged for the level
        self._count = 0  # updates since the touch (update_sample: poses in the level)
        self._delay, self._settle, self._filter_time = delay, settle, filter_time
        self._touch_time = 0.0  # s, the touch's stamp
        self._sample_time = 0.0  # s, the last pose fed to `update_sample`
        self._point: np.ndarray | None = None  # the tool origin at the touch, target coords
        self._normal: np.ndarray | None = None  # outward, target coordinates
        self._level = 0.0  # the face's height along the normal (the settling mean)
        self.axes = np.zeros((3, 2))  # the face's two axes, target coordinates
        self.gap = 0.0

    @property
    def touched(self) -> bool:
        return self._point is not None

    def _lowest(self, target: pin.SE3, tips: np.ndarray) -> float:
        """The lowest fingertip's height along the normal (tips: (k, 3), world)."""
        local = (tips - target.translation) @ target.rotation  # target coordinates
        return float((local @ self._normal).min())

    def touch(self, target: pin.SE3, tool: pin.SE3, tips: np.ndarray,
              stamp: float = 0.0) -> None:
        """The first contact (at `stamp` s): the lowest fingertip is on the face that faces
        the tool."""
        self._point = target.actInv(tool.translation)
        approach = target.rotation.T @ tool.rotation[:, 0]  # tool x axis, target coordinates
        axis = int(np.argmax(np.abs(approach)))
        self._normal = np.zeros(3)
        self._normal[axis] = -np.sign(approach[axis])  # the face's normal points at the tool
        self._level = self._lowest(target, tips)
        self._count = 0
        self._touch_time = self._sample_time = float(stamp)
        # the face's two axes: the tool's y and z at the touch, in the face plane
        axes = target.rotation.T @ tool.rotation[:, 1:]
        axes -= np.outer(self._normal, self._normal @ axes)
        self.axes = axes / np.linalg.norm(axes, axis=0)
        self.gap = 0.0

    def offset(self, target: pin.SE3, tool: pin.SE3) -> np.ndarray:
        """Where the tool origin is on the face, from the touched point (the face's axes)."""
        if self._point is None:
            return np.zeros(2)
        return self.axes.T @ (target.actInv(tool.translation) - self._point)

    def update(self, target: pin.SE3, tips: np.ndarray) -> float:
        """The filtered gap with the target at `target` and the fingertips at `tips`."""
        if self._point is None:
            return 0.0
        lowest = self._lowest(target, tips)
        if self._count < self._delay_steps + self._settle_steps:  # settling: no gap yet
            self._count += 1
            averaged = self._count - self._delay_steps  # the level: the running mean
            if averaged > 0:
                self._level += (lowest - self._level) / averaged
            return self.gap
        self.gap += self.gain * (lowest - self._level - self.gap)
        return self.gap

    def update_sample(self, target: pin.SE3, tips: np.ndarray, stamp: float) -> float:
        """The filtered gap from one navigation pose `target` and the fingertips `tips` at
        its own stamp (s, after the last one's): the delay, the level's mean and the
        low-pass in time, since poses come at their own rate."""
        if self._point is None:
            return 0.0
        since = stamp - self._touch_time
        if since < self._delay:
            return self.gap
        lowest = self._lowest(target, tips)
        if since < self._delay + self._settle or self._count == 0:  # the level's mean
            self._count += 1
            self._level += (lowest - self._level) / self._count
        else:
            gain = min(1.0, (stamp - self._sample_time) / self._filter_time)
            self.gap += gain * (lowest - self._level - self.gap)
        self._sample_time = stamp
        return self.gap
