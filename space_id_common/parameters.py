"""The ten inertia parameters: names, order, units and the two forms everything uses.

`theta` is what the method estimates (docs/design.md, pinocchio's order): the dynamic
parameters about the target frame origin, [m, m c, I_o (xx, xy, yy, xz, yz, zz)].
The *physical* form is what is published and reported: [m, c, I_c (same order)], the
inertia about the centre of mass. Estimator, reports, plots, experiments and JSON all take
names, order and units from the table here.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

N_PARAMETERS = 10


@dataclass(frozen=True)
class Parameter:
    key: str  # JSON and report key
    label: str  # short label for tables and plots
    unit: str
    group: str  # mass | com | inertia


PHYSICAL = (
    Parameter('mass', 'm', 'kg', 'mass'),
    Parameter('com_x', 'c_x', 'm', 'com'),
    Parameter('com_y', 'c_y', 'm', 'com'),
    Parameter('com_z', 'c_z', 'm', 'com'),
    Parameter('inertia_xx', 'I_xx', 'kg m2', 'inertia'),
    Parameter('inertia_xy', 'I_xy', 'kg m2', 'inertia'),
    Parameter('inertia_yy', 'I_yy', 'kg m2', 'inertia'),
    Parameter('inertia_xz', 'I_xz', 'kg m2', 'inertia'),
    Parameter('inertia_yz', 'I_yz', 'kg m2', 'inertia'),
    Parameter('inertia_zz', 'I_zz', 'kg m2', 'inertia'),
)
KEYS = tuple(p.key for p in PHYSICAL)
LABELS = tuple(p.label for p in PHYSICAL)
UNITS = tuple(p.unit for p in PHYSICAL)
# geometry_msgs/Inertia's fields, in its order, and where each is in PHYSICAL: the order of
# the covariance the estimator publishes beside target/inertia
INERTIA_FIELDS = ('m', 'com.x', 'com.y', 'com.z', 'ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')
INERTIA_FIELD_INDEX = np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9])
GROUPS = ('mass', 'com', 'inertia')
GROUP_INDEX = {g: np.array([k for k, p in enumerate(PHYSICAL) if p.group == g])
               for g in GROUPS}
# the (row, column) of each inertia component in the 3 x 3 matrix
_INERTIA_INDEX = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def inertia_vector(matrix: np.ndarray) -> np.ndarray:
    """(xx, xy, yy, xz, yz, zz) of a symmetric 3 x 3 inertia."""
    m = np.asarray(matrix, float)
    return np.array([m[i, j] for i, j in _INERTIA_INDEX])


def inertia_matrix(vector: np.ndarray) -> np.ndarray:
    """The symmetric 3 x 3 inertia of (xx, xy, yy, xz, yz, zz)."""
    out = np.zeros((3, 3))
    for value, (i, j) in zip(vector, _INERTIA_INDEX, strict=True):
        out[i, j] = out[j, i] = value
    return out


def physical_vector(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """[m, c, I_c] of a body given by mass, CoM and inertia about the CoM."""
    return np.concatenate([[float(mass)], np.asarray(com, float), inertia_vector(inertia_com)])


def theta_of(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """theta (about the frame origin) of a body given by mass, CoM and inertia about it."""
    return pin.Inertia(float(mass), np.asarray(com, float),
                       np.asarray(inertia_com, float)).toDynamicParameters()


def physical_parameters(theta: np.ndarray) -> np.ndarray:
    """[m, c, I_c] from theta."""
    theta = np.asarray(theta, float)
    mass, h = theta[0], theta[1:4]
    shift = (h @ h) * np.eye(3) - np.outer(h, h)
    return np.concatenate([[mass], h / mass,
                           theta[4:] - inertia_vector(shift) / mass])


def physical_jacobian(theta: np.ndarray) -> np.ndarray:
    """d physical_parameters / d theta (10 x 10), exact."""
    theta = np.asarray(theta, float)
    mass, h = theta[0], theta[1:4]
    jac = np.zeros((N_PARAMETERS, N_PARAMETERS))
    jac[0, 0] = 1.0
    jac[1:4, 0] = -h / mass**2
    jac[1:4, 1:4] = np.eye(3) / mass
    shift = (h @ h) * np.eye(3) - np.outer(h, h)
    jac[4:, 0] = inertia_vector(shift) / mass**2
    for k in range(3):
        unit = np.zeros(3)
        unit[k] = 1.0
        d_shift = 2.0 * h[k] * np.eye(3) - np.outer(unit, h) - np.outer(h, unit)
        jac[4:, 1 + k] = -inertia_vector(d_shift) / mass
    jac[4:, 4:] = np.eye(6)
    return jac


def physical_covariance(theta: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Covariance of physical_parameters (first-order propagation of that of theta)."""
    theta = np.asarray(theta, float)
    if theta[0] <= 0 or not np.all(np.isfinite(covariance)):
        return np.full((N_PARAMETERS, N_PARAMETERS), np.inf)
    jac = physical_jacobian(theta)
    return jac @ covariance @ jac.T


def physical_std(theta: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Standard deviations of physical_parameters."""
    return np.sqrt(np.maximum(np.diag(physical_covariance(theta, covariance)), 0.0))


def principal_moments_std(inertia: np.ndarray,
                          covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The principal moments of an inertia vector (xx, xy, yy, xz, yz, zz), ascending, and
    their standard deviations from the vector's 6 x 6 covariance (first order: a moment
    with unit axis u moves by u^T dI u)."""
    moments, axes = np.linalg.eigh(inertia_matrix(inertia))
    gradient = np.array([inertia_vector(np.outer(u, u) * (2.0 - np.eye(3))) for u in axes.T])
    variance = np.einsum('ij,jk,ik->i', gradient, covariance, gradient)
    return moments, np.sqrt(np.maximum(variance, 0.0))
