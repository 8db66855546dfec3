"""Momentum-conservation estimator of the target's inertia, in information form.

Row sources (rows.py) turn each sample into six equations per source in the ten inertia
parameters theta (and a scale per source when a scale bias is estimated); information.py
accumulates them with each source's momentum H walking (a Kalman smoother in information
form). Three kinds of noise, each treated where it enters (docs/estimator.md):

- the relative-navigation noise of the target's pose and twist is in the regressor. Every
  sample row counts (blocks keep exact second moments), weighted by the inverse of its
  noise covariance propagated through the regressor at the current estimate (linear and
  angular rows, both sources, and their correlation: the regressor is common); the
  errors-in-variables bias of that noise is subtracted (bias-compensated least squares);
- the noise integrated into each source's impulse makes its H walk;
- the robot's own measurement noise is a floor on every row.

No row keeps a weight made from a wrong early estimate: the last `window` blocks are kept
as second moments and re-weighted at the latest estimate every `relinearise` blocks; a
block leaves the window (its information then final) weighted at the estimate of that
time. Memory is the window whatever the run length. The result is projected onto physical
rigid bodies; its covariance is the inverse of the information about theta.
"""

import pickle
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement
from space_id_common.noise import PRESETS
from space_id_common.parameters import (
    GROUP_INDEX,
    physical_covariance,
    physical_parameters,
    physical_std,
    principal_moments_std,
)
from space_id_common.robot import RobotModel
from space_id_common.scenario import Scenario
from space_id_estimator.consistency import is_physical, project
from space_id_estimator.information import (
    N_THETA,
    Block,
    Layout,
    block_information,
    features,
    h_walk,
    row_covariance,
    theta_bias,
    walk,
)
from space_id_estimator.rows import SOURCES, RowBuilder, Sample

ROW_SELECTIONS = ('all', 'contact_only')
SNAPSHOT_VERSION = 2
MIN_BLOCKS = 3  # closed blocks before a first estimate


@dataclass(frozen=True)
class EstimatorConfig:
    rows: str = 'all'  # all | contact_only
    sources: tuple[str, ...] = ('base_wrench',)
    block: float = 0.25  # s of samples held at one H (each sample still its own rows)
    bias_compensation: bool = True
    # per-sample noise of the measured base wrench (N, N m) and joint efforts (N m; a
    # WrenchStamped and a JointState carry no covariance, so the user states them)
    wrench_sigma: tuple[float, float] = (0.0, 0.0)
    effort_sigma: tuple[float, ...] = (0.0,) * 6
    estimate_scale: bool = False  # one scale per source (a scale bias of its sensor)
    # per-sample noise of the robot's own measurements: base position (m), base twist
    # (m/s, rad/s), joint rates (rad/s)
    state_sigma: tuple[float, ...] = (0.0,) * 15
    # a floor on every row's noise (N s, N m s), and the row noise assumed before a first
    # estimate exists to propagate the target's through
    row_floor: tuple[float, float] = (1e-3, 1e-3)
    row_prior: tuple[float, float] = (1.0, 1.0)
    max_gap: float = 0.05  # s: a longer gap in the samples breaks the impulse chain
    converged_rel_std: float = 0.05  # mass and principal-inertia deviations below it
    max_condition: float = 1e10
    window: int = 40  # blocks kept as moments and re-weighted
    relinearise: int = 4  # blocks between re-weightings of the window

    def check(self) -> None:
        """ValueError naming the first bad field."""
        if self.rows not in ROW_SELECTIONS:
            raise ValueError(f'rows: must be one of {ROW_SELECTIONS} (got {self.rows!r})')
        bad = [s for s in self.sources if s not in SOURCES]
        if bad or not self.sources or len(set(self.sources)) != len(self.sources):
            raise ValueError(f'sources: must be one or both of {", ".join(SOURCES)} '
                             f'(got {list(self.sources)!r})')
        if not self.block > 0:
            raise ValueError(f'block: must be > 0 s (got {self.block!r})')
        for name in ('wrench_sigma', 'effort_sigma', 'state_sigma', 'row_floor',
                     'row_prior'):
            values = np.asarray(getattr(self, name), float)
            if not np.all(np.isfinite(values)) or np.any(values < 0):
                raise ValueError(f'{name}: must be finite and >= 0 (got {list(values)!r})')
        for name, size in (('effort_sigma', 6), ('state_sigma', 15)):
            if len(getattr(self, name)) != size:
                raise ValueError(f'{name}: needs {size} values '
                                 f'(got {len(getattr(self, name))})')
        if self.window < 1 or self.relinearise < 1:
            raise ValueError('window and relinearise: must be >= 1 block')


