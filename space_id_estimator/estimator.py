"""Momentum-conservation estimator of the target's inertia, in information form.

The only external wrench on robot + target is the base control wrench, so at every sample
k, with momenta and wrenches about a fixed reference point c0 in world axes,

    Y_k theta - H = J_k - h_R,k        (6 equations)

where Y_k theta is the target momentum (regressor.py), h_R,k the robot momentum, J_k the
base-wrench impulse since the start and H the (unknown, constant) total momentum. Pairs of
samples are differences of these rows; using H as an unknown pairs every sample with every
other at no extra cost. Rows are accumulated as A = sum Phi^T W Phi, g = sum Phi^T W y
(16 unknowns: theta and H), so memory does not grow with run length.

Noise in the target pose and twist makes Y noisy, which biases plain least squares toward
zero; its expected contribution to A, sum_i sigma_i^2 Y_i^T W Y_i (Y_i the first-order
change of Y per unit of noise component i), is known from the relative-navigation
covariance and subtracted (bias-compensated least squares). The result is then projected
onto physical rigid bodies.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement
from space_id_common.momentum import robot_momentum, shift_to_origin
from space_id_common.robot import RobotModel
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.regressor import momentum_regressor, noise_basis

N_THETA = 10
N_UNKNOWN = N_THETA + 6
ROW_SELECTIONS = ('all', 'contact_only')


@dataclass(frozen=True)
class EstimatorConfig:
    rows: str = 'all'  # all | contact_only
    # s between the two samples of a pair (DESIGN.md's literal pairs); None (default): every
    # sample against the common unknown H, measured better (README, "Estimator")
    pair_lag: float | None = None
    bias_compensation: bool = True
    # per-sample noise of a row (linear N s, angular N m s about c0): the rows' weights
    row_sigma: tuple[float, float] = (1.0, 1.0)
    # per-sample noise of the measured base force and torque (N, N m; the message has no
    # covariance): the integrated impulse is then a random walk, modelled by letting H walk.
    # Off by default: measured, it trades mass accuracy for inertia accuracy (README).
    wrench_sigma: tuple[float, float] = (0.0, 0.0)
    walk_block: float = 1.0  # s between random-walk steps of H
    converged_rel_std: float = 0.05  # every mass/inertia deviation below this fraction
    max_condition: float = 1e10


@dataclass(frozen=True)
class Estimate:
    """The estimate as theta and as mass / CoM / inertia about the CoM, with uncertainty."""

    stamp: float
    samples: int
    theta: np.ndarray  # physically consistent
    theta_linear: np.ndarray  # the bias-compensated linear solution before projection
    covariance: np.ndarray  # (10, 10)
    std: np.ndarray  # (10,)
    condition: float
    converged: bool
    physical: bool

    @property
    def mass(self) -> float:
        return float(self.theta[0])

    @property
    def inertia(self) -> pin.Inertia:
        return pin.Inertia.FromDynamicParameters(self.theta)

    @property
    def com(self) -> np.ndarray:
        return self.inertia.lever.copy()

    @property
    def inertia_about_com(self) -> np.ndarray:
        return self.inertia.inertia.copy()


class MomentumEstimator:
    """Accumulates momentum-balance rows from measurements; solves on demand."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.config = config or EstimatorConfig()
        if self.config.rows not in ROW_SELECTIONS:
            raise ValueError(f'rows: must be one of {ROW_SELECTIONS} (got {self.config.rows!r})')
        self.model = robot.model
        self.data = self.model.createData()
        lin, ang = self.config.row_sigma
        self._weight = np.diag([1.0 / lin**2] * 3 + [1.0 / ang**2] * 3)
        self._root_weight = np.sqrt(np.diag(self._weight))
        self.reset()

    def reset(self) -> None:
        """Forget every row (the reference point is chosen again from the next sample)."""
        self.information = np.zeros((N_UNKNOWN, N_UNKNOWN))
        self.vector = np.zeros(N_UNKNOWN)
        self.bias = np.zeros((N_THETA, N_THETA))
        self._yy = 0.0
        self.rows = 0
        self.samples = 0
        self._origin: np.ndarray | None = None
        self._impulse = np.zeros(6)
        self._last: Measurement | None = None
        self._last_base: pin.SE3 | None = None
        self._ring: deque = deque()
        self._block_start: float | None = None
        self._block_samples = 0
        self.stamp = 0.0

    def _about_origin(self, wrench_world: np.ndarray) -> np.ndarray:
        return shift_to_origin(wrench_world, -self._origin)

    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        """Add one sample; with rows = contact_only, samples out of contact only advance the
        impulse (the balance still needs every wrench)."""
        base = pin.XYZQUATToSE3(np.concatenate([m.base_position, m.base_orientation]))
        if self._origin is None:
            self._origin = np.array(m.target_position, float)
        else:
            dt = m.stamp - self._last.stamp
            # the wrench of this sample was held over (last, now]: average its world form
            # over the base poses at both ends of that period
            wrench = pin.Force(m.base_wrench)
            world = 0.5 * (self._last_base.act(wrench).vector + base.act(wrench).vector)
            self._impulse += dt * self._about_origin(world)
        self._last, self._last_base, self.stamp = m, base, m.stamp
        self.samples += 1
        self._walk(m.stamp, base)
        if self.config.rows == 'contact_only' and not in_contact:
            return
        q = np.concatenate([m.base_position, m.base_orientation, m.joint_position])
        v = np.concatenate([m.base_twist, m.joint_velocity])
        h_robot = self._about_origin(robot_momentum(self.model, self.data, q, v))
        target = pin.XYZQUATToSE3(np.concatenate([m.target_position, m.target_orientation]))
        target.translation = target.translation - self._origin
        regressor = momentum_regressor(target, m.target_twist)
        y = self._impulse - h_robot
        w = self._weight
        sigma = np.concatenate([m.target_pose_sigma, m.target_twist_sigma])
        bias = np.zeros((N_THETA, N_THETA))
        if self.config.bias_compensation and np.any(sigma):
            # sum_i sigma_i^2 B_i^T W B_i as one product (W is diagonal)
            scaled = noise_basis(target, m.target_twist) * self._root_weight[None, :, None]
            scaled *= sigma[:, None, None]
            flat = scaled.reshape(-1, N_THETA)
            bias = flat.T @ flat
        phi = np.zeros((6, N_UNKNOWN))
        lag = self.config.pair_lag
        if lag is None:
            phi[:, :N_THETA] = regressor
            phi[:, N_THETA:] = -np.eye(6)
        else:
            # pair with the sample `lag` seconds earlier: the constant momentum cancels, and
            # the integrated wrench noise only accumulates over the lag
            self._ring.append((m.stamp, regressor, y, bias))
            while self._ring and m.stamp - self._ring[0][0] > lag + 1e-9:
                self._ring.popleft()
            stamp0, regressor0, y0, bias0 = self._ring[0]
            if m.stamp - stamp0 < lag - 1e-9:
                return
            phi[:, :N_THETA] = regressor - regressor0
            y = y - y0
            bias = bias + bias0
        self.information += phi.T @ w @ phi
        self.vector += phi.T @ w @ y
        self._yy += float(y @ w @ y)
        self.bias += bias
        self.rows += 1

    def _walk(self, stamp: float, base: pin.SE3) -> None:
        """Every `walk_block` seconds, let H take a random-walk step with the covariance of
        the impulse noise accumulated over the block, and marginalise the old H: the
        information stays 16 x 16 (constant memory)."""
        cfg = self.config
        if cfg.pair_lag is not None or not any(cfg.wrench_sigma):
            return
        self._block_samples += 1
        if self._block_start is None:
            self._block_start = stamp
            return
        if stamp - self._block_start < cfg.walk_block - 1e-9:
            return
        dt = (stamp - self._block_start) / max(self._block_samples - 1, 1)
        force, torque = cfg.wrench_sigma
        # base-frame wrench noise about c0 in world axes: [R 0; (p - c0)^ R  R]
        r = base.rotation
        t = np.zeros((6, 6))
        t[:3, :3] = t[3:, 3:] = r
        t[3:, :3] = pin.skew(base.translation - self._origin) @ r
        sigma = np.diag([force**2] * 3 + [torque**2] * 3)
        q = (self._block_samples - 1) * dt**2 * (t @ sigma @ t.T)
        qi = np.linalg.inv(q + 1e-15 * np.eye(6))
        a, g = self.information, self.vector
        keep = np.arange(N_THETA)
        h = np.arange(N_THETA, N_UNKNOWN)
        a_hh = a[np.ix_(h, h)] + qi
        # joint information over [theta, H_new] after eliminating H_old
        cross = np.vstack([a[np.ix_(keep, h)], -qi])  # (16, 6): [theta; H_new] x H_old
        solve = np.linalg.solve(a_hh, np.hstack([cross.T, g[h, None]]))
        new = np.zeros((N_UNKNOWN, N_UNKNOWN))
        new[:N_THETA, :N_THETA] = a[np.ix_(keep, keep)]
        new[N_THETA:, N_THETA:] = qi
        new -= cross @ solve[:, :N_UNKNOWN]
        vector = np.concatenate([g[keep], np.zeros(6)]) - cross @ solve[:, N_UNKNOWN]
        self._yy -= float(g[h] @ solve[:, N_UNKNOWN])
        self.information, self.vector = 0.5 * (new + new.T), vector
        self._block_start, self._block_samples = stamp, 1

    def solve(self) -> Estimate | None:
        """Current estimate, or None before enough rows have been seen."""
        if self.rows < 3:
            return None
        n = N_THETA if self.config.pair_lag is not None else N_UNKNOWN
        a = self.information[:n, :n].copy()
        a[:N_THETA, :N_THETA] -= self.bias
        try:
            x = np.linalg.solve(a, self.vector[:n])
        except np.linalg.LinAlgError:
            x = np.linalg.lstsq(a, self.vector[:n], rcond=None)[0]
        theta_lin = x[:N_THETA]
        # information about theta alone (H marginalised out): the Schur complement
        info = a[:N_THETA, :N_THETA]
        if n > N_THETA:
            a_th, a_hh = a[:N_THETA, N_THETA:], a[N_THETA:, N_THETA:]
            info = info - a_th @ np.linalg.solve(a_hh, a_th.T)
        info = 0.5 * (info + info.T)
        physical = is_physical(theta_lin)
        theta = theta_lin if physical else project(theta_lin, info)[0]
        scale = np.sqrt(np.maximum(np.abs(np.diag(info)), 1e-300))
        normalised = info / np.outer(scale, scale)
        eig = np.linalg.eigvalsh(normalised)
        condition = float(eig[-1] / max(eig[0], 1e-300))
        dof = max(6 * self.rows - n, 1)
        residual = self._residual(x)
        sigma2 = max(residual / dof, 1e-300)
        try:
            covariance = sigma2 * np.linalg.inv(info)
        except np.linalg.LinAlgError:
            covariance = np.full((N_THETA, N_THETA), np.inf)
        std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
        cfg = self.config
        rel = std[[0, 4, 6, 9]] / np.maximum(np.abs(theta[[0, 4, 6, 9]]), 1e-12)
        converged = bool(condition < cfg.max_condition and np.all(rel < cfg.converged_rel_std)
                         and np.all(np.isfinite(std)))
        return Estimate(self.stamp, self.samples, theta, theta_lin, covariance, std, condition,
                        converged, is_physical(theta))

    def _residual(self, x: np.ndarray) -> float:
        """Weighted residual sum of squares of the accumulated rows at x, from the
        information form: x^T A x - 2 x^T g + sum y^T W y."""
        n = len(x)
        a, g = self.information[:n, :n], self.vector[:n]
        return float(max(x @ a @ x - 2 * x @ g + self._yy, 0.0))
