"""Momentum-conservation estimator of the target's inertia, in information form
(docs/estimator.md, Equations: the whole of E1-E9).

Row sources (rows.py) turn each sample into six equations per source in the ten inertia
parameters theta (and a scale per source when a scale bias is estimated); information.py
accumulates them with each source's momentum H walking (a Kalman smoother in information
form). Three kinds of noise, each treated where it enters (docs/estimator.md):

- the relative-navigation noise of the target's pose and twist is in the regressor. Each
  block's mean row is weighted by the inverse of its noise covariance propagated through
  the regressor at the current estimate (linear and angular rows, both sources, and their
  correlation: the regressor is common), and the errors-in-variables bias of that noise is
  subtracted (bias-compensated least squares, information.py's `theta_bias`, with the
  momenta's smoothed covariance over the window);
- the noise integrated into each source's impulse makes its H walk;
- the robot's own measurement noise is a floor on every row.

The last `window` blocks are kept as mean rows and re-weighted (their bias re-smoothed)
at the latest estimate every `relinearise` s; a block leaves the window (its equations
then final) with the weight of the estimate of that time, so memory is the window whatever
the run length. Offline, `hold_weights` weighs every row at a first pass's estimate
(passes.py). The result is projected onto physical rigid bodies; its covariance is the
inverse of the information about theta.
"""

import pickle
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from space_id_common.measurements import Measurement, Reading, readings_of
from space_id_common.noise import PRESETS
from space_id_common.parameters import (
    GROUP_INDEX,
    physical_covariance,
    physical_parameters,
    physical_std,
    principal_moments_std,
)
from space_id_common.robot import RobotModel
from space_id_common.scenario import NAVIGATION_SENSORS
from space_id_estimator.consistency import MAX_EVALUATIONS, is_physical, project
from space_id_estimator.information import (
    N_THETA,
    Block,
    Layout,
    NormalEquations,
    block_information,
    h_start,
    h_step,
    row_covariance,
    smooth_biases,
    theta_bias,
    walk,
    walk_step,
)
from space_id_estimator.rows import SOURCES, RowBatch, RowBuilder, carry_left_out

ROW_SELECTIONS = ('all', 'contact_only')
# the estimator's models of the navigation (scenario.NAVIGATION_SENSORS: an odometry with a
# twist, or poses only): the momentum rows (E2, a twist needed) or the motion model
# (E11-E13, motion.py)
MODELS = ('momentum', 'motion')
SNAPSHOT_VERSION = 8
MIN_BLOCKS = 3  # closed blocks before a first estimate
ROUGH_EVALUATIONS = 40  # of a projection for the weights (a published one: MAX_EVALUATIONS)
# the largest share of the information about theta the bias correction may take in any
# direction (near it the correction would amplify its own errors; docs/estimator.md)
MAX_BIAS_SHARE = 0.75
STATE_BASE = 9  # state_sigma's base part: position (3), linear (3) and angular (3) velocity


