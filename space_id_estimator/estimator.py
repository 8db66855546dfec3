"""Momentum-conservation estimator of the target's inertia, in information form.

The only external wrench on robot + target is the base control wrench, so at every sample
k, with momenta and wrenches about a fixed reference point c0 in world axes,

    Y_k theta - H = J_k - h_R,k        (6 equations)

where Y_k theta is the target momentum (regressor.py), h_R,k the robot momentum, J_k the
measured base-wrench impulse since the start and H the total momentum. Differences of two
such rows are DESIGN.md's pairs; keeping H as an unknown pairs every sample with every
other at no extra cost.

Three kinds of noise, each treated where it enters (docs/estimator.md):

- the relative-navigation noise of the target pose and twist is in the regressor. Rows are
  averaged over blocks of `block` seconds (the mean of rows is exactly linear in theta, and
  averaging n samples divides the noise variance by n); the remaining errors-in-variables
  bias, sum_i sigma_i^2 / n B_i^T W B_i, is subtracted (bias-compensated least squares);
- each block row is weighted by the inverse of its noise covariance, propagated from the
  measurement covariance through the regressor at the current estimate: linear and angular
  rows, and their correlation, weighted by their noise;
- the noise of the measured base wrench makes J a random walk. H is a state that walks
  between blocks with that covariance and is marginalised at every step (a Kalman
  smoother in information form), so the information stays 16 x 16 whatever the run length.

The result is projected onto physical rigid bodies; its covariance is the inverse of the
information about theta.
"""

import pickle
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement
from space_id_common.momentum import robot_momentum, shift_to_origin
from space_id_common.noise import PRESETS
from space_id_common.parameters import (
    physical_covariance,
    physical_parameters,
    physical_std,
    principal_moments_std,
)
from space_id_common.robot import RobotModel
from space_id_common.scenario import Scenario
from space_id_estimator.bias import WalkBias
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.regressor import momentum_regressor, noise_basis

N_THETA = 10
N_UNKNOWN = N_THETA + 6
ROW_SELECTIONS = ('all', 'contact_only')
_H = slice(N_THETA, N_UNKNOWN)
ROUGHNESS_GAIN = 0.02  # per sample, of the running mean square of the wrench's change
SNAPSHOT_VERSION = 1
WEIGHT_UPDATE_BLOCKS = 4  # blocks between updates of the estimate the weights come from


@dataclass(frozen=True)
class EstimatorConfig:
    rows: str = 'all'  # all | contact_only
    block: float = 0.5  # s of samples averaged into one row
    bias_compensation: bool = True
    # per-sample noise of the measured base force and torque (N, N m; WrenchStamped has no
    # covariance): the integrated impulse is then a random walk that H follows
    wrench_sigma: tuple[float, float] = (0.0, 0.0)
    # per-sample noise of a row from the robot's own measurements (N s, N m s), and the
    # row noise assumed before a first estimate exists to propagate the target's through
    row_floor: tuple[float, float] = (1e-2, 1e-2)
    row_prior: tuple[float, float] = (1.0, 1.0)
    max_gap: float = 0.05  # s: a longer gap in the samples breaks the impulse chain
    converged_rel_std: float = 0.05  # mass and principal-inertia deviations below it
    max_condition: float = 1e10


def estimator_config(scenario: Scenario) -> EstimatorConfig:
    """The estimator's configuration for a scenario: its row selection, and the base-wrench
    noise of its preset (a WrenchStamped carries no covariance; a user states it)."""
    preset = PRESETS[scenario.noise]
    return EstimatorConfig(rows=scenario.estimator.rows,
                           wrench_sigma=(preset.base_force, preset.base_torque))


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
    chi2_dof: float  # weighted residual per degree of freedom (about 1 if the noise is right)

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

    @property
    def parameters(self) -> np.ndarray:
        """The physical parameters: mass, CoM, inertia about the CoM (parameters.py)."""
        return physical_parameters(self.theta)

    @property
    def parameters_covariance(self) -> np.ndarray:
        return physical_covariance(self.theta, self.covariance)

    @property
    def parameters_std(self) -> np.ndarray:
        return physical_std(self.theta, self.covariance)


