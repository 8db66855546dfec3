"""Momentum regressors: what each measurement contributes to the momentum balance.

Target spatial momentum about a fixed reference point, world axes, is linear in the ten
inertia parameters theta (pinocchio's order): h_T = Y(oMt, v_T) theta with
Y = X*(oMt) bodyRegressor(0, v_T). Robot momentum and base-wrench impulse are known from
the robot's own measurements.
"""

import numpy as np
import pinocchio as pin

_BASIS = np.eye(6)


def momentum_regressor(placement: pin.SE3, body_twist: np.ndarray) -> np.ndarray:
    """(6, 10) regressor of the target momentum about the frame `placement` is given in."""
    body = pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(body_twist))
    return placement.toDualActionMatrix() @ body


def regressor_basis(placement: pin.SE3) -> np.ndarray:
    """(6, 6, 10): the regressor is linear in the twist, Y(v) = sum_i v_i basis[i]; used to
    propagate twist noise into the regressor (bias compensation)."""
    dual = placement.toDualActionMatrix()
    return np.array([dual @ pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(e))
                     for e in _BASIS])