@dataclass(frozen=True)
class EstimatorConfig:
    rows: str = 'all'  # all | contact_only
    sources: tuple[str, ...] = ('base_wrench',)
    block: float = 0.5  # s of samples held at one H (chosen by measurement: docs/estimator.md)
    # a block ends early once the target's momentum has changed by this many of one
    # sample's row noise (an impact: short blocks keep what the change tells)
    split: float = 10.0
    # the errors-in-variables bias of the navigation noise subtracted (False: the plain
    # least squares, biased by it)
    bias_compensation: bool = True
    # per-sample noise of the measured base wrench (N, N m) and joint efforts (N m; a
    # WrenchStamped and a JointState carry no covariance, so the user states them)
    wrench_sigma: tuple[float, float] = (0.0, 0.0)
    effort_sigma: tuple[float, ...] = (0.0,) * 6  # one per joint of the robot
    estimate_scale: bool = False  # one scale per source (a scale bias of its sensor)
    # per-sample noise of the robot's own measurements: base position (m), base twist
    # (m/s, rad/s), joint rates (rad/s): STATE_BASE values and one per joint
    state_sigma: tuple[float, ...] = (0.0,) * 15
    # the relative navigation's noise (pose: position m, attitude rad; twist: m/s, rad/s),
    # used where a message's covariance is empty (all zero): a stack's stated figures
    navigation_sigma: tuple[float, ...] = (0.0,) * 12
    # a floor on every row's noise (N s, N m s), and the row noise assumed before a first
    # estimate exists to propagate the target's through
    row_floor: tuple[float, float] = (1e-3, 1e-3)
    row_prior: tuple[float, float] = (1.0, 1.0)
    max_gap: float = 0.05  # s: a longer gap in the samples breaks the impulse chain
    converged_rel_std: float = 0.05  # mass and principal-inertia deviations below it
    max_condition: float = 1e10
    window: float = 10.0  # s of the latest blocks kept as moments and re-weighted
    # s to the first re-weighting of the window; the interval doubles up to `window` (the
    # first estimates move fast, later ones hardly: every block is re-weighted at least
    # once while in the window)
    relinearise: float = 1.0
    navigation: str = 'target_odom'  # NAVIGATION_SENSORS
    model: str = 'momentum'  # MODELS; poses only take the motion model
    knot_step: float = 0.04  # s between the motion model's knots (docs/estimator.md)
    # s: the motion model averages the navigation samples of each cell this long into one
    pose_step: float = 0.05

    def check(self) -> None:
        """ValueError naming the first bad field."""
        if self.navigation not in NAVIGATION_SENSORS:
            raise ValueError(f'navigation: must be one of {", ".join(NAVIGATION_SENSORS)} '
                             f'(got {self.navigation!r})')
        if self.model not in MODELS:
            raise ValueError(f'model: must be one of {", ".join(MODELS)} (got {self.model!r})')
        if self.navigation == 'target_pose' and self.model != 'motion':
            raise ValueError('model: navigation target_pose (poses only, no twist) takes the '
                             f'motion model (got {self.model!r})')
        if not self.knot_step > 0:
            raise ValueError(f'knot_step: must be > 0 s (got {self.knot_step!r})')
        if not self.pose_step > 0:
            raise ValueError(f'pose_step: must be > 0 s (got {self.pose_step!r})')
        if self.rows not in ROW_SELECTIONS:
            raise ValueError(f'rows: must be one of {ROW_SELECTIONS} (got {self.rows!r})')
        bad = [s for s in self.sources if s not in SOURCES]
        if bad or not self.sources or len(set(self.sources)) != len(self.sources):
            raise ValueError(f'sources: must be one or both of {", ".join(SOURCES)} '
                             f'(got {list(self.sources)!r})')
        if not self.block > 0:
            raise ValueError(f'block: must be > 0 s (got {self.block!r})')
        for name in ('wrench_sigma', 'effort_sigma', 'state_sigma', 'navigation_sigma',
                     'row_floor', 'row_prior'):
            values = np.asarray(getattr(self, name), float)
            if not np.all(np.isfinite(values)) or np.any(values < 0):
                raise ValueError(f'{name}: must be finite and >= 0 (got {list(values)!r})')
        for name, size in (('wrench_sigma', 2), ('navigation_sigma', 12)):
            if len(getattr(self, name)) != size:
                raise ValueError(f'{name}: needs {size} values '
                                 f'(got {len(getattr(self, name))})')
        if len(self.state_sigma) != STATE_BASE + len(self.effort_sigma):
            raise ValueError(f'state_sigma: needs {STATE_BASE} values and one per joint, as '
                             f'effort_sigma has ({STATE_BASE} + {len(self.effort_sigma)}; '
                             f'got {len(self.state_sigma)})')
        if not (self.window > 0 and self.relinearise > 0):
            raise ValueError('window and relinearise: must be > 0 s')


