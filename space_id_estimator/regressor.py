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


# constant pieces of the noise basis: skew matrices of the unit axes, the same acting on
# both halves of a spatial force, and the body regressors of unit twists
_SKEW = np.array([pin.skew(axis) for axis in np.eye(3)])  # (3, 3, 3)
_SPIN = np.zeros((3, 6, 6))
_SPIN[:, :3, :3] = _SPIN[:, 3:, 3:] = _SKEW
_UNIT_TWISTS = np.array([pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(e)) for e in _BASIS])


def noise_basis(placement: pin.SE3, body_twist: np.ndarray) -> np.ndarray:
    """(12, 6, 10): first-order change of the regressor per unit of each noise component of
    the relative-navigation measurement, in the order of its covariance: position (world),
    attitude (small rotation in the target frame), linear and angular body twist."""
    body = pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(body_twist))
    dual = placement.toDualActionMatrix()
    out = np.zeros((12, 6, body.shape[1]))
    # moving the frame by dp adds dp x (linear momentum) to the angular part
    out[:3, 3:] = np.einsum('jab,bk->jak', _SKEW, (dual @ body)[:3])
    # rotating it by a small dphi (body frame) rotates the body momentum
    out[3:6] = np.einsum('ab,jbc,ck->jak', dual, _SPIN, body)
    out[6:] = np.einsum('ab,jbk->jak', dual, _UNIT_TWISTS)
    return out
