"""The identification manoeuvre: where on the touched face the tip should be, and how fast.

`sweep` slides the tip over the face along a figure-eight about the point it touched,
o(tau) = a s(tau) (sin w tau, sin(2 w tau) / 2), with s a smooth ramp up and down, so the
momentum the contact exchanges passes at a lever from the centre of mass in both face
directions: torque about both tilt axes, angular momentum that informs the inertia. The
face offsets are in the face's axes (FaceGap's); the controller tracks them relative to the
face's own motion.
"""

import numpy as np

from space_id_common.scenario import ManoeuvreSpec


def _smoothstep(x: float) -> tuple[float, float]:
    """s(x) = 3x^2 - 2x^3 on [0, 1] and its derivative."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x), 6 * x * (1 - x)


class Sweep:
    """Desired face offset and its rate, as functions of the time since the first contact."""

    def __init__(self, spec: ManoeuvreSpec) -> None:
        self.spec = spec
        self.omega = 2 * np.pi / spec.period
        self.length = spec.cycles * spec.period

    def active(self, since_contact: float) -> bool:
        tau = since_contact - self.spec.start
        return 0.0 <= tau <= self.length

    def reference(self, since_contact: float) -> tuple[np.ndarray, np.ndarray]:
        """Offset (m) and its rate (m/s) in the face's two axes; zero outside the sweep."""
        spec, w = self.spec, self.omega
        tau = since_contact - spec.start
        if not 0.0 <= tau <= self.length:
            return np.zeros(2), np.zeros(2)
        up, d_up = _smoothstep(tau / spec.ramp)
        down, d_down = _smoothstep((self.length - tau) / spec.ramp)
        envelope = up * down
        d_envelope = (d_up * down - up * d_down) / spec.ramp
        shape = np.array([np.sin(w * tau), 0.5 * np.sin(2 * w * tau)])
        d_shape = w * np.array([np.cos(w * tau), np.cos(2 * w * tau)])
        a = spec.amplitude
        return a * envelope * shape, a * (d_envelope * shape + envelope * d_shape)
