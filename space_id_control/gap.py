"""The tip's gap to the face it touched, from relative navigation alone (no force sensor).

At the first contact the tool origin lies on the facing face: that point and the face's
outward normal are kept in target coordinates. Later the gap is the tool origin's height
above that face plane, the plane carried by the target's measured pose; low-passed, since the
pose is noisy (DESIGN.md: 2 mm, 2 mrad under `nominal`). A positive gap means the face has
receded from the tip faster than the tip followed: the controller closes it.
"""

import numpy as np
import pinocchio as pin


class FaceGap:
    """Height of the tool origin above the touched face plane, filtered."""

    def __init__(self, period: float, filter_time: float) -> None:
        self.gain = min(1.0, period / filter_time)
        self._point: np.ndarray | None = None  # target coordinates
        self._normal: np.ndarray | None = None  # outward, target coordinates
        self.axes = np.zeros((3, 2))  # the face's two axes, target coordinates
        self.gap = 0.0

    @property
    def touched(self) -> bool:
        return self._point is not None

    def touch(self, target: pin.SE3, tool: pin.SE3) -> None:
        """The first contact: the tool origin is on the face that faces the tool."""
        self._point = target.actInv(tool.translation)
        approach = target.rotation.T @ tool.rotation[:, 0]  # tool x axis, target coordinates
        axis = int(np.argmax(np.abs(approach)))
        self._normal = np.zeros(3)
        self._normal[axis] = -np.sign(approach[axis])  # the face's normal points at the tool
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

    def update(self, target: pin.SE3, tool: pin.SE3) -> float:
        if self._point is None:
            return 0.0
        height = float(self._normal @ (target.actInv(tool.translation) - self._point))
        self.gap += self.gain * (height - self.gap)
        return self.gap
