"""One estimation session: the sensor streams merged, ingested, and estimated on a schedule.

The estimator node, the in-process loop and the offline estimate of a bag all drive this
class, so the three see the same sequence of readings and solve at the same stamps: the
merge order (merge.py), the rules for stale and duplicate readings, the schedule of
estimates in integer nanoseconds and the identification report live here and nowhere else.

The schedule: the first estimate is due `period_ns` after the first reading taken, each next
one `period_ns` after the one before; an estimate is made at the first navigation reading
at or after its due stamp (estimates change only there: rows are made at navigation
samples). `final()` solves at the end of a stream (end of a bag, of a run, a deactivation).
No ROS.
"""

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, replace

from space_id_common.measurements import Reading, sensors_for
from space_id_common.merge import ReadingMerger
from space_id_common.scenario import SENSORS, AccuracySpec
from space_id_common.timebase import to_ns
from space_id_estimator.estimator import (
    STATE_BASE,
    Estimate,
    EstimatorConfig,
    MomentumEstimator,
    identification,
    preset_config,
)


@dataclass(frozen=True)
class EstimateReport:
    """An estimate at a stamp with the progress against the accuracy asked for; `estimate`
    None before the first one, or when the solve failed (`failure` says why)."""

    stamp_ns: int
    estimate: Estimate | None
    reached: bool  # every 3-sigma within the accuracy asked for
    three_sigma: dict | None  # by group: mass, com, inertia
    next_ns: int | None  # when the next scheduled report is due (None: a final one)
    failure: str = ''


def _nothing() -> None:
    """What `commit` is for an estimator whose solve keeps no fit (MomentumEstimator)."""