def is_converged(theta: np.ndarray, covariance: np.ndarray, rel_std: float) -> bool:
    """Whether the mass and the three principal moments of inertia about the CoM are each
    known to better than `rel_std` (one sigma, relative): what docs/estimator.md promises."""
    if not (np.all(np.isfinite(covariance)) and theta[0] > 0):
        return False
    values = physical_parameters(theta)
    cov = physical_covariance(theta, covariance)
    moments, moments_std = principal_moments_std(values[4:], cov[4:, 4:])
    relative = np.concatenate([[np.sqrt(max(cov[0, 0], 0.0)) / values[0]],
                               moments_std / np.maximum(moments, 1e-12)])
    return bool(np.all(moments > 0) and np.all(relative < rel_std))


def _array_bytes(obj) -> int:
    """Bytes of the numpy arrays inside a nest of dicts, sequences and plain objects."""
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        return sum(_array_bytes(v) for v in obj.values())
    if isinstance(obj, list | tuple | deque):
        return sum(_array_bytes(v) for v in obj)
    if hasattr(obj, '__dict__') or hasattr(type(obj), '__slots__'):
        state = obj.__getstate__()  # what a snapshot keeps (derived caches left out)
        parts = state if isinstance(state, tuple) else (state,)
        return sum(_array_bytes(part) for part in parts if part is not None)
    return 0


class _Block:
    """Running sums of the rows of one block (and its noise basis, taken at its start)."""

    def __init__(self) -> None:
        self.n = 0
        self.regressor = np.zeros((6, N_THETA))
        self.y = np.zeros(6)
        self.basis: np.ndarray | None = None  # (12, 6, 10)
        self.sigma = np.zeros(12)
        self.base: pin.SE3 | None = None
        self.start = 0.0


