"""The target satellite as a free rigid body: pinocchio model and state conversions."""

import numpy as np
import pinocchio as pin


def target_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> pin.Inertia:
    """Spatial inertia about the target frame origin from mass, CoM and inertia about the CoM."""
    return pin.Inertia(float(mass), np.asarray(com, float), np.asarray(inertia_com, float))


def build_target_model(inertia: pin.Inertia) -> pin.Model:
    """A one-body pinocchio model: a free-flyer joint whose frame is the target frame."""
    model = pin.Model()
    model.name = 'target'
    model.gravity = pin.Motion.Zero()
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), 'target')
    model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
    model.addBodyFrame('target', joint, pin.SE3.Identity(), 0)
    return model


def body_twist_from_world(
    rotation: np.ndarray, com: np.ndarray, com_velocity: np.ndarray, angular_velocity: np.ndarray
) -> np.ndarray:
    """Body twist [v, w] of the target frame origin, given CoM velocity and w in world axes."""
    w_world = np.asarray(angular_velocity, float)
    origin_velocity = np.asarray(com_velocity, float) - np.cross(w_world, rotation @ com)
    return np.concatenate([rotation.T @ origin_velocity, rotation.T @ w_world])


def configuration(position: np.ndarray, quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Free-flyer configuration [p, qx, qy, qz, qw] (pinocchio's order, like ROS)."""
    quat = np.asarray(quaternion_xyzw, float)
    return np.concatenate([np.asarray(position, float), quat / np.linalg.norm(quat)])
