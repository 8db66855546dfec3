"""Differential inverse kinematics of the arm with the base held, and its safety limits."""

import math

import numpy as np
from scipy.linalg import lapack


class ArmLimitError(RuntimeError):
    """The arm cannot follow: a joint limit or a singularity is reached."""


def damped_pseudo_inverse(jacobian: np.ndarray, threshold: float = 0.05,
                          damping: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Damped least-squares inverse J^T (J J^T + lambda^2 I)^-1 and the singular values
    (largest first); lambda grows from 0 as the smallest falls below `threshold`
    (Nakamura-Hanafusa)."""
    # LAPACK directly: numpy's wrapper costs as much as the 6x6 decomposition itself
    u, s, vt, info = lapack.dgesdd(jacobian, full_matrices=False)
    if info != 0:
        raise np.linalg.LinAlgError(f'SVD of the arm Jacobian did not converge (info {info})')
    smallest = float(s[-1])
    lam2 = damping**2 * (1.0 - (smallest / threshold) ** 2) if smallest < threshold else 0.0
    inverse = (vt.T * (s / (s**2 + lam2))) @ u.T
    return inverse, s


def as_slice(index: np.ndarray) -> slice | np.ndarray:
    """The same entries as a slice when `index` is a run of consecutive integers (a slice
    reads or writes a short vector in a fraction of an index array's time), else `index`."""
    index = np.asarray(index)
    if index.ndim == 1 and index.size and np.array_equal(index, np.arange(index[0],
                                                                          index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def norm3(vector: np.ndarray) -> float:
    """Euclidean norm of a short vector (np.linalg.norm costs 2.5x more on 3-vectors, and
    the controller takes several per step)."""
    return math.sqrt(float(vector.dot(vector)))


def check_arm(joints: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float,
              smallest_singular: float, min_singular: float, names: tuple[str, ...],
              stamp: float) -> None:
    """Raise ArmLimitError naming the joint (or the singularity) that ends the run."""
    low = joints < lower + margin
    high = joints > upper - margin
    out = low | high
    for i in np.flatnonzero(out) if out.any() else ():
        bound = lower[i] if low[i] else upper[i]
        raise ArmLimitError(
            f'{names[i]} at {joints[i]:.3f} rad reached its limit {bound:.3f} rad '
            f'(margin {margin} rad) at t = {stamp:.3f} s: the target drives the arm out of '
            'its workspace')
    if smallest_singular < min_singular:
        raise ArmLimitError(
            f'arm near a singularity at t = {stamp:.3f} s (smallest singular value of the '
            f'tool Jacobian {smallest_singular:.4f} < {min_singular}): the target drives the '
            'arm out of its workspace')
