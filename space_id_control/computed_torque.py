"""Computed torque on the whole floating system (base 6 + arm 6).

tau = M(q) (a_d + K_d (v_d - v) + K_p (q_d - q)) + h(q, v), the configuration error taken
on the Lie group (pin.difference), evaluated with one RNEA call (M a + h).
"""

import numpy as np
import pinocchio as pin


def computed_torque(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                    q_des: np.ndarray, v_des: np.ndarray, a_des: np.ndarray, kp: float,
                    kd: float) -> np.ndarray:
    """Generalized forces [base wrench in base_link, arm torques] tracking (q, v, a)_des."""
    error = pin.difference(model, q, q_des)
    command = a_des + kd * (v_des - v) + kp * error
    return pin.rnea(model, data, q, v, command).copy()