class EstimationSession:
    """The merge, the estimator (MomentumEstimator or TwoPassEstimator) and the schedule of
    its estimates; `add` takes readings in any stream order, `ingest` in merge order."""

    def __init__(self, estimator, period_ns: int, accuracy=None) -> None:
        if period_ns <= 0:
            raise ValueError(f'period_ns: must be > 0 (got {period_ns!r})')
        self.estimator = estimator
        self.period_ns = int(period_ns)
        self.accuracy = accuracy
        # only the streams its row sources read hold the merge back (a stack without a base
        # wrench and joint-effort rows alone)
        # (a stand-in without a configuration, a recorder of the streams, takes them all)
        config = getattr(estimator, 'config', None)
        # the sensor whose readings make rows (and estimates)
        self.navigation = getattr(config, 'navigation', 'target_odom')
        self.sensors = sensors_for(config.sources, self.navigation) if config is not None \
            else SENSORS
        self.merger = ReadingMerger(self.sensors)
        self.rejected: Counter = Counter()  # stale, duplicate, out_of_order readings
        self.numerical_failures = 0
        self.next_ns: int | None = None  # the next scheduled estimate's stamp
        self.last_navigation: Reading | None = None
        self.last_stamp_ns: int | None = None  # of the last reading ingested
        self.reported_ns: int | None = None  # stamp of the last report made

    @property
    def samples(self) -> int:
        return self.estimator.samples

    @property
    def pending(self) -> int:
        """Readings the merge holds until every stream has passed them."""
        return self.merger.pending

    def refusal(self, reading: Reading) -> str | None:
        """Why the merge would refuse `reading` (duplicate, out_of_order, stale), or None."""
        return self.merger.refusal(reading)

    def add(self, reading: Reading, in_contact: bool = True) -> list[EstimateReport]:
        """One reading as it arrives; returns the estimates made by the readings it
        releases from the merge (a refused reading is counted and changes nothing)."""
        if reading.sensor not in self.sensors:
            return []  # a stream no row source reads
        reason = self.merger.refusal(reading)
        if reason is not None:
            self.rejected[reason] += 1
            return []
        reports = []
        for released in self.merger.add(reading):
            report = self.ingest(released, in_contact)
            if report is not None:
                reports.append(report)
        return reports

    def ingest(self, reading: Reading, in_contact: bool = True) -> EstimateReport | None:
        """One reading in merge order; the estimate when one is due at it."""
        try:
            self.estimator.ingest_reading(reading, in_contact)
        except ValueError:  # not after the last of its sensor (e.g. replayed after a resume)
            self.rejected['stale'] += 1
            return None
        ns = reading.stamp_ns
        self.last_stamp_ns = ns
        if self.next_ns is None:
            self.next_ns = ns + self.period_ns
        if reading.sensor != self.navigation:
            return None
        self.last_navigation = reading
        if ns < self.next_ns:
            return None
        self.next_ns += self.period_ns
        return self.report(ns, self.next_ns)

    def report(self, ns: int, next_ns: int | None = None,
               final: bool = False) -> EstimateReport:
        """Solve now and report at stamp `ns` (`final`: the end of a stream, an estimator's
        fit to convergence where it has one); a numerical failure of one solve is counted,
        never fatal (the rows are kept), and reported as not identified."""
        failure = ''
        solve = getattr(self.estimator, 'final_fit', None) if final else None
        try:
            estimate = (solve or self.estimator.solve)()
            if next_ns is not None:  # a scheduled estimate: the next starts from it
                getattr(self.estimator, 'commit', _nothing)()
        except (ArithmeticError, ValueError) as exc:  # LinAlgError is a ValueError
            self.numerical_failures += 1
            estimate, failure = None, str(exc)
        progress = identification(estimate, self.accuracy)
        self.reported_ns = ns
        return EstimateReport(ns, estimate, progress['reached'], progress['three_sigma'],
                              next_ns, failure)

    def flush(self, in_contact: bool = True) -> list[EstimateReport]:
        """Ingest what the merge still holds (a stream known to be complete, e.g. a test's);
        the estimates it makes."""
        reports = [self.ingest(r, in_contact) for r in self.merger.flush()]
        return [r for r in reports if r is not None]

    def final(self) -> EstimateReport | None:
        """The estimate at the end of a stream, at the last reading taken; None when nothing
        came since the last report (it stands) or nothing came at all."""
        if self.last_stamp_ns is None or self.last_stamp_ns == self.reported_ns:
            return None
        return self.report(self.last_stamp_ns, final=True)

    def reset(self) -> None:
        """Forget every row and reading: a new session on the same configuration."""
        self.estimator.reset()
        self.merger.reset()
        self.next_ns = self.last_stamp_ns = self.reported_ns = None
        self.last_navigation = None

    def counters(self) -> dict[str, int]:
        """What the session refused and failed, for diagnostics."""
        return {'waiting_in_merge': self.pending, 'numerical_failures': self.numerical_failures,
                **{f'rejected_{k}': v for k, v in sorted(self.rejected.items())}}


# the estimator node's parameters that say what it computes, with their defaults (the node
# declares them with these; the in-process loop and the offline estimate read the same keys)
DEFAULTS = {'noise': 'nominal', 'sources': ['base_wrench', 'joint_effort'], 'rows': 'all',
            'block': EstimatorConfig.block, 'publish_period': 1.0, 'accuracy': [0.0],
            'wrench_sigma': [-1.0], 'effort_sigma': [-1.0], 'state_sigma': [-1.0],
            'navigation': 'target_odom', 'model': 'auto', 'window': EstimatorConfig.window}


def accuracy_from(values) -> AccuracySpec | None:
    """The `accuracy` parameter: [0.0] for none, else three numbers > 0 [mass relative, CoM
    m, inertia relative]; ValueError naming it otherwise."""
    values = [float(v) for v in values]
    if values == [0.0]:
        return None
    if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(f'accuracy: must be [0.0] or three numbers > 0 [mass relative, '
                         f'CoM m, inertia relative] (got {values})')
    return AccuracySpec(*values)