def preset_config(noise: str, sources: tuple[str, ...] = ('base_wrench',),
                  rows: str = 'all', joints: int = 6, **overrides) -> EstimatorConfig:
    """The estimator's configuration for sensors with the noise of a preset (what a user
    states for sensors that publish no covariance), for a robot of `joints` joints; a preset
    with scale biases has them estimated. ValueError naming a bad value."""
    if noise not in PRESETS:
        raise ValueError(f'noise: must be one of {", ".join(PRESETS)} (got {noise!r})')
    preset = PRESETS[noise]
    values = {
        'rows': rows, 'sources': tuple(sources),
        'wrench_sigma': (preset.base_force, preset.base_torque),
        'effort_sigma': tuple(preset.effort_sigma_for(joints).tolist()),
        'state_sigma': tuple(np.repeat([preset.base_position, preset.base_linear_velocity,
                                        preset.base_angular_velocity, preset.joint_velocity],
                                       [3, 3, 3, joints]).tolist()),
        'navigation_sigma': tuple(np.concatenate([preset.target_pose_sigma,
                                                  preset.target_twist_sigma]).tolist()),
        'estimate_scale': bool(preset.wrench_scale_bias or preset.effort_scale_bias)}
    stated = overrides.get('effort_sigma')
    if stated is not None and len(stated) != joints:
        raise ValueError(f'effort_sigma: needs one value per joint of the robot ({joints}; '
                         f'got {len(stated)})')
    stated = overrides.get('state_sigma')
    if stated is not None and len(stated) != STATE_BASE + joints:
        raise ValueError(f'state_sigma: needs {STATE_BASE} values (base position m, linear '
                         f'm/s and angular rad/s velocity, 3 each) and one per joint rate '
                         f'({STATE_BASE} + {joints}; got {len(stated)})')
    config = EstimatorConfig(**{**values, **overrides})
    config.check()
    return config