def preset_config(noise: str, sources: tuple[str, ...] = ('base_wrench',),
                  rows: str = 'all', **overrides) -> EstimatorConfig:
    """The estimator's configuration for sensors with the noise of a preset (what a user
    states for sensors that publish no covariance); a preset with scale biases has them
    estimated. ValueError naming a bad value."""
    if noise not in PRESETS:
        raise ValueError(f'noise: must be one of {", ".join(PRESETS)} (got {noise!r})')
    preset = PRESETS[noise]
    config = EstimatorConfig(
        rows=rows, sources=tuple(sources),
        wrench_sigma=(preset.base_force, preset.base_torque),
        effort_sigma=tuple(preset.effort_sigma.tolist()),
        state_sigma=tuple(np.repeat([preset.base_position, preset.base_linear_velocity,
                                     preset.base_angular_velocity, preset.joint_velocity],
                                    [3, 3, 3, 6]).tolist()),
        estimate_scale=bool(preset.wrench_scale_bias or preset.effort_scale_bias),
        **overrides)
    config.check()
    return config


def estimator_config(scenario: Scenario) -> EstimatorConfig:
    """The estimator's configuration for a scenario: its rows and sources, and the sensor
    noise of its preset."""
    return preset_config(scenario.noise, scenario.estimator.sources, scenario.estimator.rows)


@dataclass(frozen=True)
class Estimate:
    """The estimate as theta and as mass / CoM / inertia about the CoM, with uncertainty."""

    stamp: float
    samples: int
    theta: np.ndarray  # physically consistent
    theta_linear: np.ndarray  # the bias-compensated linear solution before projection
    covariance: np.ndarray  # (10, 10), widened by chi2/dof when that exceeds 1
    std: np.ndarray  # (10,)
    condition: float
    converged: bool
    physical: bool
    chi2_dof: float  # weighted residual per degree of freedom (about 1 if the noise is right)
    information_covariance: np.ndarray = field(repr=False)  # (10, 10), not widened
    scale: np.ndarray = field(default_factory=lambda: np.ones(0))  # per source, if estimated
    scale_std: np.ndarray = field(default_factory=lambda: np.zeros(0))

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

    @property
    def bound(self) -> dict:
        """The linearised Cramér-Rao floor of the rows at this estimate (bound.py's)."""
        return error_bounds(self.theta, self.information_covariance)


def error_bounds(theta: np.ndarray, covariance: np.ndarray) -> dict:
    """RMS errors a covariance of theta implies, in the report's terms: relative mass,
    CoM distance (m), relative Frobenius norm of the inertia about the CoM."""
    values = physical_parameters(theta)
    cov = physical_covariance(theta, covariance)
    com, inertia = GROUP_INDEX['com'], GROUP_INDEX['inertia']
    weights = np.array([1.0, 2.0, 1.0, 2.0, 2.0, 1.0])  # off-diagonals count twice
    norm = np.sqrt(np.sum(weights * values[inertia] ** 2))
    return {'mass_rel': float(np.sqrt(max(cov[0, 0], 0.0)) / values[0]),
            'com_m': float(np.sqrt(max(np.trace(cov[np.ix_(com, com)]), 0.0))),
            'inertia_rel_fro': float(np.sqrt(max(np.sum(weights * np.diag(
                cov[np.ix_(inertia, inertia)])), 0.0)) / norm)}


def is_converged(theta: np.ndarray, covariance: np.ndarray, rel_std: float) -> bool:
    """Whether the mass and the three principal moments of inertia about the CoM are each
    known to better than `rel_std` (one sigma, relative): what docs/estimator.md
    promises."""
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


@dataclass
class _Accumulated:
    """The information over [theta, c, H] and the errors-in-variables bias."""

    a: np.ndarray
    g: np.ndarray
    yy: float
    bias: np.ndarray
    h_info: np.ndarray  # H-only filtered information (the bias smoother's forward pass)


