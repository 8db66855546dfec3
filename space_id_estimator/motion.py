"""The target's rigid-body motion fitted jointly with its inertia: identification from the
navigation's poses, with or without a twist (docs/estimator.md, Equations, E11-E14).

The momentum balance gives the target's momentum at the robot's rates up to a constant,
h(t) = H + c K(t) + L(t) (rows.py, E2); with the inertia parameters it gives the target's
body twist v = I(theta)^-1 X*(M)^-1 h, whose integral is the target's pose M. The unknowns
are theta, the logarithms of the sensor scales where they are estimated, and at every
navigation sample k the target's pose M_k, each source's constant H_a,k, which walks
between samples with the noise integrated into K_a, and the error n_k of the robot's
measured state there (E11: one error enters the twist, both intervals and both sources at
the sample; as white noise beside each it would bias theta, errors in the variables). The
residuals, each whitened by its noise:

- (E11) pose: M_k against the measured pose (position in world axes, attitude in the
  target frame, the navigation's sigma);
- (E12) motion: the pose at k + 1 against M_k integrated over the knots between the two
  stamps (midpoint rule on SE(3), rows at `knot_step`) with h of the reference source;
- walk: H_a,k+1 - H_a,k, each source's walk covariance over the interval;
- state: n_k against the robot's state sigmas;
- fusion: the two sources' momenta at each sample, each with its n_k share, agree;
- twist: a measured body twist against the model's, where the navigation has one.

A navigation faster than one sample per `pose_step` is merged to one (E14, `merged`).

A sparse Levenberg-Marquardt solves it (scipy's sparse LU on the column-scaled normal
equations, the states in their order and theta last: a banded factor; the motion
residuals' derivatives by finite differences, every interval at once); the information of
theta is the Schur complement of the Gauss-Newton matrix (E13), and a theta that is no
rigid body is projected onto one in that metric, as the momentum rows' is (E9).
"""

from collections import Counter
from dataclasses import fields, replace

import numpy as np
import pinocchio as pin
from scipy import sparse
from scipy.sparse.linalg import splu

from space_id_common.robot import RobotModel
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.estimator import (
    Estimate,
    EstimatorConfig,
    RowSetup,
    StreamEstimator,
    error_bounds,
    estimate_of,
)
from space_id_estimator.regressor import dual_actions, momentum_regressors, skews
from space_id_estimator.rows import RowBatch

N_THETA = 10
POSE_FLOOR = (1e-6, 1e-6)  # m, rad: the least pose sigma assumed (a noise-free stream)
MOTION_FLOOR = (1e-6, 1e-6)  # m, rad per interval: the integration's own error
WALK_FLOOR = 1e-6  # N s per sqrt(s): the least walk of each H
FUSION_FLOOR = 1e-4  # N s, N m s: the least disagreement of the two sources' momenta
NOISE_FLOOR = 1e-9  # m, m/s, rad/s: the least sigma of a robot-state error
TWIST_FLOOR = (1e-6, 1e-6)
MAX_ITERATIONS = 40
# where the rough body's fit is no good fit, a cold start also tries bodies of its mass and
# CoM with isotropic inertias of these gyration radii (m), each fitted for START_ITERATIONS,
# and keeps the least cost: from an inertia larger than the target's the fit can run off
# towards an infinite one (where the twist no longer depends on it: a flat valley of the
# cost), from a smaller one it comes back (docs/estimator.md, "Start"); three radii a factor
# of three apart cover bodies of gyration radius 0.1 to 6 m
START_RADII = (0.1, 0.3, 1.0)
START_ITERATIONS = 8
# a good fit's chi2 per degree of freedom is below this; a warm-started fit that is no good
# fit is tried again from a cold start
RESTART_CHI2 = 2.0
# a warm-started fit is also compared with a cold start whenever its samples have grown this
# many times since the last comparison: a first fit of a few seconds can find a wrong basin
# that stays a good fit as the run goes on (docs/estimator.md, "Start"); with the window
# sliding, the samples stop growing, and so do the comparisons
CHECK_GROWTH = 2.0
# the motion residuals' sigmas take the target's least principal moment as at least the largest
# over this: at a body on the edge of the rigid bodies (a least moment near zero) the sigma of
# the rotation would grow without bound and leave the rotation free, a fit that looks good
# because it no longer has to explain the attitude, and the weights at its estimate keep it
# there (docs/estimator.md, "Motion weights")
MOMENT_SPREAD = 10.0
SCATTER_RATIO = 4.0  # a merged cell's twists scattered this much more than their sigma
FD_STEP = 1e-6  # of the unknowns, in their units: a forward difference


_EYE3 = np.eye(3)


def _exp3(w: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of n rotation vectors."""
    theta = np.linalg.norm(w, axis=1)
    k = skews(w)
    small = theta < 1e-8
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    return _EYE3 + a[:, None, None] * k + b[:, None, None] * (k @ k)


def _log3(r: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors of (..., 3, 3) rotation matrices (angles below pi)."""
    if r.ndim != 3:
        return _log3(r.reshape(-1, 3, 3)).reshape(r.shape[:-1])
    cos = np.clip(0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    vee = 0.5 * np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0],
                          r[:, 1, 0] - r[:, 0, 1]], axis=1)
    small = theta < 1e-6
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / np.sin(np.where(small, 1.0, theta)))
    return factor[:, None] * vee


def _left_jacobian(w: np.ndarray) -> np.ndarray:
    """(n, 3, 3) V(w): the translation of exp6 of a body twist [v, w] is V(w) v."""
    theta = np.linalg.norm(w, axis=1)
    k = skews(w)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    return _EYE3 + b[:, None, None] * k + c[:, None, None] * (k @ k)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays (np.cross's checks cost more than it)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _advance(r, p, v, dt):
    """Poses (r, p) moved by body twists v over dt: M exp6(v dt) (Rodrigues' rotation,
    its translation V(w) u by cross products)."""
    w = v[:, 3:] * dt[:, None]
    u = v[:, :3] * dt[:, None]
    th2 = np.einsum('na,na->n', w, w)
    theta = np.sqrt(th2)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    sin, cos = np.sin(t), np.cos(t)
    a = np.where(small, 1.0 - th2 / 6.0, sin / t)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - cos) / t**2)
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (t - sin) / t**3)
    k = skews(w)
    # K^2 = w w^T - |w|^2 I
    rotation = (1.0 - b * th2)[:, None, None] * _EYE3 + a[:, None, None] * k + \
        b[:, None, None] * (w[:, :, None] * w[:, None, :])
    wu = _cross(w, u)
    step = u + b[:, None] * wu + c[:, None] * _cross(w, wu)
    return r @ rotation, p + (r @ step[:, :, None])[:, :, 0]