class MomentumEstimator:
    """Accumulates momentum-balance rows from measurements; solves on demand."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.config = config or EstimatorConfig()
        if self.config.rows not in ROW_SELECTIONS:
            raise ValueError(f'rows: must be one of {ROW_SELECTIONS} (got {self.config.rows!r})')
        if not self.config.block > 0:
            raise ValueError(f'block: must be > 0 s (got {self.config.block!r})')
        self.model = robot.model
        self.data = self.model.createData()
        force, torque = self.config.wrench_sigma
        self._wrench_cov = np.diag([force**2] * 3 + [torque**2] * 3)
        lin, ang = self.config.row_floor
        self._floor = np.diag([lin**2] * 3 + [ang**2] * 3)
        lin, ang = self.config.row_prior
        self._prior = np.diag([lin**2] * 3 + [ang**2] * 3)
        self.reset()

    def reset(self) -> None:
        """Forget every row (the reference point is chosen again from the next sample)."""
        self.information = np.zeros((N_UNKNOWN, N_UNKNOWN))
        self.vector = np.zeros(N_UNKNOWN)
        self._bias = WalkBias()
        self._yy = 0.0
        self.rows = 0  # samples that contributed rows
        self.blocks = 0
        self.samples = 0
        self.gaps = 0
        self._dof = 0
        self._origin: np.ndarray | None = None
        self._impulse = np.zeros(6)
        self._last_stamp: float | None = None
        self._last_base: pin.SE3 | None = None
        self._block = _Block()
        self._walk_samples = 0
        self._period: float | None = None
        self._last_wrench: np.ndarray | None = None
        self._previous_wrench: np.ndarray | None = None
        self._roughness = np.zeros(6)  # mean square change of the wrench between samples
        self._lost_cov = np.zeros((6, 6))  # impulse uncertainty of lost samples, base frame
        self.bridged = 0  # samples lost inside bridged gaps
        self._dt = 0.0
        self._theta_weights: np.ndarray | None = None
        self.stamp = 0.0

    # ------------------------------------------------------------------ snapshots
    def __getstate__(self) -> dict:
        """Everything learnt so far, without the robot model (rebuilt on load)."""
        state = {k: v for k, v in self.__dict__.items() if k not in ('robot', 'model', 'data')}
        state['_last_base'] = None if self._last_base is None else self._last_base.homogeneous
        block = dict(self._block.__dict__)
        block['base'] = None if block['base'] is None else block['base'].homogeneous
        state['_block'] = block
        return state

    def snapshot(self) -> bytes:
        """Everything learnt so far, serialised: what `save` writes. Equal snapshots mean
        an identical state (the tests compare them); its length is the state's memory."""
        return pickle.dumps({'version': SNAPSHOT_VERSION, 'estimator': self.__getstate__()})

    def state_nbytes(self) -> int:
        """Bytes of the arrays the estimator holds (constant memory: this does not grow)."""
        return _array_bytes(self.__getstate__())

    def save(self, path: str | Path) -> None:
        """Write a snapshot (atomically: a crash while saving keeps the previous one)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + '.tmp')
        tmp.write_bytes(self.snapshot())
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path, robot: RobotModel) -> 'MomentumEstimator':
        """An estimator that continues from a snapshot written by `save`."""
        with Path(path).open('rb') as f:
            snapshot = pickle.load(f)  # noqa: S301 - our own file
        if snapshot.get('version') != SNAPSHOT_VERSION:
            raise ValueError(f'{path}: snapshot version {snapshot.get("version")!r}, '
                             f'expected {SNAPSHOT_VERSION}')
        state = snapshot['estimator']
        estimator = cls(robot, state['config'])
        block = _Block()
        block.__dict__.update(state.pop('_block'))
        if block.base is not None:
            block.base = pin.SE3(block.base)
        last = state.pop('_last_base')
        estimator.__dict__.update(state)
        estimator._block = block
        estimator._last_base = None if last is None else pin.SE3(last)
        return estimator

    def _about_origin(self, wrench_world: np.ndarray) -> np.ndarray:
        return shift_to_origin(wrench_world, -self._origin)

    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        """Add one sample; with rows = contact_only, samples out of contact only advance the
        impulse (the balance still needs every wrench). ValueError if it does not advance
        time (nothing is changed then)."""
        self._advance(m.stamp, m.base_position, m.base_orientation, m.base_wrench,
                      m.target_position)
        if self.config.rows == 'contact_only' and not in_contact:
            self._close_block()
            return
        h_robot = self._about_origin(robot_momentum(self.model, self.data, m.robot_q,
                                                    m.robot_v))
        pose = m.target_pose
        target = pin.SE3(pose.rotation, pose.translation - self._origin)
        block = self._block
        if block.n == 0:
            block.basis = noise_basis(target, m.target_twist)
            block.sigma = np.concatenate([m.target_pose_sigma, m.target_twist_sigma])
            block.base = self._last_base
            block.start = m.stamp
        block.regressor += momentum_regressor(target, m.target_twist)
        block.y += self._impulse - h_robot
        block.n += 1
        self.rows += 1
        if m.stamp - block.start >= self.config.block - 1e-9:
            self._close_block()

    def ingest_wrench(self, stamp: float, base_position: np.ndarray | None,
                      base_orientation: np.ndarray | None, base_wrench: np.ndarray) -> None:
        """A sample without the target's measurement (relative navigation lost for a
        moment): the impulse goes on, so rows after the outage still pair with those
        before it; no row. Ignored before the first full sample."""
        if self._origin is None:
            return
        self._advance(stamp, base_position, base_orientation, base_wrench, None)

    def _advance(self, stamp: float, base_position, base_orientation, base_wrench,
                 target_position) -> None:
        """The impulse up to `stamp` (or a break of the chain after too long a gap)."""
        if self._last_stamp is not None and not stamp > self._last_stamp:
            raise ValueError(f'time step {stamp - self._last_stamp:.9g} s <= 0 at stamp '
                             f'{stamp:.9f} s: sample refused')
        if base_position is None:  # the base pose of this sample was lost: the last one
            base = self._last_base
        else:
            base = pin.XYZQUATToSE3(np.concatenate([base_position, base_orientation]))
        if self._origin is None:
            self._origin = np.array(target_position, float)
        else:
            dt = stamp - self._last_stamp
            if dt > self.config.max_gap:
                # the wrench over the gap is unknown: what came before cannot be paired with
                # what comes after through H (theta keeps its information)
                self._close_block()
                self._forget_momentum()
                self.gaps += 1
            else:
                # the wrench of this sample was held over (last, now]: average its world form
                # over the base poses at both ends of that period
                wrench = pin.Force(base_wrench)
                world = 0.5 * (self._last_base.act(wrench).vector + base.act(wrench).vector)
                lost = self._bridge(dt, np.asarray(base_wrench, float))
                if lost:
                    # lost samples: their wrench is taken midway between the last one known
                    # and this one (the walk takes the uncertainty, `_bridge`)
                    previous = self._last_base.act(pin.Force(self._previous_wrench)).vector
                    self._impulse += lost * self._period * self._about_origin(
                        0.5 * (previous + world))
                    dt = dt - lost * self._period
                self._impulse += dt * self._about_origin(world)
                self._walk_samples += 1
        self._last_stamp, self._last_base, self.stamp = stamp, base, stamp
        self.samples += 1

    def _bridge(self, dt: float, wrench: np.ndarray) -> int:
        """Track the period and how rough the wrench is from one sample to the next; returns
        how many samples a period spanning lost ones lacks, and lets the H walk take the
        uncertainty of their stand-in wrench (the roughness, per lost sample)."""
        if self._period is None or dt < self._period:
            self._period = dt
        self._previous_wrench = self._last_wrench if self._last_wrench is not None \
            else wrench
        lost = int(round(dt / self._period)) - 1
        if self._last_wrench is not None and lost == 0:
            change = (wrench - self._last_wrench) ** 2
            self._roughness += ROUGHNESS_GAIN * (change - self._roughness)
        self._last_wrench = wrench
        if lost > 0:
            self.bridged += lost
            self._lost_cov += lost * self._period**2 * np.diag(self._roughness)
        self._dt = self._period
        return max(lost, 0)

    def _row_covariance(self, block: _Block) -> np.ndarray:
        """Noise covariance of one sample's row: the target's measurement noise through the
        regressor at the current estimate, the robot's floor, the wrench noise within."""
        if self._theta_weights is None:
            cov = self._prior.copy()
        else:
            g = block.basis @ self._theta_weights  # (12, 6): row change per noise component
            g *= block.sigma[:, None]
            cov = g.T @ g
        return cov + self._floor

    def _close_block(self) -> None:
        """Turn the current block into one averaged row, then let H walk to the next."""
        block = self._block
        if block.n == 0:
            return
        n = block.n
        regressor, y = block.regressor / n, block.y / n
        cov = self._row_covariance(block) / n
        # the impulse noise inside the block, about its mean
        transform = self._wrench_transform(block.base)
        cov += (n / 3.0) * self._dt**2 * transform @ self._wrench_cov @ transform.T
        weight = np.linalg.inv(cov)
        weight = 0.5 * (weight + weight.T)
        phi = np.zeros((6, N_UNKNOWN))
        phi[:, :N_THETA] = regressor
        phi[:, N_THETA:] = -np.eye(6)
        wphi = weight @ phi
        self.information += phi.T @ wphi
        self.vector += wphi.T @ y
        self._yy += float(y @ weight @ y)
        # the regressor noise of the block mean, per unit of each noise component
        self._bias.add(weight, block.basis * (block.sigma / np.sqrt(n))[:, None, None])
        self.blocks += 1
        self._dof += 6
        self._block = _Block()
        self._walk(transform)
        self._update_weights()

    def _wrench_transform(self, base: pin.SE3) -> np.ndarray:
        """Base-frame wrench to world axes about c0: [R 0; (p - c0)^ R  R]."""
        r = base.rotation
        t = np.zeros((6, 6))
        t[:3, :3] = t[3:, 3:] = r
        t[3:, :3] = pin.skew(base.translation - self._origin) @ r
        return t

    def _walk(self, transform: np.ndarray) -> None:
        """Let H take a random-walk step with the covariance of the impulse noise since the
        last step, and marginalise the old H: the information stays 16 x 16."""
        samples, self._walk_samples = self._walk_samples, 0
        lost, self._lost_cov = self._lost_cov, np.zeros((6, 6))
        if not (self._wrench_cov.any() or lost.any()) or samples == 0:
            return
        q = transform @ (samples * self._dt**2 * self._wrench_cov + lost) @ transform.T
        self._bias.walk(q)
        qi = np.linalg.inv(q + 1e-18 * np.eye(6))
        a, g = self.information, self.vector
        a_hh = a[_H, _H] + qi
        # joint information over [theta, H_new] after eliminating H_old
        cross = np.vstack([a[:N_THETA, _H], -qi])  # (16, 6): [theta; H_new] x H_old
        solve = np.linalg.solve(a_hh, np.hstack([cross.T, g[_H, None]]))
        new = np.zeros((N_UNKNOWN, N_UNKNOWN))
        new[:N_THETA, :N_THETA] = a[:N_THETA, :N_THETA]
        new[_H, _H] = qi
        new -= cross @ solve[:, :N_UNKNOWN]
        vector = np.concatenate([g[:N_THETA], np.zeros(6)]) - cross @ solve[:, N_UNKNOWN]
        self._yy -= float(g[_H] @ solve[:, N_UNKNOWN])
        self.information, self.vector = 0.5 * (new + new.T), vector

    def _forget_momentum(self) -> None:
        """Marginalise H with nothing known about its next value (after a gap)."""
        self._bias.forget()
        a, g = self.information, self.vector
        if not a[_H, _H].any():
            return
        a_th = a[:N_THETA, _H]
        solve = np.linalg.lstsq(a[_H, _H], np.hstack([a_th.T, g[_H, None]]), rcond=None)[0]
        new = np.zeros_like(a)
        new[:N_THETA, :N_THETA] = a[:N_THETA, :N_THETA] - a_th @ solve[:, :N_THETA]
        vector = np.zeros_like(g)
        vector[:N_THETA] = g[:N_THETA] - a_th @ solve[:, N_THETA]
        self._yy -= float(g[_H] @ solve[:, N_THETA])
        self.information, self.vector = 0.5 * (new + new.T), vector
        self._dof -= 6

    @property
    def bias(self) -> np.ndarray:
        """Expected errors-in-variables part of the theta information (subtracted)."""
        if not self.config.bias_compensation:
            return np.zeros((N_THETA, N_THETA))
        return self._bias.total()

    def _linear_solution(self) -> np.ndarray | None:
        a = self.information.copy()
        a[:N_THETA, :N_THETA] -= self.bias
        try:
            return np.linalg.solve(a, self.vector)
        except np.linalg.LinAlgError:
            return None

    def _update_weights(self) -> None:
        """Propagate the row noise through the latest physical estimate from now on."""
        if self.blocks < 4 or self.blocks % WEIGHT_UPDATE_BLOCKS:
            return
        x = self._linear_solution()
        if x is None or not np.all(np.isfinite(x)):
            return
        theta = x[:N_THETA]
        if is_physical(theta):
            self._theta_weights = theta

    def _theta_information(self, a: np.ndarray) -> np.ndarray:
        """Information about theta alone (H marginalised out): the Schur complement."""
        a_th, a_hh = a[:N_THETA, _H], a[_H, _H]
        info = a[:N_THETA, :N_THETA] - a_th @ np.linalg.lstsq(a_hh, a_th.T, rcond=None)[0]
        return 0.5 * (info + info.T)

    def solve(self) -> Estimate | None:
        """Current estimate, or None before enough rows have been seen."""
        if self.blocks < 3:
            return None
        a = self.information.copy()
        a[:N_THETA, :N_THETA] -= self.bias
        try:
            x = np.linalg.solve(a, self.vector)
        except np.linalg.LinAlgError:
            x = np.linalg.lstsq(a, self.vector, rcond=None)[0]
        theta_lin = x[:N_THETA]
        info = self._theta_information(a)
        if not (np.all(np.isfinite(theta_lin)) and np.all(np.isfinite(info))):
            return None  # nothing identifiable yet (e.g. no excitation at all)
        theta = theta_lin if is_physical(theta_lin) else project(theta_lin, info)[0]
        if not (np.all(np.isfinite(theta)) and is_physical(theta)):
            # the projection failed in the information metric (a wild early solution):
            # project in a plain metric instead, never publish a non-physical body
            theta = project(theta_lin, np.eye(N_THETA))[0]
        if not (np.all(np.isfinite(theta)) and is_physical(theta)):
            return None
        scale = np.sqrt(np.maximum(np.abs(np.diag(info)), 1e-300))
        eig = np.linalg.eigvalsh(info / np.outer(scale, scale))
        condition = float(eig[-1] / max(eig[0], 1e-300))
        dof = max(self._dof - N_UNKNOWN, 1)
        chi2_dof = self._residual(x) / dof
        try:
            # a residual larger than the noise model predicts widens the band, never narrows
            covariance = max(chi2_dof, 1.0) * np.linalg.inv(info)
        except np.linalg.LinAlgError:
            covariance = np.full((N_THETA, N_THETA), np.inf)
        std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
        cfg = self.config
        converged = bool(condition < cfg.max_condition and np.all(eig > 0)
                         and is_converged(theta, covariance, cfg.converged_rel_std))
        return Estimate(self.stamp, self.samples, theta, theta_lin, covariance, std, condition,
                        converged, is_physical(theta), float(chi2_dof))

    def _residual(self, x: np.ndarray) -> float:
        """Weighted residual sum of squares of the accumulated rows at x, from the
        information form: x^T A x - 2 x^T g + sum y^T W y."""
        a, g = self.information, self.vector
        return float(max(x @ a @ x - 2 * x @ g + self._yy, 0.0))