def navigation_noise(reading: Reading, config: 'EstimatorConfig',
                     counts: Counter) -> Reading:
    """The navigation sample with the noise it is weighed by: its own sigma where it has one
    (a message's filled covariance, the sim's), else (None: a message whose covariance was
    empty) the configured `navigation_sigma`; counted in `counts` (pose_message,
    pose_stated, twist_message, twist_stated: samples of each; a pose-only sample has no
    twist part)."""
    v = reading.values
    stated = np.asarray(config.navigation_sigma, float)
    filled = {}
    parts = (('pose', 'target_pose_sigma', stated[:6]),
             ('twist', 'target_twist_sigma', stated[6:]))
    for part, key, fallback in parts:
        if part == 'twist' and v.get('target_twist') is None:
            continue
        empty = v.get(key) is None
        counts[f'{part}_{"stated" if empty else "message"}'] += 1
        if empty:
            filled[key] = fallback
    return Reading(reading.sensor, reading.stamp_ns, {**v, **filled}) if filled else reading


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
    # estimated sensor scales: measured = acting / c (the base wrench's, then the joint
    # efforts'; with one source, its own), when scales are estimated
    scale: np.ndarray = field(default_factory=lambda: np.ones(0))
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
    CoM distance (m), relative Frobenius norm of the inertia about the CoM; and `std`, the
    standard deviation of each physical parameter (parameters.py's order)."""
    values = physical_parameters(theta)
    cov = physical_covariance(theta, covariance)
    com, inertia = GROUP_INDEX['com'], GROUP_INDEX['inertia']
    weights = np.array([1.0, 2.0, 1.0, 2.0, 2.0, 1.0])  # off-diagonals count twice
    norm = np.sqrt(np.sum(weights * values[inertia] ** 2))
    return {'mass_rel': float(np.sqrt(max(cov[0, 0], 0.0)) / values[0]),
            'com_m': float(np.sqrt(max(np.trace(cov[np.ix_(com, com)]), 0.0))),
            'inertia_rel_fro': float(np.sqrt(max(np.sum(weights * np.diag(
                cov[np.ix_(inertia, inertia)])), 0.0)) / norm),
            'std': np.sqrt(np.maximum(np.diag(cov), 0.0)).tolist()}


ACCURACY_KEYS = {'mass': 'mass_rel', 'com': 'com_m', 'inertia': 'inertia_rel_fro'}


def identification(estimate: 'Estimate | None', accuracy) -> dict:
    """The estimator's progress against the accuracy asked for (scenario estimator.accuracy):
    the 3-sigma of each group from the estimate's own covariance, and whether every one is
    within its target (a physical estimate only). This is what the controller releases on."""
    if estimate is None:
        return {'stamp': None, 'reached': False, 'three_sigma': None}
    sigma = error_bounds(estimate.theta, estimate.covariance)
    three = {group: 3.0 * sigma[key] for group, key in ACCURACY_KEYS.items()}
    reached = bool(accuracy is not None and estimate.physical and all(
        np.isfinite(three[g]) and three[g] <= getattr(accuracy, g) for g in ACCURACY_KEYS))
    return {'stamp': estimate.stamp, 'reached': reached, 'three_sigma': three}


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


def _state_size(obj) -> tuple[int, int]:
    """(bytes of the numpy arrays, entries of the containers) inside a nest of dicts,
    sequences and plain objects: growth of either is a leak."""
    if isinstance(obj, np.ndarray):
        return obj.nbytes, 0
    if isinstance(obj, dict):
        entries, parts = len(obj), obj.values()
    elif isinstance(obj, list | tuple | deque):
        entries, parts = len(obj), obj
    elif hasattr(obj, '__dict__') or hasattr(type(obj), '__slots__'):
        state = obj.__getstate__()  # what a snapshot keeps (derived caches left out)
        entries = 0
        parts = [p for p in (state if isinstance(state, tuple) else (state,)) if p is not None]
    else:
        return 0, 0
    sizes = [_state_size(part) for part in parts]
    return sum(n for n, _ in sizes), entries + sum(e for _, e in sizes)


@dataclass(frozen=True)
class RowSetup:
    """What the rows of a configuration take, for the estimator and the bound alike: the
    unknowns' layout, the row builder's sensor sigmas, the row noise floor and prior (6 x 6
    covariances) and the robot state's sigmas (docs/estimator.md, Equations)."""

    robot: RobotModel
    config: EstimatorConfig
    layout: Layout
    wrench_sigma: np.ndarray  # (6,) force, torque
    effort_sigma: np.ndarray  # (joints,)
    floor: np.ndarray
    prior: np.ndarray
    state_sigma: np.ndarray

    @classmethod
    def of(cls, robot: RobotModel, config: EstimatorConfig) -> 'RowSetup':
        """ValueError naming a bad field of `config`, or a noise sized for another robot."""
        config.check()
        joints = len(robot.arm_v_index)
        if len(config.effort_sigma) != joints:
            raise ValueError(f'effort_sigma: needs one value per joint of the robot ({joints}: '
                             f'{list(robot.joint_names)}; got {len(config.effort_sigma)})')
        force, torque = config.wrench_sigma
        (floor_lin, floor_ang), (prior_lin, prior_ang) = config.row_floor, config.row_prior
        return cls(robot, config, Layout(len(config.sources), config.estimate_scale),
                   np.repeat([force, torque], 3), np.asarray(config.effort_sigma, float),
                   np.diag([floor_lin**2] * 3 + [floor_ang**2] * 3),
                   np.diag([prior_lin**2] * 3 + [prior_ang**2] * 3),
                   np.asarray(config.state_sigma, float))

    def builder(self) -> RowBuilder:
        """A fresh row builder of the configured sources."""
        return RowBuilder(self.robot, self.config.sources, self.wrench_sigma,
                          self.effort_sigma, self.config.max_gap)


class StreamEstimator:
    """What both estimators share: the sensor streams taken into rows, block by block
    (`_add_rows` takes them), and saving and resuming (`robot`, `setup` and `builder`
    rebuilt on load: the node's state file)."""

    model = 'momentum'
    knot_step: float | None = None  # rows at knots between the samples too (the motion model)

    @property
    def bridged(self) -> int:
        """Samples lost inside bridged gaps."""
        return self.builder.bridged

    @property
    def pending(self) -> int:
        """Navigation samples waiting for their block (less than a block's worth)."""
        return len(self.builder.pending())

    def ingest_reading(self, reading: Reading, in_contact: bool = True) -> None:
        """Add one sensor's message (the streams in stamp order: merge.py); with rows =
        contact_only, the rows of navigation samples out of contact are left out (their
        impulses still count: the balance needs every input). ValueError if it is not
        after the last of its sensor (nothing is changed then)."""
        navigation = reading.sensor == self.config.navigation
        if navigation:
            reading = navigation_noise(reading, self.config, self.noise_from)
        elif reading.sensor in NAVIGATION_SENSORS:
            return  # the other navigation: not the one configured
        self.builder.add_reading(reading, in_contact)
        if navigation:
            self.samples += 1
        self.stamp = max(self.stamp, reading.stamp)
        self._process()

    def _process(self) -> None:
        """Make the rows of every block's worth of navigation samples the streams cover."""
        span = self.config.block - 1e-9
        while True:
            pending = self.builder.pending()
            if not pending or pending[-1] - pending[0] < span:
                return
            until = next(t for t in pending if t - pending[0] >= span)
            if not self.builder.ready(until):
                return
            rows = self.builder.rows(until, self.knot_step)
            if rows is not None:  # None: every sample inside a gap of the robot's streams
                self._add_rows(rows)

    def _flush(self) -> None:
        """The rows of the navigation samples still pending where every stream covers them
        (less than a block's worth: the end of a stream)."""
        pending = self.builder.pending()
        if pending and self.builder.ready(pending[-1]):
            rows = self.builder.rows(pending[-1], self.knot_step)
            if rows is not None:
                self._add_rows(rows)


    # ------------------------------------------------------------------ snapshots
    def __getstate__(self) -> dict:
        """Everything learnt so far, without the robot model (rebuilt on load)."""
        state = dict(self.__dict__)
        state.pop('robot')
        state.pop('setup')  # the configuration's (rebuilt with the robot on load)
        state.pop('_cache')  # derived
        state['builder'] = None
        builder = self.builder
        state['_builder_state'] = {k: v for k, v in vars(builder).items()
                                   if k not in ('robot', 'model', 'data')}
        return state

    def snapshot(self) -> bytes:
        """Everything learnt so far, serialised: what `save` writes. Equal snapshots mean
        an identical state (the tests compare them)."""
        return pickle.dumps({'version': SNAPSHOT_VERSION, 'model': self.model,
                             'estimator': self.__getstate__()})

    def state_size(self) -> tuple[int, int]:
        """Bytes of the arrays and entries of the containers the estimator holds (constant
        memory: neither grows once the window is full)."""
        return _state_size(self.__getstate__())

    def save(self, path: str | Path) -> None:
        """Write a snapshot (atomically: a crash while saving keeps the previous one)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + '.tmp')
        tmp.write_bytes(self.snapshot())
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path, robot: RobotModel):
        """An estimator that continues from a snapshot written by `save`."""
        with Path(path).open('rb') as f:
            snapshot = pickle.load(f)  # noqa: S301 - our own file
        if snapshot.get('version') != SNAPSHOT_VERSION or \
                snapshot.get('model', 'momentum') != cls.model:
            raise ValueError(f'{path}: snapshot version {snapshot.get("version")!r} of the '
                             f'{snapshot.get("model", "momentum")} model, expected '
                             f'{SNAPSHOT_VERSION} of the {cls.model} model')
        state = snapshot['estimator']
        estimator = cls(robot, state['config'])
        builder_state = state.pop('_builder_state')
        state['_cache'] = None
        builder = estimator.builder
        state['builder'] = builder
        estimator.__dict__.update(state)
        builder.__dict__.update(builder_state)
        return estimator


class MomentumEstimator(StreamEstimator):
    """Accumulates momentum-balance rows from measurements; solves on demand."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.robot = robot
        self.config = config or EstimatorConfig()
        self.setup = RowSetup.of(robot, self.config)
        self.layout = self.setup.layout
        self._floor, self._prior = self.setup.floor, self.setup.prior
        self._state_sigma = self.setup.state_sigma
        self.reset()

    def reset(self) -> None:
        """Forget every row (the reference point is chosen again from the next sample)."""
        lay = self.layout
        self.builder = self.setup.builder()
        # navigation noise components weighed by their message's covariance, or by the
        # stated figures (an empty covariance)
        self.noise_from: Counter = Counter()
        self.prefix = NormalEquations.zero(lay.n)
        self.window: deque[Block] = deque()
        self.total = self.prefix  # prefix and window, each block at its cached weight
        self._pending_walk = np.zeros((lay.s, 6, 6))
        self._pending_broken = np.zeros(lay.s, bool)
        self._theta_weights: np.ndarray | None = None  # the point of the weights
        self._held = False  # True: that point is fixed (`hold_weights`)
        # the H-only information (the bias smoother's forward pass) after the folded
        # blocks and after every block, and the bias of the folded blocks
        self._h_prefix = h_start(lay)
        self._h = h_start(lay)
        self._bias_prefix = np.zeros((N_THETA, N_THETA))
        self._next_relinearise = -np.inf
        self._interval = 0.0
        self._dof = -lay.n  # rows minus unknowns
        self._cache: tuple | None = None
        self.rows = 0  # samples that contributed rows
        self.blocks = 0
        self.samples = 0
        self.gaps = 0
        self.stamp = 0.0

    # ------------------------------------------------------------------ ingest
    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        """Add one sample of every sensor at one stamp (readings_of); ValueError if it does
        not advance time on every stream (nothing is changed then, not even the streams it
        would advance)."""
        readings = readings_of(m)
        self.builder.check(readings[0].stamp)
        for reading in readings:
            self.ingest_reading(reading, in_contact)

    def _add_rows(self, rows) -> None:
        """Rows of one block's worth of time as blocks: broken where a chain broke, where
        contact_only leaves rows out, and where the target's momentum changes fast."""
        keep = np.ones(len(rows), bool)
        if self.config.rows == 'contact_only':
            keep = rows.in_contact
            self._pending_walk, self._pending_broken = carry_left_out(
                rows, keep, self._pending_walk, self._pending_broken)
        self.gaps += int(rows.broken[keep].any(axis=1).sum())
        index = np.flatnonzero(keep)
        momentum = (rows.impulse + rows.rest)[:, 0]  # of the first source: the target's
        start = 0
        while start < len(index):
            first = index[start]
            sigma = self._row_sigma(rows.basis[first], rows.sigma[first],
                                    rows.state_map[first])
            # a block ends where a chain breaks, a row is left out, or the target's momentum
            # has changed fast (an impact): averaged, the rows would lose what it tells
            later = index[start + 1:]
            contiguous = later == first + np.arange(1, len(later) + 1)
            ends = ~contiguous | rows.broken[later].any(axis=1)
            stop = start + 1 + (int(np.argmax(ends)) if ends.any() else len(later))
            changed = np.max(np.abs(momentum[index[start + 1:stop]] - momentum[first])
                             / sigma, axis=1) > self.config.split
            if changed.any():
                stop = start + 2 + int(np.argmax(changed))
            self._close_block(Block(self.layout, rows.part(index[start:stop])))
            self.rows += stop - start
            start = stop

    def _close_block(self, block: Block) -> None:
        block.step = walk_step(block.walk, block.broken, self.layout)
        self._weigh(block, self._theta_weights)
        self._h = h_step(self._h, block)
        block.bias = theta_bias(block, np.linalg.inv(self._h), self.layout)  # n W > 0 in it
        self.total = self._step(self.total, block)
        self.window.append(block)
        self.blocks += 1
        self._dof += self.layout.rows - 6 * int(block.broken.sum())
        self._cache = None
        if self.blocks >= MIN_BLOCKS and block.end >= self._next_relinearise:
            self._interval = min(2.0 * self._interval, self.config.window) \
                if self._interval else self.config.relinearise
            self._next_relinearise = block.end + self._interval
            self._relinearise()
        while len(self.window) > 1 and \
                self.window[0].end < block.end - self.config.window - 1e-9:
            self._fold_oldest()

    def hold_weights(self, theta: np.ndarray) -> None:
        """Weigh every row at theta from now on, never re-linearising: the second pass of an
        offline estimate, weighted from its first row with the first pass's estimate (no
        row keeps a weight made before an estimate existed)."""
        if not is_physical(theta):
            raise ValueError('hold_weights: theta is no physical rigid body')
        self._theta_weights = np.array(theta, float)
        self._held = True
        self._reweigh(self._theta_weights)
        self._cache = None

    # ------------------------------------------------------------------ weighting
    def _row_sigma(self, basis: np.ndarray, sigma: np.ndarray,
                   state_map: np.ndarray) -> np.ndarray:
        """(6,) one row's noise, first source."""
        cov = row_covariance(basis, sigma, self._theta_weights, state_map, self._state_sigma,
                             self._floor, np.zeros((self.layout.s, 6, 6)), self._prior,
                             self.layout)
        return np.sqrt(np.diag(cov)[:6])

    def _weigh(self, block: Block, theta: np.ndarray | None) -> None:
        """The block's row weight at theta and its equations with it."""
        cov = row_covariance(block.basis, block.sigma, theta, block.state_map,
                             self._state_sigma, self._floor, block.per_sample_walk(),
                             self._prior, self.layout)
        try:
            weight = np.linalg.inv(cov)
        except np.linalg.LinAlgError:
            # a wild early estimate (a body kilometres away, from data no body explains)
            # swamps the floor: its noise is the same in every sample, the covariance is
            # singular to the last bit; regularised as the projection's metric is
            weight = np.linalg.inv(cov + 1e-12 * np.trace(cov) * np.eye(len(cov)))
        block.weight = 0.5 * (weight + weight.T)
        block.contribution = block_information(block, block.weight, self.layout)

    def _step(self, acc: NormalEquations, block: Block) -> NormalEquations:
        """`acc` walked to the block and the block's rows added (its cached weight)."""
        return walk(acc, block.step, self.layout) + block.contribution

    def _fold_oldest(self) -> None:
        """The oldest window block becomes final with the weight and bias it has (those of
        the latest re-linearisation)."""
        block = self.window.popleft()
        self.prefix = self._step(self.prefix, block)
        self._h_prefix = h_step(self._h_prefix, block)
        self._bias_prefix = self._bias_prefix + block.bias
        self._cache = None

    def _reweigh(self, theta: np.ndarray | None) -> None:
        """Every window block weighted at theta, its bias smoothed with those weights (the
        H-only model forward and backward over the window); the total accumulated again."""
        total = self.prefix
        for block in self.window:
            self._weigh(block, theta)
            total = self._step(total, block)
        self.total = total
        self._h = smooth_biases(list(self.window), self._h_prefix, self.layout)

    def _relinearise(self) -> None:
        """Weights from the latest estimate: the window re-weighted (twice while the first
        estimates move fast)."""
        if self._held:  # the weights stay; the bias is smoothed over the window again
            self._h = smooth_biases(list(self.window), self._h_prefix, self.layout)
            return
        for _ in range(2 if self._theta_weights is None else 1):
            estimate = self._solve(rough=True)
            if estimate is None:
                return
            self._theta_weights = estimate.theta.copy()
            self._reweigh(self._theta_weights)
        self._cache = None

    # ------------------------------------------------------------------ solving
    def solve(self) -> Estimate | None:
        """Current estimate, or None before enough rows have been seen (read-only: the
        state and every later estimate are the same whether or not it is called)."""
        if self._cache is None:
            self._cache = (self._solve(),)
        return self._cache[0]

    def _bounded_bias(self, a: np.ndarray) -> np.ndarray:
        """The bias of every block so far, at most MAX_BIAS_SHARE of the information
        about theta' in any direction (with the H and scales marginalised)."""
        bias = self._bias_prefix + sum((b.bias for b in self.window),
                                       np.zeros((N_THETA, N_THETA)))
        info = _schur(a, N_THETA)
        try:
            lower = np.linalg.cholesky(info)
        except np.linalg.LinAlgError:
            return np.zeros_like(bias)  # nothing identifiable yet: no correction
        inv = np.linalg.inv(lower)
        values, vectors = np.linalg.eigh(inv @ bias @ inv.T)
        clipped = (vectors * np.clip(values, 0.0, MAX_BIAS_SHARE)) @ vectors.T
        return lower @ clipped @ lower.T

    def _solve(self, rough: bool = False) -> Estimate | None:
        """The estimate from every block so far (None when there is none yet); `rough`
        (for the weights) projects a linear solution that is no rigid body on a small
        budget: the weights need a body near the estimate, not the nearest one."""
        if self.blocks < MIN_BLOCKS:
            return None
        lay = self.layout
        ns = lay.n_static
        total = self.total
        a = total.a.copy()
        if self.config.bias_compensation:
            a[:N_THETA, :N_THETA] -= self._bounded_bias(a)
        try:
            x = np.linalg.solve(a, total.g)
        except np.linalg.LinAlgError:
            x = np.linalg.lstsq(a, total.g, rcond=None)[0]
        # the information about the static unknowns, the H marginalised
        info = _schur(a, ns)
        if not (np.all(np.isfinite(x[:ns])) and np.all(np.isfinite(info))):
            return None  # nothing identifiable yet (e.g. no excitation at all)
        try:
            static_covariance = np.linalg.inv(info)  # of theta' and the scale unknowns
        except np.linalg.LinAlgError:
            return None  # some direction not seen at all yet
        # theta's covariance from the information alone (before the residual widens it)
        theta_lin, information_covariance, scales, scales_std = lay.physical(
            x[:ns], static_covariance)
        chi2_dof = total.residual(x) / max(self._dof, 1)
        return estimate_of(theta_lin, information_covariance, chi2_dof, self.stamp,
                           self.samples, self.config, scales, scales_std,
                           ROUGH_EVALUATIONS if rough else MAX_EVALUATIONS)


def estimate_of(theta_lin: np.ndarray, information_covariance: np.ndarray, chi2_dof: float,
                stamp: float, samples: int, config: EstimatorConfig,
                scales: np.ndarray, scales_std: np.ndarray,
                budget: int = MAX_EVALUATIONS) -> Estimate | None:
    """The Estimate of a solution theta_lin with the covariance of its information (E9):
    projected onto a rigid body in that information's metric if it is none (in a plain
    metric where that fails: never a non-physical body), the covariance widened by chi2/dof
    when that exceeds 1; None where nothing finite and physical comes out."""
    if not (np.all(np.isfinite(theta_lin)) and np.all(np.isfinite(information_covariance))):
        return None
    try:
        theta_info = np.linalg.inv(information_covariance)
    except np.linalg.LinAlgError:
        theta_info = np.linalg.pinv(information_covariance, hermitian=True)
    theta_info = 0.5 * (theta_info + theta_info.T)
    theta = theta_lin if is_physical(theta_lin) else project(theta_lin, theta_info, budget)[0]
    if not (np.all(np.isfinite(theta)) and is_physical(theta)):
        # the projection failed in the information metric (a wild early solution)
        theta = project(theta_lin, np.eye(N_THETA), budget)[0]
    if not (np.all(np.isfinite(theta)) and is_physical(theta)):
        return None
    scale = np.sqrt(np.maximum(np.abs(np.diag(theta_info)), 1e-300))
    eig = np.linalg.eigvalsh(theta_info / np.outer(scale, scale))
    condition = float(eig[-1] / max(eig[0], 1e-300))
    inflation = max(chi2_dof, 1.0)  # a residual too large widens, never narrows
    covariance = inflation * information_covariance
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    converged = bool(condition < config.max_condition and np.all(eig > 0)
                     and is_converged(theta, covariance, config.converged_rel_std))
    return Estimate(stamp, samples, theta, theta_lin, covariance, std, condition, converged,
                    is_physical(theta), chi2_dof, information_covariance, scales,
                    np.sqrt(inflation) * scales_std)


def _schur(a: np.ndarray, m: int) -> np.ndarray:
    """The information about the first m unknowns of a, the others marginalised."""
    cross, rest = a[:m, m:], a[m:, m:]
    info = a[:m, :m] - cross @ np.linalg.lstsq(rest, cross.T, rcond=None)[0]
    return 0.5 * (info + info.T)


__all__ = ['Estimate', 'EstimatorConfig', 'MomentumEstimator', 'RowBatch', 'RowSetup',
           'error_bounds', 'is_converged', 'preset_config']