def _body_twist(inverse_inertia, r, p, h):
    """The body twist of n poses (r, p about c0) of momenta h (world axes about c0);
    inverse_inertia (6, 6), or (P, 6, 6) for P groups of n / P consecutive poses."""
    rt = np.swapaxes(r, 1, 2)
    force = (rt @ h[:, :3, None])[:, :, 0]
    torque = (rt @ (h[:, 3:] - _cross(p, h[:, :3]))[:, :, None])[:, :, 0]
    body = np.concatenate([force, torque], axis=1)
    if inverse_inertia.ndim == 3:
        groups = len(inverse_inertia)
        body = body.reshape(groups, -1, 6) @ np.swapaxes(inverse_inertia, 1, 2)
        return body.reshape(-1, 6)
    return body @ inverse_inertia.T


def _bump(x: np.ndarray, index, step: float) -> np.ndarray:
    """A copy of x with `step` added at `index`."""
    out = x.copy()
    out[index] += step
    return out


def _central(function, step: float = FD_STEP) -> np.ndarray:
    """The derivative of function(e) at e = 0 by a central difference."""
    return (function(step) - function(-step)) / (2.0 * step)


def _scaled_normal(jac: sparse.spmatrix) -> tuple[np.ndarray, sparse.csc_matrix]:
    """(column scales, the normal equations of the columns scaled to unit norm): the
    unknowns' units differ by orders of magnitude, and the normal equations would lose the
    step's precision otherwise. An unknown no residual sees (an interval left free by a
    gap at both ends) gets a unit diagonal: it stays where it is, the rest is solvable."""
    norms = np.sqrt(np.asarray(jac.multiply(jac).sum(axis=0)).ravel())
    unseen = norms == 0.0
    scale = 1.0 / np.where(unseen, 1.0, norms)
    scaled = jac @ sparse.diags(scale)
    normal = (scaled.T @ scaled).tocsc()
    if unseen.any():
        normal = (normal + sparse.diags(unseen.astype(float))).tocsc()
    return scale, normal


def _factor(matrix: sparse.spmatrix, head: int):
    """A solve of the (positive definite) normal equations whose first `head` unknowns are
    the global ones: the samples' states first, in their order, the global ones last, no
    pivoting, so the chain of samples keeps the factor banded (a fill-reducing ordering
    with pivoting filled it forty-fold); one step of iterative refinement."""
    size = matrix.shape[0]
    order = np.r_[head:size, :head]
    permuted = sparse.csc_matrix(matrix)[order][:, order].tocsc()
    lu = splu(permuted, permc_spec='NATURAL', diag_pivot_thresh=0.0,
              options={'SymmetricMode': True})

    def solve(b: np.ndarray) -> np.ndarray:
        rhs = np.asfortranarray(b[order])
        x = lu.solve(rhs)
        x += lu.solve(np.asfortranarray(rhs - permuted @ x))
        out = np.empty_like(x)
        out[order] = x
        return out
    return solve


class Prior:
    """A Gaussian prior on the first unknowns of a problem (theta, the scales, the first
    sample's state), as residuals root (x - x0) + offset: what marginalised samples left."""

    def __init__(self, x0: np.ndarray, root: np.ndarray, offset: np.ndarray) -> None:
        self.x0, self.root, self.offset = x0, root, offset

    @classmethod
    def of(cls, x0: np.ndarray, information: np.ndarray, eta: np.ndarray) -> 'Prior':
        """The prior of cost (x - x0)^T info (x - x0) + 2 eta^T (x - x0) (+ a constant)."""
        values, vectors = np.linalg.eigh(information)
        values = np.maximum(values, 1e-12 * max(values[-1], 1e-300))
        root = (vectors * np.sqrt(values)).T  # root^T root = information
        offset = (vectors.T @ eta) / np.sqrt(values)  # root^-T eta
        return cls(np.array(x0, float), root, offset)

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self.root @ (x - self.x0) + self.offset


