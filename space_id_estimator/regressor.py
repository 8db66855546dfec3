"""Momentum regressors: what each measurement contributes to the momentum balance
(docs/estimator.md, Equations, E2 and E4).

Target spatial momentum about a fixed reference point, world axes, is linear in the ten
inertia parameters theta (pinocchio's order): h_T = Y(oMt, v_T) theta with
Y = X*(oMt) bodyRegressor(0, v_T). bodyRegressor(0, a) is linear in a, so a batch of
twists takes pinocchio's regressors of the six unit twists, combined; X* is pinocchio's
dual action matrix of each placement.
"""

import numpy as np
import pinocchio as pin

_BASIS = np.eye(6)
# pinocchio's body regressors of the unit twists: Y_body(v) = sum_i v_i _UNIT_TWISTS[i]
_UNIT_TWISTS = np.array([pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(e)) for e in _BASIS])
# skew matrices of the unit axes, and the same acting on both halves of a spatial force
_SKEW = np.array([pin.skew(axis) for axis in np.eye(3)])  # (3, 3, 3)
_SPIN = np.zeros((3, 6, 6))
_SPIN[:, :3, :3] = _SPIN[:, 3:, 3:] = _SKEW


def skews(vectors: np.ndarray) -> np.ndarray:
    """(n, 3, 3) pinocchio's skew matrices of n 3-vectors, in one go."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    out = np.zeros((len(vectors), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -z, y, -x
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = z, -y, x
    return out


def dual_actions(positions: np.ndarray, quaternions: np.ndarray) -> np.ndarray:
    """(n, 6, 6) pinocchio's dual action matrices of n placements [p, x y z w]."""
    placements = np.hstack([positions, quaternions])
    return np.array([pin.XYZQUATToSE3(x).toDualActionMatrix() for x in placements])


def momentum_regressors(duals: np.ndarray, body_twists: np.ndarray) -> np.ndarray:
    """(n, 6, 10) regressors of n samples (dual action matrices, body twists)."""
    body = np.einsum('ni,iak->nak', body_twists, _UNIT_TWISTS)
    return duals @ body


def noise_bases(duals: np.ndarray, body_twists: np.ndarray) -> np.ndarray:
    """(n, 12, 6, 10): first-order change of each regressor per unit of each noise
    component of the relative-navigation measurement, in the order of its covariance:
    position (world), attitude (small rotation in the target frame), linear and angular
    body twist."""
    body = np.einsum('ni,iak->nak', body_twists, _UNIT_TWISTS)  # (n, 6, 10)
    world = duals @ body
    n = len(body_twists)
    out = np.zeros((n, 12, 6, 10))
    duals = duals[:, None]  # broadcast over the noise components
    # moving the frame by dp adds dp x (linear momentum) to the angular part
    out[:, :3, 3:] = _SKEW[None] @ world[:, None, :3]
    # rotating it by a small dphi (body frame) rotates the body momentum
    out[:, 3:6] = duals @ (_SPIN[None] @ body[:, None])
    out[:, 6:] = duals @ _UNIT_TWISTS[None]
    return out

