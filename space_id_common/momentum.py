"""Spatial momenta about the world origin in world axes, the quantities the method conserves."""

import numpy as np
import pinocchio as pin


def shift_to_origin(momentum_about_point: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Move the angular part of a [linear, angular] momentum (or wrench) from `point` to the
    origin: angular + point x linear (pin.skew: np.cross costs ~40 us on 3-vectors)."""
    linear = momentum_about_point[:3]
    return np.concatenate([linear, momentum_about_point[3:] + pin.skew(np.asarray(point,
                                                                                  float))
                           @ linear])


def robot_momentum(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Robot [linear, angular] momentum about the world origin (centroidal, then shifted)."""
    centroidal = pin.computeCentroidalMomentum(model, data, q, v)
    return shift_to_origin(centroidal.vector, data.com[0])


def rigid_body_momentum(
    placement: pin.SE3, inertia: pin.Inertia, body_twist: np.ndarray
) -> np.ndarray:
    """[linear, angular] momentum about the world origin of a body with the given body twist."""
    return placement.act(inertia * pin.Motion(body_twist)).vector