class MotionProblem:
    """The residuals of E11-E12 over a run's navigation samples and knots, and their
    sparse Jacobian; `fit` finds the maximum a posteriori."""

    def __init__(self, rows: RowBatch, c0: np.ndarray, pose_sigma: np.ndarray,
                 twist_sigma: np.ndarray, state_sigma: np.ndarray,
                 estimate_scale: bool, prior: Prior | None = None) -> None:
        self.c0 = np.asarray(c0, float)
        self.prior = prior
        self.last_jacobian: tuple | None = None  # (z, its Jacobian) of the last iteration
        measured = np.flatnonzero(rows.measured)
        self.n = n = len(measured)
        self.s = s = rows.impulse.shape[1]
        self.ns = s if estimate_scale else 0
        self.head = N_THETA + self.ns
        # per sample: pose perturbation, each H, the error of the robot's measured state
        # there (base position, base twist, joint rates: rows.state_map's columns)
        maps = rows.state_map[measured]  # (n, s, 6, STATE)
        self.width = 6 + 6 * s + maps.shape[-1]
        self.noise_at = 6 + 6 * s  # the column of that error in a sample's state
        self.maps = maps
        self.size = self.head + n * self.width
        self.stamp = rows.stamp[measured]
        pose = rows.pose[measured]
        self.position = pose[:, :3] - self.c0
        self.rotation = np.array([pin.Quaternion(q).normalized().matrix()
                                  for q in pose[:, 3:7]])
        self.pose_weight = 1.0 / np.maximum(pose_sigma, np.tile(np.repeat(POSE_FLOOR, 3),
                                                                 (n, 1)))
        self.impulse = rows.impulse[measured]
        self.rest = rows.rest[measured]
        self.has_twist = rows.has_twist[measured]
        self.twist = rows.twist[measured]
        self.twist_weight = 1.0 / np.maximum(twist_sigma, np.repeat(TWIST_FLOOR, 3))[
            self.has_twist]
        # the knots of each interval k -> k + 1 (padded with zero steps)
        counts = np.diff(measured)
        steps = int(counts.max()) if n > 1 else 0
        self.steps = steps
        index = measured[:-1, None] + np.minimum(np.arange(steps + 1)[None], counts[:, None])
        self.knot_end = np.arange(steps + 1)[None] >= counts[:, None]  # the next sample's
        self.knot_time = rows.stamp[index]  # (n - 1, steps + 1)
        self.knot_impulse = rows.impulse[index, 0]  # the reference source's
        self.knot_rest = rows.rest[index, 0]
        # each H's walk over the interval (summed over its knots) and whether it broke
        cumulative = np.cumsum(rows.walk, axis=0)
        walk = cumulative[measured[1:]] - cumulative[measured[:-1]]
        broken = np.zeros((len(rows), s), bool)
        broken[:] = rows.broken
        breaks = np.cumsum(broken, axis=0)
        self.broken = (breaks[measured[1:]] - breaks[measured[:-1]]) > 0
        dt = np.diff(self.stamp)
        floor = (WALK_FLOOR**2) * dt[:, None, None, None] * np.eye(6)
        self.walk_root = np.linalg.inv(np.linalg.cholesky(walk + floor))  # (n-1, s, 6, 6)
        self.walk = walk
        self.dt = dt
        # the robot-state noise: an unknown at each sample (E12: the same error enters
        # the twist, both intervals of the sample and both sources' momenta there), white
        # noise at the knots between samples (averaged into the motion residual's sigma)
        variance = np.asarray(state_sigma, float) ** 2
        self.noise_weight = 1.0 / np.maximum(np.sqrt(variance), NOISE_FLOOR)
        self.state_cov = np.einsum('nai,i,nbi->ab', maps[:, 0], variance, maps[:, 0]) / n
        # two sources agree at each sample to a floor (the robot-state noise both share
        # is an unknown: it is what is left)
        self.fused = s == 2
        self.fusion_weight = 1.0 / FUSION_FLOOR
        self._residuals: int | None = None  # how many residuals there are (fixed)
        self.motion_weight = np.tile(1.0 / np.repeat(MOTION_FLOOR, 3), (max(n - 1, 0), 1))

    # ------------------------------------------------------------------ unknowns
    def split(self, z: np.ndarray):
        """(theta, scales, pose perturbations (n, 6), H (n, s, 6), the errors of the robot's
        measured state (n, STATE)) of the unknowns z."""
        theta, scales = z[:N_THETA], z[N_THETA:self.head]
        states = z[self.head:].reshape(self.n, self.width)
        return (theta, scales, states[:, :6],
                states[:, 6:self.noise_at].reshape(self.n, self.s, 6), states[:, self.noise_at:])

    def scales_of(self, scales: np.ndarray) -> np.ndarray:
        return np.exp(scales) if self.ns else np.ones(self.s)

    def poses(self, xi: np.ndarray, part=slice(None)):
        """The poses of the perturbations of the samples `part`: position + dp (world),
        attitude exp(dr) after."""
        return self.rotation[part] @ _exp3(xi[:, 3:]), self.position[part] + xi[:, :3]

    def set_motion_weights(self, theta: np.ndarray) -> None:
        """The motion residuals' sigmas at theta: the H walk over an interval and the
        robot-state noise at the knots inside it, integrated to a pose error (E12); the least
        principal moment held to at least MOMENT_SPREAD's share of the largest."""
        mass = max(float(theta[0]), 1e-9)
        inertia = pin.Inertia.FromDynamicParameters(theta).inertia
        moments = np.linalg.eigvalsh(inertia)
        least = max(float(moments[0]), float(moments[-1]) / MOMENT_SPREAD, 1e-9 * mass)
        q = self.walk[:, 0]
        dt = self.dt
        state_cov = self.state_cov
        knots = np.maximum(self.steps, 1)
        linear = (dt**2 / 3.0) * np.trace(q[:, :3, :3], axis1=1, axis2=2) / 3.0 / mass**2
        angular = (dt**2 / 3.0) * np.trace(q[:, 3:, 3:], axis1=1, axis2=2) / 3.0 / least**2
        linear += dt**2 / knots * np.trace(state_cov[:3, :3]) / 3.0 / mass**2
        angular += dt**2 / knots * np.trace(state_cov[3:, 3:]) / 3.0 / least**2
        sigma = np.stack([np.sqrt(linear + MOTION_FLOOR[0]**2),
                          np.sqrt(angular + MOTION_FLOOR[1]**2)], axis=1)
        # where the reference source's chain broke (a gap: its impulse unknown there) the
        # interval leaves the motion free, as the walk residual leaves H free
        self.motion_weight = np.where(self.broken[:, :1], 0.0, 1.0 / np.repeat(sigma, 3, axis=1))

    def theta(self, z: np.ndarray) -> np.ndarray:
        """The inertia parameters of the unknowns z."""
        return z[:N_THETA].copy()

    def _inverse_inertia(self, theta: np.ndarray) -> np.ndarray:
        return np.linalg.inv(pin.Inertia.FromDynamicParameters(theta).matrix())

    # ------------------------------------------------------------------ residuals
    def _propagate(self, inverse, scale0, r, p, h0, e0, e1):
        """The poses at k + 1 of intervals integrated from (r, p) at k with the reference
        source's constants h0 and the errors of its momentum at both ends e0, e1, P variants
        at once: inverse (P, 6, 6) spatial inertias, scale0 (P,), r (P, m, 3, 3),
        p (P, m, 3), h0, e0, e1 (P, m, 6)."""
        count, m = h0.shape[:2]
        end = self.knot_end[None, :, :, None]
        momentum = (h0[:, :, None] + scale0[:, None, None, None] * self.knot_impulse[None]
                    + self.knot_rest[None] + np.where(end, e1[:, :, None], 0.0))
        momentum[:, :, 0] += e0
        momentum = momentum.reshape(count * m, self.steps + 1, 6)
        r, p = r.reshape(count * m, 3, 3), p.reshape(count * m, 3)
        steps = np.tile(np.diff(self.knot_time, axis=1), (count, 1))
        for j in range(self.steps):
            dt = steps[:, j]
            mid = 0.5 * (momentum[:, j] + momentum[:, j + 1])
            v1 = _body_twist(inverse, r, p, momentum[:, j])
            rh, ph = _advance(r, p, v1, 0.5 * dt)
            v2 = _body_twist(inverse, rh, ph, mid)
            r, p = _advance(r, p, v2, dt)
        return r.reshape(count, m, 3, 3), p.reshape(count, m, 3)

    def _mismatch(self, rp, pp, r1, p1):
        """The whitened motion residuals of propagated poses against the next ones."""
        error = np.concatenate([pp - p1, _log3(np.swapaxes(r1, -1, -2) @ rp)], axis=-1)
        return error * self.motion_weight

    def _errors(self, noise, source: int = 0):
        """(n, 6) the error of a source's momentum at each sample of the robot-state errors
        noise (n, STATE)."""
        return np.einsum('nai,ni->na', self.maps[:, source], noise)

    def _motion(self, theta, scales, xi, h, noise):
        r, p = self.poses(xi)
        e = self._errors(noise)
        rp, pp = self._propagate(self._inverse_inertia(theta)[None],
                                 self.scales_of(scales)[:1], r[None, :-1], p[None, :-1],
                                 h[None, :-1, 0], e[None, :-1], e[None, 1:])
        return self._mismatch(rp[0], pp[0], r[1:], p[1:])

    def _motion_jacobian(self, theta, scales, xi, h, noise) -> list:
        """[((kind, column), (m, 6) derivative per unit)] of the motion residuals, kind
        'global', 'state' (a column of the interval's first sample) or 'next' (of its
        second), by forward differences in one batched propagation."""
        r, p = self.poses(xi)
        m = self.n - 1
        inverse = self._inverse_inertia(theta)
        c0 = self.scales_of(scales)[0]
        # (what, inverse, scale, (r, p), h0, e0, e1); the first: no change
        start, h0 = (r[:-1], p[:-1]), h[:-1, 0]
        errors = self._errors(noise)
        e0, e1 = errors[:-1], errors[1:]
        e = FD_STEP
        variants = [(None, inverse, c0, start, h0, e0, e1)]
        for i in range(N_THETA):
            variants.append((('global', i), self._inverse_inertia(_bump(theta, i, e)), c0,
                             start, h0, e0, e1))
        if self.ns:
            variants.append((('global', N_THETA), inverse,
                             self.scales_of(_bump(scales, 0, e))[0], start, h0, e0, e1))
        for i in range(6):
            bumped = self.poses(_bump(xi[:-1], (slice(None), i), e), slice(None, -1))
            step = (slice(None), i)
            variants += [
                (('state', i), inverse, c0, bumped, h0, e0, e1),
                (('state', 6 + i), inverse, c0, start, _bump(h0, step, e), e0, e1),
                (('first error', i), inverse, c0, start, h0, _bump(e0, step, e), e1),
                (('second error', i), inverse, c0, start, h0, e0, _bump(e1, step, e))]
        rp, pp = self._propagate(*(np.array([v[k] for v in variants]) for k in (1, 2)),
                                 np.array([v[3][0] for v in variants]),
                                 np.array([v[3][1] for v in variants]),
                                 *(np.array([v[k] for v in variants]) for k in (4, 5, 6)))
        error = self._mismatch(rp, pp, r[None, 1:], p[None, 1:])
        out = [(what, (error[i] - error[0]) / e)
               for i, (what, *_rest) in enumerate(variants) if what is not None]
        # the momentum errors' derivatives to the robot-state errors' (the state maps)
        by_error = {kind: np.stack([d for (k, _), d in out if k == kind], axis=-1)
                    for kind in ('first error', 'second error')}  # (m, 6, 6)
        out = [item for item in out if 'error' not in item[0][0]]
        at = self.noise_at
        for kind, where, maps in (('first error', 'state', self.maps[:-1, 0]),
                                  ('second error', 'next', self.maps[1:, 0])):
            chained = by_error[kind] @ maps  # (m, 6, STATE)
            out += [((where, at + j), chained[:, :, j]) for j in range(maps.shape[-1])]
        # the end of each interval: the same propagation, the next pose moved
        for i in range(6):
            end = self.poses(_bump(xi[1:], (slice(None), i), e), slice(1, None))
            out.append((('next', i), (self._mismatch(rp[0], pp[0], *end) - error[0]) / e))
        assert all(v.shape == (m, 6) for _, v in out)
        return out

    def _twist(self, theta, scales, xi, h, noise):
        inverse = self._inverse_inertia(theta)
        k = self.has_twist
        r, p = self.poses(xi[k], k)
        c = self.scales_of(scales)[0]
        momentum = h[k, 0] + c * self.impulse[k, 0] + self.rest[k, 0] + \
            self._errors(noise)[k]
        return (self.twist[k] - _body_twist(inverse, r, p, momentum)) * self.twist_weight

    def _fusion(self, scales, h, noise):
        c = self.scales_of(scales)
        momenta = h + c[None, :, None] * self.impulse + self.rest
        apart = momenta[:, 0] - momenta[:, 1] + self._errors(noise, 0) - self._errors(noise, 1)
        return self.fusion_weight * apart

    def _walks(self, h):
        error = np.einsum('nsab,nsb->nsa', self.walk_root, h[1:] - h[:-1])
        return np.where(self.broken[:, :, None], 0.0, error)

    def residual(self, z: np.ndarray) -> np.ndarray:
        theta, scales, xi, h, noise = self.split(z)
        parts = [(xi * self.pose_weight).ravel(),
                 self._motion(theta, scales, xi, h, noise).ravel(), self._walks(h).ravel(),
                 (noise * self.noise_weight).ravel()]
        if self.fused:
            parts.append(self._fusion(scales, h, noise).ravel())
        if self.has_twist.any():
            parts.append(self._twist(theta, scales, xi, h, noise).ravel())
        if self.prior is not None:
            parts.append(self.prior.residual(z[:self.head + self.width]))
        out = np.concatenate(parts)
        self._residuals = out.size
        return out

    def dof(self, z: np.ndarray) -> int:
        """The residuals less the unknowns (the residuals' count is the problem's: z is
        evaluated only if none has been)."""
        if self._residuals is None:
            self.residual(z)
        return self._residuals - self.size

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, z: np.ndarray) -> sparse.csr_matrix:
        """The residuals' sparse Jacobian (rows in `residual`'s order)."""
        theta, scales, xi, h, noise = self.split(z)
        n, s, w, head = self.n, self.s, self.width, self.head
        rows, cols, vals = [], [], []
        offset = 0

        def add(r_index, c_index, values):
            rows.append(np.broadcast_to(r_index, values.shape).ravel())
            cols.append(np.broadcast_to(c_index, values.shape).ravel())
            vals.append(values.ravel())

        state = head + w * np.arange(n)  # first column of each sample's state
        # pose residuals: diagonal in the perturbations
        r_pose = offset + 6 * np.arange(n)[:, None] + np.arange(6)[None]
        add(r_pose, state[:, None] + np.arange(6)[None], self.pose_weight)
        offset += 6 * n
        # motion residuals: central differences, every interval at once
        m = max(n - 1, 0)
        r_motion = offset + 6 * np.arange(m)[:, None] + np.arange(6)[None]
        if m:
            for (kind, i), column in self._motion_jacobian(theta, scales, xi, h, noise):
                target = {'global': i, 'state': state[:-1, None] + i,
                          'next': state[1:, None] + i}[kind]
                add(r_motion, target, column)
        offset += 6 * m
        # walk residuals: +-root on consecutive H
        for a in range(s):
            root = np.where(self.broken[:, a, None, None], 0.0, self.walk_root[:, a])
            r_walk = offset + 6 * (s * np.arange(m)[:, None, None] + a) + \
                np.arange(6)[None, :, None]
            c_next = state[1:, None, None] + 6 + 6 * a + np.arange(6)[None, None]
            c_this = state[:-1, None, None] + 6 + 6 * a + np.arange(6)[None, None]
            add(r_walk, c_next, root)
            add(r_walk, c_this, -root)
        offset += 6 * s * m
        # the robot-state errors' prior
        size = self.width - self.noise_at
        r_noise = offset + size * np.arange(n)[:, None] + np.arange(size)[None]
        add(r_noise, state[:, None] + self.noise_at + np.arange(size)[None],
            np.broadcast_to(self.noise_weight, (n, size)))
        offset += size * n
        if self.fused:
            r_fuse = offset + 6 * np.arange(n)[:, None] + np.arange(6)[None]
            weight = np.full((n, 6), self.fusion_weight)
            add(r_fuse, state[:, None] + 6 + np.arange(6)[None], weight)
            add(r_fuse, state[:, None] + 12 + np.arange(6)[None], -weight)
            apart = self.fusion_weight * (self.maps[:, 0] - self.maps[:, 1])  # (n, 6, STATE)
            add(r_fuse[:, :, None], state[:, None, None] + self.noise_at +
                np.arange(apart.shape[-1])[None, None], apart)
            if self.ns:
                c = self.scales_of(scales)
                for a, sign in ((0, 1.0), (1, -1.0)):
                    add(r_fuse, N_THETA + a,
                        sign * c[a] * self.fusion_weight * self.impulse[:, a])
            offset += 6 * n
        if self.has_twist.any():
            k = np.flatnonzero(self.has_twist)
            r_twist = offset + 6 * np.arange(len(k))[:, None] + np.arange(6)[None]
            def twist(t=theta, c=scales, x=xi, m=h, e=noise):
                return self._twist(t, c, x, m, e)

            for i in range(N_THETA):
                add(r_twist, i, _central(lambda e, i=i: twist(t=_bump(theta, i, e))))
            if self.ns:
                add(r_twist, N_THETA, _central(lambda e: twist(c=_bump(scales, 0, e))))
            by_momentum = []
            for i in range(6):
                add(r_twist, state[k, None] + i, _central(
                    lambda e, i=i: twist(x=_bump(xi, (slice(None), i), e))))
                by_momentum.append(_central(
                    lambda e, i=i: twist(m=_bump(h, (slice(None), 0, i), e))))
                add(r_twist, state[k, None] + 6 + i, by_momentum[-1])
            # the state errors move the momentum through the state maps
            chained = np.stack(by_momentum, axis=-1) @ self.maps[k, 0]  # (k, 6, STATE)
            add(r_twist[:, :, None], state[k, None, None] + self.noise_at +
                np.arange(chained.shape[-1])[None, None], chained)
            offset += 6 * len(k)
        if self.prior is not None:
            size = self.head + w
            add(offset + np.arange(size)[:, None], np.arange(size)[None], self.prior.root)
            offset += size
        return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))),
                                 shape=(offset, self.size))

    def marginal(self, z: np.ndarray, drop: int) -> 'Prior':
        """The prior the first `drop` samples leave on the unknowns that stay linked to them
        (theta, the scales and the state of sample `drop`), linearised at z: their
        residuals' information with the dropped states marginalised (a fixed-lag
        smoother's, E13)."""
        jac = self.jacobian(z).tocsc()
        r = self.residual(z)
        head, w = self.head, self.width
        dropped = np.arange(head, head + drop * w)
        kept = np.concatenate([np.arange(head), np.arange(head + drop * w,
                                                          head + (drop + 1) * w)])
        touching = np.flatnonzero(np.asarray(abs(jac[:, dropped]).sum(axis=1)).ravel() > 0)
        part = jac[touching]
        jd, jk = part[:, dropped], part[:, kept].toarray()
        # the dropped columns scaled to unit norm (as in `fit`), undone after the solve
        scale, normal = _scaled_normal(jd)
        jd = jd @ sparse.diags(scale)
        solve = _factor(normal, 0)
        a_dk = np.asarray(jd.T @ jk)
        g_d = jd.T @ r[touching]
        info = jk.T @ jk - a_dk.T @ solve(np.asfortranarray(a_dk))
        eta = jk.T @ r[touching] - a_dk.T @ solve(g_d)
        return Prior.of(z[kept], 0.5 * (info + info.T), eta)

    # ------------------------------------------------------------------ start, fit
    def start(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Unknowns to start from: theta from momentum rows of the twists the poses' finite
        differences give (a rough rigid body), or the `theta` given; every H the one
        constant that fits them, the poses as measured."""
        if theta is None:
            theta = self._rough_theta()
        z = np.zeros(self.size)
        z[:N_THETA] = theta
        h = self.split(z)[3]
        h[:] = self._constants(theta)[None]
        return z

    def cold_start(self) -> np.ndarray:
        """Unknowns to start from without a previous fit: `start`'s rough body after
        START_ITERATIONS of the fit; where that is no good fit (chi2/dof RESTART_CHI2 or
        more), the least-cost of it and START_RADII's isotropic bodies, each fitted as long
        (at its own motion weights), the first good fit kept."""
        rough = self._rough_theta()
        mass, com = rough[0], rough[1:4] / rough[0]
        shift = mass * (com @ com * _EYE3 - np.outer(com, com))
        candidates = [rough] + [
            np.concatenate([[mass], mass * com,
                            (mass * radius**2 * _EYE3 + shift)[[0, 0, 1, 0, 1, 2],
                                                               [0, 1, 1, 2, 2, 2]]])
            for radius in START_RADII]
        best, least = None, np.inf
        for theta in candidates:
            self.set_motion_weights(theta)
            z, cost, _ = self.fit(self.start(theta), START_ITERATIONS)
            if cost < least or best is None:
                best, least = z, cost
            if self.is_good_fit(best, least):
                break
        return best

    def is_good_fit(self, z: np.ndarray, cost: float) -> bool:
        """Whether a fit's residuals are about their noise (chi2/dof below RESTART_CHI2). One
        that is no rigid body can be a good fit: a weakly excited target's optimum can lie
        outside the rigid bodies, and the estimate is projected to the nearest."""
        return bool(np.all(np.isfinite(z)) and cost / max(self.dof(z), 1) < RESTART_CHI2)

    def _differenced_twists(self) -> np.ndarray:
        """Body twists at each sample from the neighbouring poses (central differences)."""
        r, p = self.rotation, self.position
        lo, hi = np.maximum(np.arange(self.n) - 1, 0), np.minimum(np.arange(self.n) + 1,
                                                                 self.n - 1)
        dt = self.stamp[hi] - self.stamp[lo]
        relative = np.transpose(r[lo], (0, 2, 1)) @ r[hi]
        w = _log3(relative)
        translation = np.einsum('nba,nb->na', r[lo], p[hi] - p[lo])
        v = np.linalg.solve(_left_jacobian(w), translation[:, :, None])[:, :, 0]
        # the twist of the interval, moved to the sample's frame (half the rotation)
        half = np.transpose(_exp3(0.5 * w), (0, 2, 1))
        return np.concatenate([np.einsum('nab,nb->na', half, v),
                               np.einsum('nab,nb->na', half, w)], axis=1) / dt[:, None]

    def _rates(self) -> np.ndarray:
        """Body twists at each sample for a start: the measured one where the navigation
        has it, else the poses' differenced one."""
        rates = self._differenced_twists()
        if self.has_twist.any():
            rates[self.has_twist] = self.twist[self.has_twist]
        return rates

    def _regressors(self, twists: np.ndarray) -> np.ndarray:
        quats = np.array([pin.Quaternion(r).coeffs() for r in self.rotation])
        return momentum_regressors(dual_actions(self.position, quats), twists)

    def _momentum_integrals(self) -> np.ndarray:
        """(n, 6) the integral of the reference source's c K + L from the first sample to
        each (trapezoids over the knots)."""
        t = self.knot_time
        f = self.knot_impulse + self.knot_rest
        per = np.einsum('mj,mja->ma', np.diff(t, axis=1), 0.5 * (f[:, 1:] + f[:, :-1]))
        return np.concatenate([np.zeros((1, 6)), np.cumsum(per, axis=0)])

    def _rough_theta(self) -> np.ndarray:
        """A rigid body near the data, without a start: the mass and the CoM from the
        integrated linear momentum (m c_w(t) - H t = the integral of K + L, no
        differentiation of the poses), then the inertia about the CoM and H's angular part
        from the spin momentum with the samples' rates (`_rates`); projected to a rigid
        body."""
        n = self.n
        r, p, t = self.rotation, self.position, self.stamp - self.stamp[0]
        integral = self._momentum_integrals()
        # m (p_k - p_0) + (R_k - R_0) mc - H_lin t_k = integral_k: [m, mc, H_lin]
        a = np.zeros((n, 3, 7))
        a[:, :, 0] = p - p[0]
        a[:, :, 1:4] = r - r[0]
        a[:, :, 4:7] = -t[:, None, None] * np.eye(3)
        x = np.linalg.lstsq(a.reshape(-1, 7), integral[:, :3].ravel(), rcond=None)[0]
        mass = max(float(x[0]), 1e-6)
        com = x[1:4] / mass
        linear = x[4:7][None] + self.impulse[:, 0, :3] + self.rest[:, 0, :3]
        com_world = p + np.einsum('nab,b->na', r, com)
        spin = self.impulse[:, 0, 3:] + self.rest[:, 0, 3:] - np.cross(com_world, linear)
        omega = self._rates()[:, 3:]
        # I_c w_b - R^T H_ang = R^T spin: [Ixx, Ixy, Iyy, Ixz, Iyz, Izz, H_ang]
        w = omega
        b = np.zeros((n, 3, 9))
        b[:, 0, 0], b[:, 0, 1], b[:, 0, 3] = w[:, 0], w[:, 1], w[:, 2]
        b[:, 1, 1], b[:, 1, 2], b[:, 1, 4] = w[:, 0], w[:, 1], w[:, 2]
        b[:, 2, 3], b[:, 2, 4], b[:, 2, 5] = w[:, 0], w[:, 1], w[:, 2]
        b[:, :, 6:] = -np.transpose(r, (0, 2, 1))
        rhs = np.einsum('nba,nb->na', r, spin)
        y = np.linalg.lstsq(b.reshape(-1, 9), rhs.ravel(), rcond=None)[0]
        ixx, ixy, iyy, ixz, iyz, izz = y[:6]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        # theta by the parallel-axis theorem (pin.Inertia refuses a non-positive inertia)
        about_origin = inertia + mass * (com @ com * np.eye(3) - np.outer(com, com))
        theta = np.concatenate([[mass], mass * com, about_origin[[0, 0, 1, 0, 1, 2],
                                                               [0, 1, 1, 2, 2, 2]]])
        if not is_physical(theta):
            # the nearest body in a metric of the parameters' own scales
            scale = np.maximum(np.abs(theta), 1e-6 * max(abs(theta[0]), 1.0))
            theta = project(theta, np.diag(1.0 / scale**2))[0]
        return theta

    def _constants(self, theta: np.ndarray) -> np.ndarray:
        """The H of each source that fits the sample's rates at theta (their mean)."""
        momentum = np.einsum('nak,k->na', self._regressors(self._rates()), theta)
        return np.mean(momentum[:, None] - self.impulse - self.rest, axis=0)

    def fit(self, z: np.ndarray, iterations: int = MAX_ITERATIONS,
            tolerance: float = 1e-8) -> tuple[np.ndarray, float, int]:
        """Levenberg-Marquardt from z: (the unknowns, the cost, iterations taken)."""
        r = self.residual(z)
        cost = float(r @ r)
        damping = 1e-10
        taken = 0
        for _ in range(iterations):
            taken += 1
            jac = self.jacobian(z)
            self.last_jacobian = (z, jac)
            scale, normal = _scaled_normal(jac)
            gradient = scale * (jac.T @ r)
            improved = False
            for _ in range(10):
                system = normal + sparse.eye(self.size) * damping
                try:
                    step = -scale * _factor(system, self.head)(gradient)
                except RuntimeError:
                    damping *= 10.0
                    continue
                trial = z + step
                with np.errstate(all='ignore'):
                    r_trial = self.residual(trial)
                trial_cost = float(r_trial @ r_trial) if np.all(np.isfinite(r_trial)) \
                    else np.inf
                if trial_cost < cost:
                    decrease = cost - trial_cost
                    z, r, cost = trial, r_trial, trial_cost
                    damping = max(damping / 10.0, 1e-14)
                    improved = True
                    break
                damping *= 10.0
            if not improved or decrease <= tolerance * cost:
                break
        return z, cost, taken

    def theta_covariance(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(covariance of theta, of the scales' logs) from the Gauss-Newton information at
        z, the states marginalised (E13); the last fit's Jacobian where it ended at z (one
        Gauss-Newton step before it, at convergence)."""
        jac = self.last_jacobian[1] if self.last_jacobian is not None else self.jacobian(z)
        scale, normal = _scaled_normal(jac)
        head = self.head
        unit = np.zeros((self.size, head), order='F')
        unit[np.arange(head), np.arange(head)] = 1.0
        inverse = _factor(normal, head)(unit)[:head]
        inverse = inverse * np.outer(scale[:head], scale[:head])
        inverse = 0.5 * (inverse + inverse.T)
        return inverse[:N_THETA, :N_THETA], inverse[N_THETA:, N_THETA:]


# ---------------------------------------------------------------------- the estimator
MIN_SAMPLES = 10  # navigation samples before a first estimate
MIN_SPAN = 2.0  # s of them
# iterations per live solve, warm-started from the last: until a fit has converged, then
# (a second or so of new samples each time) a few keep it converged
LIVE_ITERATIONS = (8, 2)
# the window slides once it spans this many windows, back to one: a sample is refitted for
# between one and this many windows before it is marginalised at the fit (fewer, later
# linearisations of the prior)
SLIDE_AT = 1.5


def _compact(rows: RowBatch) -> RowBatch:
    """The rows without the momentum regressors and their noise bases (not used here)."""
    n = len(rows)
    return replace(rows, regressor=np.zeros((n, 0)), basis=np.zeros((n, 0)))


def _joined(parts: list[RowBatch]) -> RowBatch:
    return RowBatch(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                       for f in fields(RowBatch)})


class MotionEstimator(StreamEstimator):
    """The motion model's estimator (E11-E13): rows at the navigation samples and at the
    knots between them accumulate; `solve` fits the whole run so far, warm-started from
    the previous fit. Same interface as MomentumEstimator."""

    model = 'motion'

    @property
    def knot_step(self) -> float:
        return self.config.knot_step

    def __init__(self, robot: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.config = config or EstimatorConfig(model='motion')
        self.setup = RowSetup.of(robot, self.config)
        self.reset()

    def reset(self) -> None:
        """Forget every row (the reference point is chosen again from the next sample)."""
        self.builder = self.setup.builder()
        self.noise_from: Counter = Counter()
        self.parts: list[RowBatch] = []
        self.samples = 0
        self.rows = 0
        self.gaps = 0
        self.blocks = 0
        self.stamp = 0.0
        self._z: np.ndarray | None = None  # the last fit's unknowns (a warm start)
        self._fitted = 0  # the samples it covered
        self._settled = False  # a fit has converged
        self._checked = 0  # the samples of the last fit compared with a cold start
        self.prior: Prior | None = None  # what the samples before the window left
        self.marginalised = 0  # samples folded into it
        self._cache: tuple | None = None

    def _add_rows(self, rows: RowBatch) -> None:
        self.parts.append(_compact(rows))
        self.rows += int(rows.measured.sum())
        self.gaps += int(rows.broken.any(axis=1).sum())
        self.blocks += 1
        self._cache = None

    # ------------------------------------------------------------------ solving
    def problem(self) -> 'MotionProblem | None':
        """The fit of every row so far (None before MIN_SAMPLES over MIN_SPAN s)."""
        if not self.parts:
            return None
        rows = _joined(self.parts)
        measured = np.flatnonzero(rows.measured)
        if self.prior is None and (len(measured) < MIN_SAMPLES or
                                   rows.stamp[measured[-1]] - rows.stamp[measured[0]] <
                                   MIN_SPAN):
            return None
        return problem_of(rows, self.builder.c0, self.setup, self.prior)

    def solve(self) -> Estimate | None:
        """Current estimate, or None before enough rows have been seen (read-only: the fit
        starts from the last committed one, and `commit` makes it the next start: the
        session commits its scheduled estimates, so a solve asked for in between, by a
        service, changes nothing that follows). ArithmeticError where pinocchio refuses a
        wild intermediate body (the session counts a numerical failure, the rows kept)."""
        if self._cache is None:
            try:
                self._cache = self._fit(LIVE_ITERATIONS[self._settled], passes=1)
            except RuntimeError as exc:  # pinocchio's refusals
                raise ArithmeticError(f'motion model: {exc}') from None
        return self._cache[0]

    def final_fit(self) -> Estimate | None:
        """The fit to convergence, committed (the end of a stream's estimate: the node's,
        the offline estimate's)."""
        self._flush()
        self._cache = None
        try:
            self._cache = self._fit(MAX_ITERATIONS, passes=3)
        except RuntimeError as exc:
            raise ArithmeticError(f'motion model: {exc}') from None
        self.commit()
        return self._cache[0]

    def commit(self) -> None:
        """Make the last solve the start of the next one, and slide the window past the
        samples older than it (their information kept in the prior)."""
        if self._cache is None or self._cache[1] is None:
            return
        estimate, z, problem, settled, checked = self._cache
        self._z, self._fitted, self._settled, self._checked = z, problem.n, settled, checked
        if settled:
            self._slide(problem, z)
        # committed: solve() returns it
        self._cache = (estimate, None, None, settled, self._checked)

    def _start(self, problem: 'MotionProblem') -> np.ndarray:
        """The last fit's unknowns, the samples since it appended (their poses as
        measured, every H the last one); a cold start the first time."""
        if self._z is None:
            return problem.cold_start()
        old = self._z
        z = problem.start(old[:N_THETA])
        z[:problem.head] = old[:problem.head]
        covered = self._fitted
        states = z[problem.head:].reshape(problem.n, problem.width)
        previous = old[problem.head:].reshape(covered, problem.width)
        states[:covered] = previous
        states[covered:, 6:problem.noise_at] = previous[-1, 6:problem.noise_at]
        return z

    def _fit(self, budget: int, passes: int) -> tuple:
        """(estimate, unknowns, problem, settled, samples compared with a cold start) of a
        fit from the committed start, the motion weights at the estimate before each of
        `passes` fits; not committed."""
        problem = self.problem()
        if problem is None:
            return None, None, None, self._settled, self._checked
        z, cost, settled = self._passes(problem, self._start(problem), budget, passes,
                                        self._settled)
        checked = self._checked
        if self._z is None:  # the start was cold
            checked = problem.n
        elif not problem.is_good_fit(z, cost) or problem.n >= CHECK_GROWTH * checked:
            # the last fit's basin may not be this data's (a first fit of a few seconds can
            # wander off, and stay a good fit there): a cold start, kept if it fits better
            # (a good fit that is no rigid body is kept: a fresh start would find the same
            # optimum again)
            fresh = self._passes(problem, problem.cold_start(), MAX_ITERATIONS, passes, False)
            checked = problem.n
            if fresh[1] < cost:
                z, cost, settled = fresh
        if not np.all(np.isfinite(z)):
            return None, None, None, self._settled, self._checked
        estimate = _estimate(problem, z, cost, self.stamp, self.samples, self.config)
        return estimate, z, problem, settled, checked

    @staticmethod
    def _passes(problem: MotionProblem, z: np.ndarray, budget: int, passes: int,
                settled: bool) -> tuple[np.ndarray, float, bool]:
        """(unknowns, cost, settled) of `passes` fits from z, the motion weights at the
        estimate before each."""
        cost = np.inf
        for _ in range(passes):
            problem.set_motion_weights(problem.theta(z))
            z, cost, taken = problem.fit(z, budget)
            settled = settled or taken < budget
        return z, cost, settled

    def _slide(self, problem: MotionProblem, z: np.ndarray) -> None:
        """Marginalise the samples older than the window (config.window s before the
        latest) into the prior, at the fit z; their rows are forgotten."""
        rows = _joined(self.parts)
        times = problem.stamp
        window = self.config.window
        if times[-1] - times[0] < SLIDE_AT * window:
            return
        drop = int(np.searchsorted(times, times[-1] - window))
        if drop < 1 or drop >= problem.n - 1:
            return
        self.prior = problem.marginal(z, drop)
        self.marginalised += drop
        # the rows kept start at the first sample of the cell of the sample `drop` (E14):
        # merged again, they give the same samples from it on
        step = self.config.pose_step
        cell = np.floor(times[drop] / step)
        first = np.flatnonzero(rows.measured & (np.floor(rows.stamp / step) >= cell))[0]
        self.parts = [rows.part(slice(first, None))]
        states = z[problem.head:].reshape(problem.n, problem.width)[drop:]
        self._z = np.concatenate([z[:problem.head], states.ravel()])
        self._fitted = problem.n - drop
        self._checked = min(self._checked, self._fitted)


def _estimate(problem: MotionProblem, z: np.ndarray, cost: float, stamp: float,
              samples: int, config: EstimatorConfig) -> Estimate | None:
    """The Estimate of a fit (estimator.estimate_of: projected where it is no rigid body,
    widened by chi2/dof), with the scales."""
    information_covariance, scale_cov = problem.theta_covariance(z)
    dof = problem.dof(z)
    scales = np.exp(z[N_THETA:problem.head])
    scales_std = scales * np.sqrt(np.maximum(np.diag(scale_cov), 0.0))
    return estimate_of(problem.theta(z), information_covariance, cost / max(dof, 1), stamp,
                       samples, config, scales, scales_std)


def merged(rows: RowBatch, step: float) -> RowBatch:
    """The rows with the navigation samples of each `step`-long cell of time averaged into
    one (E14): the cell's middle sample keeps the mean pose and twist, their sigmas over
    sqrt(count), the others become knots. A fast navigation (200 Hz) would otherwise give
    the model a state every 5 ms for little more information than a 20 Hz one carries."""
    measured = np.flatnonzero(rows.measured)
    if len(measured) < 2:
        return rows
    cell = np.floor(rows.stamp[measured] / step).astype(np.int64)
    starts = np.flatnonzero(np.diff(cell, prepend=cell[0] - 1))
    counts = np.diff(np.append(starts, len(measured)))
    if counts.max() == 1:
        return rows
    rows = replace(rows, pose=rows.pose.copy(), twist=rows.twist.copy(),
                   sigma=rows.sigma.copy(), measured=rows.measured.copy())
    for start, count in zip(starts[counts > 1], counts[counts > 1], strict=True):
        members = measured[start:start + count]
        middle = members[count // 2]
        offset = rows.stamp[members] - rows.stamp[middle]
        rotations = np.array([pin.Quaternion(q).normalized().matrix()
                              for q in rows.pose[members, 3:]])
        rotation = rotations[count // 2]
        if rows.has_twist[middle]:
            # the twist at the middle's stamp: a line fitted to the members' in time
            twists = rows.twist[members]
            centred = offset - offset.mean()
            slope = centred @ (twists - twists.mean(axis=0)) / max(centred @ centred, 1e-18)
            twist = twists.mean(axis=0) - offset.mean() * slope
            # their scatter about it (an impact inside the cell bends the line)
            scatter = ((twists - twists.mean(axis=0) - centred[:, None] * slope) ** 2).sum(
                axis=0) / max(count - 2, 1)
            # each member's move from the middle (trapezoids in world and body axes)
            linear = np.einsum('nab,nb->na', rotations, twists[:, :3])
            move = 0.5 * offset[:, None] * np.concatenate(
                [linear + rotation @ twist[:3], twists[:, 3:] + twist[3:]], axis=1)
        else:  # pose only: the offsets about the middle sample nearly cancel
            twist, move, scatter = np.zeros(6), np.zeros((count, 6)), np.zeros(6)
        # each member's pose moved to the middle's stamp, in the middle's tangent
        dp = rows.pose[members, :3] - rows.pose[middle, :3] - move[:, :3]
        dr = _log3(rotation.T[None] @ rotations) - move[:, 3:]
        position = rows.pose[middle, :3] + dp.mean(axis=0)
        attitude = pin.Quaternion(rotation @ pin.exp3(dr.mean(axis=0)))
        rows.pose[middle] = np.concatenate([position, attitude.coeffs()])
        rows.twist[middle] = twist
        # sigma of a mean of `count` independent samples (the members' mean variance); the
        # twist's the scatter's where that is clearly more (the line is no model there)
        variance = (rows.sigma[members] ** 2).mean(axis=0)
        variance[6:] = np.where(scatter > SCATTER_RATIO * variance[6:], scatter, variance[6:])
        rows.sigma[middle] = np.sqrt(variance / count)
        rows.measured[members] = False
        rows.measured[middle] = True
    return rows


def problem_of(rows: RowBatch, c0: np.ndarray, setup: RowSetup,
               prior: Prior | None = None) -> MotionProblem:
    """The motion problem of rows (their navigation sigmas, the configuration's noise), the
    navigation merged to one sample per `pose_step` (E14)."""
    rows = merged(rows, setup.config.pose_step)
    measured = rows.measured
    sigma = rows.sigma[measured]
    return MotionProblem(rows, c0, sigma[:, :6], sigma[:, 6:], setup.state_sigma,
                         setup.config.estimate_scale, prior)


class MotionBound(StreamEstimator):
    """The linearised Cramer-Rao bound of the motion model (E13 at the truth): the Fisher
    information of the poses (and twists) and the robot's streams, each with the configured
    noise, at theta, every state at its value along the noise-free stream. Takes the
    noise-free readings, as InformationBound does, into rows as the estimator does."""

    model = 'motion'

    def __init__(self, robot: RobotModel, config: EstimatorConfig, theta: np.ndarray) -> None:
        self.config = config
        self.theta = np.asarray(theta, float)
        self.setup = RowSetup.of(robot, config)
        self.builder = self.setup.builder()
        self.parts: list[RowBatch] = []
        self.samples = 0
        self.stamp = 0.0
        self.noise_from: Counter = Counter()

    @property
    def knot_step(self) -> float:
        return self.config.knot_step

    def _add_rows(self, rows: RowBatch) -> None:
        self.parts.append(_compact(rows))

    def covariance(self) -> np.ndarray:
        """(10, 10) the bound on the covariance of theta (the states and the scales
        marginalised), or NaN before there are samples enough."""
        self._flush()
        if not self.parts or sum(int(p.measured.sum()) for p in self.parts) < 3:
            return np.full((N_THETA, N_THETA), np.nan)
        problem = problem_of(_joined(self.parts), self.builder.c0, self.setup)
        # the states along the noise-free stream: the fit of it from the truth (exact but
        # for the integration's own error), then theta set to the truth exactly
        z = problem.start(self.theta)
        problem.set_motion_weights(self.theta)
        z, _, _ = problem.fit(z)
        z[:N_THETA] = self.theta
        problem.last_jacobian = None
        return problem.theta_covariance(z)[0]

    def bounds(self) -> dict:
        """The RMS errors the bound allows (error_bounds' terms)."""
        return error_bounds(self.theta, self.covariance())
