"""The paper's damping contact law: the tip as a mass-damper (optionally mass-spring-damper).

`M_e nu' + D_e nu + K_e xi = w` in the tool frame, with nu the tool's body twist and
xi = log6(x_0^-1 x) its displacement from the anchor x_0 (used only when K_e > 0); `w` is
a wrench held over the period (zero in the paper's law; the controller uses it for the
contact-keeping preload and for tangential following). The linear system is discretised
exactly (matrix exponential) and integrated one control period ahead from the measured tip
state; the result is the desired tip motion.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import expm


@dataclass(slots=True)
class TipMotion:
    """Desired tip pose (world), body twist and body acceleration (tool frame)."""

    pose: pin.SE3
    twist: np.ndarray
    acceleration: np.ndarray


class AdmittanceLaw:
    """One-period-ahead solution of the tip's mass-(spring-)damper equation."""

    def __init__(self, mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray,
                 period: float) -> None:
        self.mass = np.asarray(mass, float)
        self.damping = np.asarray(damping, float)
        self.stiffness = np.asarray(stiffness, float)
        self.period = float(period)
        self.has_spring = bool(np.any(self.stiffness))
        m_inv = np.linalg.inv(self.mass)
        # state [xi, nu] augmented with the held input wrench, so it is discretised exactly
        a = np.zeros((18, 18))
        a[:6, 6:12] = np.eye(6)
        a[6:12, :6] = -m_inv @ self.stiffness
        a[6:12, 6:12] = -m_inv @ self.damping
        a[6:12, 12:] = m_inv
        self._transition = expm(a * self.period)[:12]
        self._m_inv = m_inv
        self._input = np.zeros(18)  # [xi, nu, w]: filled in place each step

    def step(self, pose: pin.SE3, twist: np.ndarray, anchor: pin.SE3,
             wrench: np.ndarray | None = None) -> TipMotion:
        """Desired motion one period after the measured `pose` and body `twist`."""
        state = self._input
        if self.has_spring:
            origin = anchor
            state[:6] = pin.log6(anchor.actInv(pose)).vector
        else:  # a pure damper has no anchor: integrate from where the tip is
            origin = pose  # (the displacement stays zero)
        state[6:12] = twist
        state[12:] = 0.0 if wrench is None else wrench
        ahead = self._transition @ state
        xi, nu = ahead[:6], ahead[6:]
        force = state[12:] - self.damping @ nu
        if self.has_spring:
            force -= self.stiffness @ xi
        return TipMotion(origin * pin.exp6(xi), nu, self._m_inv @ force)
