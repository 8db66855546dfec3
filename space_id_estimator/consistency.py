"""Physically consistent inertia parameters: the pseudo-inertia must be positive definite
(docs/estimator.md, Equations, E9).

The linear estimate theta_hat (information matrix A) is projected onto the set of real
rigid bodies by minimising (theta(phi) - theta_hat)^T A (theta(phi) - theta_hat) over
pinocchio's log-Cholesky parameters phi, which cover exactly that set.
"""

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

MIN_LOG_SPREAD = float(np.log(1e-3))
# evaluations a projection may take: a wild linear estimate (little excitation yet) makes
# the solver crawl along the thickness floor; 300 evaluations cost about 45 ms and end
# within 0.1 % of the cost 2000 reach, so a solve never stalls a node for long
MAX_EVALUATIONS = 300


def theta_from_log_cholesky(phi: np.ndarray) -> np.ndarray:
    return pin.LogCholeskyParameters(phi).toDynamicParameters()


def log_cholesky_of(theta: np.ndarray) -> np.ndarray:
    """pinocchio's log-Cholesky parameters [alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3] of
    a physical theta (the inverse of theta_from_log_cholesky): the pseudo-inertia J = U U^T,
    U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]
    upper triangular; LinAlgError if theta is no rigid body."""
    matrix = pin.PseudoInertia.FromDynamicParameters(np.asarray(theta, float)).toMatrix()
    flip = np.eye(4)[::-1]
    lower = np.linalg.cholesky(flip @ (0.5 * (matrix + matrix.T)) @ flip)
    upper = flip @ lower @ flip  # J = upper upper^T
    scale = upper[3, 3]
    u = upper / scale
    return np.array([np.log(scale), np.log(u[0, 0]), np.log(u[1, 1]), np.log(u[2, 2]),
                     u[0, 1], u[1, 2], u[0, 2], u[0, 3], u[1, 3], u[2, 3]])


def is_physical(theta: np.ndarray, tol: float = 0.0) -> bool:
    """Pseudo-inertia positive definite (m > 0, triangle inequalities, CoM consistent)."""
    matrix = pin.PseudoInertia.FromDynamicParameters(np.asarray(theta, float)).toMatrix()
    return bool(np.linalg.eigvalsh(0.5 * (matrix + matrix.T))[0] > tol)


def _start(theta: np.ndarray) -> np.ndarray:
    """A log-Cholesky start near theta: the mass and CoM kept, a small solid sphere."""
    mass = max(float(theta[0]), 1e-3)
    com = np.asarray(theta[1:4]) / mass
    spread = 0.3
    phi = np.zeros(10)
    phi[0] = 0.5 * np.log(mass)
    phi[1:4] = np.log(spread)
    phi[7:10] = com
    return phi


def project(theta_hat: np.ndarray, information: np.ndarray,
            max_evaluations: int = MAX_EVALUATIONS) -> tuple[np.ndarray, bool]:
    """Nearest physical parameters to theta_hat in the metric of `information` (possibly
    non-finite or non-physical when theta_hat is far from any body: callers check); a
    smaller evaluation budget gives a rougher (still physical) answer sooner."""
    theta_hat = np.asarray(theta_hat, float)
    try:
        root = np.linalg.cholesky(information + 1e-12 * np.trace(information) * np.eye(10)).T
    except np.linalg.LinAlgError:
        root = np.diag(np.sqrt(np.maximum(np.diag(information), 1e-12)))

    def residual(phi):
        return root @ (theta_from_log_cholesky(phi) - theta_hat)

    def jacobian(phi):
        return root @ pin.LogCholeskyParameters(phi).calculateJacobian()

    # phi = [alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3]: the diagonal of the Cholesky
    # factor of the pseudo-inertia is exp(alpha + d_i); a floor on d_i (a body at least a
    # millimetre thick along each principal axis) keeps the result strictly inside the set
    lower = np.full(10, -np.inf)
    lower[1:4] = MIN_LOG_SPREAD
    phi0 = np.maximum(_start(theta_hat), lower + 1e-9)
    # a wild theta_hat (a stream with no excitation) can send trial steps of exp() to
    # overflow; such a result is not finite or not physical, and the caller refuses it
    with np.errstate(over='ignore', invalid='ignore'):
        sol = least_squares(residual, phi0, jac=jacobian, method='trf',
                            bounds=(lower, np.inf), xtol=1e-14, ftol=1e-14, gtol=1e-14,
                            max_nfev=max_evaluations)
    return theta_from_log_cholesky(sol.x), bool(sol.success)