def config_from(params: Mapping, joints: int = 6) -> EstimatorConfig:
    """The estimator's configuration from the node's parameters (DEFAULTS where absent) for
    a robot of `joints` joints: the preset's sensor noise unless `wrench_sigma` /
    `effort_sigma` / `state_sigma` state it ([-1.0]: the preset's); ValueError naming a bad
    value."""
    p = {**DEFAULTS, **params}
    stated = {key: tuple(float(v) for v in p[key])
              for key in ('wrench_sigma', 'effort_sigma', 'state_sigma')
              if [float(v) for v in p[key]] != [-1.0]}
    navigation = p['navigation']
    model = p['model']
    if model == 'auto':  # the motion model where the navigation has no twist
        model = 'motion' if navigation == 'target_pose' else 'momentum'
    return preset_config(p['noise'], tuple(p['sources']), p['rows'], joints,
                         block=p['block'], navigation=navigation, model=model,
                         window=float(p['window']), **stated)


def stated_joints(params: Mapping) -> int | None:
    """The joint count the per-joint noise parameters state (`effort_sigma`, else
    `state_sigma` less its STATE_BASE values); None where both are the preset's."""
    p = {**DEFAULTS, **params}
    for key, base in (('effort_sigma', 0), ('state_sigma', STATE_BASE)):
        values = [float(v) for v in p[key]]
        if values != [-1.0]:
            return max(len(values) - base, 0)
    return None


def estimator_of(robot, config: EstimatorConfig):
    """The estimator of a configuration's model: MomentumEstimator or MotionEstimator."""
    if config.model == 'motion':
        from space_id_estimator.motion import MotionEstimator
        return MotionEstimator(robot, config)
    return MomentumEstimator(robot, config)


def bound_of(robot, config: EstimatorConfig, theta):
    """The Cramér-Rao bound of a configuration's model at theta: InformationBound (the
    momentum rows') or MotionBound (the motion model's)."""
    if config.model == 'motion':
        from space_id_estimator.motion import MotionBound
        return MotionBound(robot, config, theta)
    from space_id_estimator.bound import InformationBound
    return InformationBound(robot, config, theta)


def session_from(robot, params: Mapping, estimator=None) -> EstimationSession:
    """The session the node's parameters describe (a fresh MomentumEstimator unless one is
    given, e.g. resumed from a snapshot); ValueError naming a bad value."""
    p = {**DEFAULTS, **params}
    if not p['publish_period'] > 0:
        raise ValueError(f"publish_period: must be > 0 s (got {p['publish_period']!r})")
    estimator = estimator if estimator is not None else estimator_of(
        robot, config_from(p, len(robot.joint_names)))
    return EstimationSession(estimator, to_ns(p['publish_period']),
                             accuracy_from(p['accuracy']))


def parameters_for(scenario) -> dict:
    """What the estimator node does for a scenario, as its parameters: noise, row sources
    and rows, the measurement period, the accuracy asked for ([0.0]: none) and the period of
    its estimates. The run configuration gives these to the node; the in-process loop and
    the offline estimate build their session from the same."""
    accuracy = scenario.estimator.accuracy
    return {'noise': scenario.noise, 'sources': list(scenario.estimator.sources),
            'rows': scenario.estimator.rows, 'control_dt': scenario.control_dt,
            'navigation': scenario.navigation,
            'publish_period': DEFAULTS['publish_period'],
            'accuracy': ([accuracy.mass, accuracy.com, accuracy.inertia] if accuracy
                         else [0.0])}


def with_model(config: EstimatorConfig, model: str | None) -> EstimatorConfig:
    """The configuration with the model asked for (None, auto: as it is); ValueError where
    the navigation cannot take it."""
    if model in (None, 'auto'):
        return config
    changed = replace(config, model=model)
    changed.check()
    return changed


def estimator_config(scenario) -> EstimatorConfig:
    """The estimator's configuration for a scenario (its node's parameters, parameters_for)."""
    return config_from(parameters_for(scenario))