class MomentumEstimator:
    """Accumulates momentum-balance rows from measurements; solves on demand."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.config = config or EstimatorConfig()
        self.config.check()
        self.layout = Layout(len(self.config.sources))
        force, torque = self.config.wrench_sigma
        lin, ang = self.config.row_floor
        self._floor = np.diag([lin**2] * 3 + [ang**2] * 3)
        lin, ang = self.config.row_prior
        self._prior = np.diag([lin**2] * 3 + [ang**2] * 3)
        self._state_sigma = np.asarray(self.config.state_sigma, float)
        self._builder_args = (np.repeat([force, torque], 3),
                              np.asarray(self.config.effort_sigma, float))
        self.reset()

    def reset(self) -> None:
        """Forget every row (the reference point is chosen again from the next sample)."""
        cfg, lay = self.config, self.layout
        self.builder = RowBuilder(self.robot, cfg.sources, *self._builder_args, cfg.max_gap)
        self.prefix = _Accumulated(np.zeros((lay.n, lay.n)), np.zeros(lay.n), 0.0,
                                   np.zeros((lay.n_static, lay.n_static)),
                                   np.zeros((lay.rows, lay.rows)))
        self.window: deque[Block] = deque()
        self.total = self.prefix  # prefix and window, each block at its cached weight
        self._block: Block | None = None
        self._pending_walk = np.zeros((lay.s, 6, 6))
        self._pending_broken = np.zeros(lay.s, bool)
        self._theta_weights: np.ndarray | None = None
        self._dof = -lay.n  # rows minus unknowns
        self._cache: tuple | None = None
        self.rows = 0  # samples that contributed rows
        self.blocks = 0
        self.samples = 0
        self.gaps = 0
        self.stamp = 0.0

    @property
    def bridged(self) -> int:
        """Samples lost inside bridged gaps."""
        return self.builder.bridged

    # ------------------------------------------------------------------ snapshots
    def __getstate__(self) -> dict:
        """Everything learnt so far, without the robot model (rebuilt on load)."""
        state = dict(self.__dict__)
        state.pop('robot')
        state.pop('_cache')  # derived
        state['builder'] = None
        builder = self.builder
        state['_builder_state'] = {'c0': builder.c0, 'stamp': builder.stamp, 'sources': [
            {k: v for k, v in vars(s).items() if k not in ('model', 'data')}
            for s in builder.sources]}
        return state

    def snapshot(self) -> bytes:
        """Everything learnt so far, serialised: what `save` writes. Equal snapshots mean
        an identical state (the tests compare them)."""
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
        builder_state = state.pop('_builder_state')
        state['_cache'] = None
        builder = estimator.builder
        state['builder'] = builder
        estimator.__dict__.update(state)
        builder.c0, builder.stamp = builder_state['c0'], builder_state['stamp']
        for source, values in zip(builder.sources, builder_state['sources'], strict=True):
            source.__dict__.update(values)
        return estimator

    # ------------------------------------------------------------------ ingest
    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        """Add one sample; with rows = contact_only, samples out of contact only advance the
        impulses (the balance still needs every input). ValueError if it does not advance
        time (nothing is changed then)."""
        sample = self.builder.add(m, in_contact)
        self.samples += 1
        self.stamp = m.stamp
        self.gaps += int(sample.broken.any())
        if self.config.rows == 'contact_only' and not in_contact:
            self._pending_walk += sample.walk
            self._pending_broken |= sample.broken
            self._close_block()
            return
        if self._pending_walk.any() or self._pending_broken.any():
            sample.walk = sample.walk + self._pending_walk
            sample.broken = sample.broken | self._pending_broken
            self._pending_walk = np.zeros_like(self._pending_walk)
            self._pending_broken = np.zeros_like(self._pending_broken)
        if sample.broken.any():
            self._close_block()  # a break falls between blocks
        block = self._block
        if block is None:
            block = self._block = Block(self.layout, sample)
        block.add(features(sample, self.layout), sample)
        self.rows += 1
        if sample.stamp - block.start >= self.config.block - 1e-9:
            self._close_block()

    def ingest_wrench(self, stamp: float, base_position: np.ndarray | None,
                      base_orientation: np.ndarray | None, base_wrench: np.ndarray) -> None:
        """A sample without the target's measurement: the impulses go on, no row."""
        if self.builder.c0 is None:
            return
        self.builder.add_wrench(stamp, base_position, base_orientation, base_wrench)
        self.samples += 1
        self.stamp = stamp

    def _close_block(self) -> None:
        block = self._block
        if block is None:
            return
        self._block = None
        self._weigh(block, self._theta_weights)
        self.total = self._step(self.total, block)
        self.window.append(block)
        self.blocks += 1
        self._dof += self.layout.rows * block.n - 6 * int(block.broken.sum())
        self._cache = None
        if self.blocks >= MIN_BLOCKS and self.blocks % self.config.relinearise == 0:
            self._relinearise()
        while len(self.window) > self.config.window:
            self._fold_oldest()

    # ------------------------------------------------------------------ weighting
    def _weigh(self, block: Block, theta: np.ndarray | None) -> None:
        """The block's row weight at theta and its information with it."""
        cov = row_covariance(block.basis, block.sigma, theta, block.state_map,
                             self._state_sigma, self._floor, block.per_sample_walk(),
                             self._prior, self.layout)
        weight = np.linalg.inv(cov)
        block.weight = 0.5 * (weight + weight.T)
        block.contribution = block_information(block, block.weight, self.layout)

    def _step(self, acc: _Accumulated, block: Block) -> _Accumulated:
        """`acc` walked to the block and the block's rows added (its cached weight)."""
        lay = self.layout
        a, g, yy = walk(acc.a, acc.g, acc.yy, block.walk, block.broken, lay)
        ab, gb, yb = block.contribution
        info = h_walk(acc.h_info, block.walk, block.broken, lay) + block.n * block.weight
        return _Accumulated(a + ab, g + gb, yy + yb, acc.bias, info)

    def _smooth(self) -> np.ndarray:
        """Each window block's smoothed H covariance (fixed lag: the window), and the
        errors-in-variables bias of the prefix and the window."""
        lay = self.layout
        filtered, info = [], self.prefix.h_info
        for block in self.window:
            info = h_walk(info, block.walk, block.broken, lay) + block.n * block.weight
            filtered.append(info)
        back = np.zeros((lay.rows, lay.rows))
        bias = self.prefix.bias.copy()
        for j in range(len(filtered) - 1, -1, -1):
            block = self.window[j]
            block.smoothed = np.linalg.inv(filtered[j] + back + 1e-12 * np.eye(lay.rows))
            back = h_walk(back + block.n * block.weight, block.walk, block.broken, lay)
            if self.config.bias_compensation:
                bias += theta_bias(block, block.weight, block.smoothed, lay)
        return bias

    def _fold_oldest(self) -> None:
        """The oldest window block becomes final with the weight it has (that of the
        latest re-weighting), its bias with the smoothed covariance of that time."""
        block = self.window.popleft()
        if block.smoothed is None:
            self.window.appendleft(block)
            self._smooth()
            block = self.window.popleft()
        prefix = self._step(self.prefix, block)
        if self.config.bias_compensation:
            prefix.bias = prefix.bias + theta_bias(block, block.weight, block.smoothed,
                                                   self.layout)
        self.prefix = prefix
        self._cache = None

    def _reweigh(self, theta: np.ndarray | None) -> None:
        """Every window block weighted at theta; the total accumulated again."""
        total = self.prefix
        for block in self.window:
            self._weigh(block, theta)
            total = self._step(total, block)
        self.total = total

    def _relinearise(self) -> None:
        """Weights from the latest estimate: the window re-weighted (twice while the first
        estimates move fast)."""
        for _ in range(2 if self._theta_weights is None else 1):
            estimate = self._solve()
            if estimate is None:
                return
            self._theta_weights = estimate.theta.copy()
            self._reweigh(self._theta_weights)
        self._smooth()
        self._cache = None

    # ------------------------------------------------------------------ solving
    def solve(self) -> Estimate | None:
        """Current estimate, or None before enough rows have been seen (read-only: the
        state and every later estimate are the same whether or not it is called)."""
        if self._cache is None:
            self._cache = (self._solve(),)
        return self._cache[0]

    def _bias_now(self) -> np.ndarray:
        """The bias of the prefix and the window, without touching the cached smoothing."""
        if not self.config.bias_compensation:
            return np.zeros_like(self.prefix.bias)
        saved = [block.smoothed for block in self.window]
        bias = self._smooth()
        for block, smoothed in zip(self.window, saved, strict=True):
            block.smoothed = smoothed
        return bias

    def _static_system(self, acc: _Accumulated) -> tuple:
        """The system over the unknowns solved for: [theta, (c), H], with the scales fixed
        at 1 unless estimated; returns (A, g, yy, index of the kept static unknowns)."""
        lay = self.layout
        a, g, yy = acc.a.copy(), acc.g.copy(), acc.yy
        a[:lay.n_static, :lay.n_static] -= acc.bias
        if self.config.estimate_scale:
            return a, g, yy, np.arange(lay.n_static), acc
        fixed = np.array([lay.scale(i) for i in range(lay.s)])
        keep = np.setdiff1d(np.arange(lay.n), fixed)
        ones = np.ones(len(fixed))
        g_k = g[keep] - a[np.ix_(keep, fixed)] @ ones
        yy = yy - 2.0 * float(g[fixed] @ ones) + float(ones @ a[np.ix_(fixed, fixed)] @ ones)
        return a[np.ix_(keep, keep)], g_k, yy, np.arange(N_THETA), acc

    def _solve(self) -> Estimate | None:
        if self.blocks < MIN_BLOCKS:
            return None
        acc = _Accumulated(self.total.a, self.total.g, self.total.yy, self._bias_now(),
                           self.total.h_info)
        a, g, yy, static, acc = self._static_system(acc)
        n_static = len(static)
        try:
            x = np.linalg.solve(a, g)
        except np.linalg.LinAlgError:
            x = np.linalg.lstsq(a, g, rcond=None)[0]
        # the information about the static unknowns, the H marginalised
        a_sh, a_hh = a[:n_static, n_static:], a[n_static:, n_static:]
        info = a[:n_static, :n_static] - a_sh @ np.linalg.lstsq(a_hh, a_sh.T, rcond=None)[0]
        info = 0.5 * (info + info.T)
        theta_lin = x[:N_THETA]
        if not (np.all(np.isfinite(theta_lin)) and np.all(np.isfinite(info))):
            return None  # nothing identifiable yet (e.g. no excitation at all)
        theta_info = self._theta_marginal(info)
        theta = theta_lin if is_physical(theta_lin) else project(theta_lin, theta_info)[0]
        if not (np.all(np.isfinite(theta)) and is_physical(theta)):
            # the projection failed in the information metric (a wild early solution):
            # project in a plain metric instead, never publish a non-physical body
            theta = project(theta_lin, np.eye(N_THETA))[0]
        if not (np.all(np.isfinite(theta)) and is_physical(theta)):
            return None
        scale = np.sqrt(np.maximum(np.abs(np.diag(theta_info)), 1e-300))
        eig = np.linalg.eigvalsh(theta_info / np.outer(scale, scale))
        condition = float(eig[-1] / max(eig[0], 1e-300))
        # residual of the rows at the solution (the bias is not data)
        a_data = a.copy()
        a_data[:n_static, :n_static] += acc.bias[np.ix_(static, static)]
        chi2 = max(float(x @ a_data @ x - 2 * x @ g + yy), 0.0)
        chi2_dof = chi2 / max(self._dof, 1)
        try:
            full = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            full = np.full_like(info, np.inf)
        bare = full[:N_THETA, :N_THETA]
        covariance = max(chi2_dof, 1.0) * bare  # a residual too large widens, never narrows
        std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
        cfg = self.config
        converged = bool(condition < cfg.max_condition and np.all(eig > 0)
                         and is_converged(theta, covariance, cfg.converged_rel_std))
        scales = x[N_THETA:n_static] if cfg.estimate_scale else np.ones(0)
        scales_std = (np.sqrt(np.maximum(np.diag(full)[N_THETA:], 0.0)) * max(chi2_dof, 1.0)
                      ** 0.5 if cfg.estimate_scale else np.zeros(0))
        return Estimate(self.stamp, self.samples, theta, theta_lin, covariance, std,
                        condition, converged, is_physical(theta), chi2_dof, bare, scales,
                        scales_std)

    @staticmethod
    def _theta_marginal(info: np.ndarray) -> np.ndarray:
        """The information about theta alone (the scales, if any, marginalised)."""
        if len(info) == N_THETA:
            return info
        a_tc, a_cc = info[:N_THETA, N_THETA:], info[N_THETA:, N_THETA:]
        out = info[:N_THETA, :N_THETA] - a_tc @ np.linalg.lstsq(a_cc, a_tc.T, rcond=None)[0]
        return 0.5 * (out + out.T)


__all__ = ['Estimate', 'EstimatorConfig', 'MomentumEstimator', 'Sample', 'error_bounds',
           'estimator_config', 'is_converged', 'preset_config']
