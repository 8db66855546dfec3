"""`space-id estimate BAG`: the estimator core run straight on a recorded bag.

The bag is read once, in log-time order: every measurement message is checked and the
sensor streams merged in stamp order exactly as the live estimator node does
(ReadingAssembler), so a bag of a run gives the estimate the live node gave (or would give,
fed the bag by bag_player), as fast as the CPU allows. What the merge still holds at the
end of the bag stays there, as in the live node: it could make no row (some stream has
nothing past it). The noise preset the
estimator assumes for the base wrench is the one the sim reported in its diagnostics (the
first ones come with step 0), unless the caller names one. No rclpy is needed.
"""

from dataclasses import dataclass
from pathlib import Path

from space_id_bringup.bags.reader import BagReader, BagReadError
from space_id_common.measurements import TargetTruth
from space_id_common.noise import PRESETS
from space_id_common.robot import load_robot_model
from space_id_estimator.estimator import Estimate, MomentumEstimator, preset_config
from space_id_estimator.passes import TwoPassEstimator
from space_id_ros import contract
from space_id_ros.assembly import ReadingAssembler
from space_id_ros.conversions import inertia_from_message
from space_id_ros.diagnostics import values_of

DEFAULT_NOISE = 'nominal'
NOISE_WAIT_NS = 1_000_000_000  # log time to wait for the sim's diagnostics before the default


class BagError(Exception):
    """A bag that cannot be used: says what is missing."""


@dataclass
class BagEstimate:
    estimate: Estimate | None
    samples: int
    rejected: dict
    truth: TargetTruth | None
    noise: str
    namespace: str
    history: list  # (stamp s, Estimate) every `every` s
    note: str = ''  # what was recovered from a bag that was not closed
    sim_status: dict | None = None  # the last diagnostics of the sim (its final state)


def _namespace_of(topics) -> str:
    """The namespace under which the bag's measurement topics were recorded."""
    candidates = {contract.namespace_of(t, contract.JOINT_STATES) for t in topics
                  if contract.is_topic(t, contract.JOINT_STATES)}
    if not candidates:
        raise BagError(f'no {contract.JOINT_STATES} topic in the bag (topics: '
                       f'{sorted(topics)})')
    if len(candidates) > 1:
        raise BagError(f'several graphs in one bag: namespaces {sorted(candidates)}')
    return candidates.pop()


class _BagEstimator:
    """The estimator, created once the noise preset is known (the measurements that come
    before the sim's first diagnostics wait for it)."""

    def __init__(self, bag: Path, noise: str | None, sources: tuple[str, ...],
                 control_dt: float, every: float | None, passes: int = 1) -> None:
        self.robot = load_robot_model()
        self.bag, self.noise, self.control_dt, self.every = bag, noise, control_dt, every
        self.sources = sources
        self.passes = passes
        self.estimator: MomentumEstimator | TwoPassEstimator | None = None
        self.assembler: ReadingAssembler | None = None
        self.waiting: list[tuple[str, object]] = []
        self.history: list = []
        self._joints_checked = False
        self._next_solve = every
        self.stale = 0

    def set_noise(self, noise: str) -> None:
        if self.estimator is not None:
            return
        if noise not in PRESETS:
            raise BagError(f'noise preset {noise!r} unknown (one of {sorted(PRESETS)})')
        self.noise = noise
        config = preset_config(noise, self.sources)
        self.estimator = MomentumEstimator(self.robot, config) if self.passes == 1 else \
            TwoPassEstimator(self.robot, config)
        self.assembler = ReadingAssembler(self.robot.joint_names, self._ingest)
        waiting, self.waiting = self.waiting, []
        for topic, msg in waiting:
            self.assembler.add(topic, msg)

    def _ingest(self, reading) -> None:
        try:
            self.estimator.ingest_reading(reading)
        except ValueError:  # not after the last of its sensor: as the node, counted
            self.stale += 1
            return
        if self.every and reading.sensor == 'target_odom' and \
                reading.stamp >= self._next_solve - 1e-9:
            self._next_solve += self.every
            self.history.append((reading.stamp, self.estimator.solve()))

    def add(self, topic: str, msg, log_ns: int) -> None:
        if topic == contract.JOINT_STATES and not self._joints_checked:
            self._joints_checked = True
            if list(msg.name) != list(self.robot.joint_names):
                raise BagError(f'{self.bag}: joints {list(msg.name)} in {topic} are not '
                               f"this robot's {list(self.robot.joint_names)}")
        if self.assembler is None:
            self.waiting.append((topic, msg))
            first = self.waiting[0][1].header.stamp
            if log_ns - (first.sec * 1_000_000_000 + first.nanosec) > NOISE_WAIT_NS:
                self.set_noise(DEFAULT_NOISE)  # no sim diagnostics: the stated default
            return
        self.assembler.add(topic, msg)


def estimate_bag(path: str | Path, noise: str | None = None, control_dt: float = 0.005,
                 every: float | None = None,
                 sources: tuple[str, ...] = ('base_wrench',), passes: int = 1) -> BagEstimate:
    """Run the estimator over the bag, reading it once (recovering what a cut one still
    holds); `noise` defaults to the preset the sim reported in its diagnostics; `sources`
    are the estimator's row sources; `passes` 2: the second pass weighted at the first's
    estimate (passes.py)."""
    if passes not in (1, 2):
        raise BagError(f'passes: must be 1 or 2 (got {passes!r})')
    path = Path(path)
    try:
        sources = preset_config('none', tuple(sources)).sources
    except ValueError as exc:
        raise BagError(str(exc)) from None
    try:
        reader = BagReader(path)
    except BagReadError as exc:
        raise BagError(str(exc)) from None
    with reader:
        namespace = _namespace_of(reader.topics)
        names = {contract.resolve(namespace, t): t for t in contract.MEASUREMENT_TOPICS}
        for source in sources:
            needed = [contract.resolve(namespace, t) for t in contract.SOURCE_TOPICS[source]]
            lacking = [t for t in needed if t not in reader.topics]
            if lacking:
                raise BagError(f'{path}: sources: {source} needs {lacking}, missing from the '
                               'bag' + (f' ({reader.note})' if reader.note else ''))
        missing = [t for t in names if t not in reader.topics]
        if missing:
            raise BagError(f'{path}: missing topics {missing}'
                           + (f' ({reader.note})' if reader.note else ''))
        truth_topic = contract.resolve(namespace, contract.TARGET_TRUTH)
        run = _BagEstimator(path, noise, sources, control_dt, every, passes)
        if noise is not None:
            run.set_noise(noise)
        truth = sim_status = None
        for message in reader.messages(set(names) | {truth_topic, contract.DIAGNOSTICS}):
            msg = reader.deserialize(message)
            if msg is None:
                continue
            if message.topic == truth_topic:
                truth = inertia_from_message(msg)
            elif message.topic == contract.DIAGNOSTICS:
                status = values_of(msg, '/sim')
                if status is not None:
                    sim_status = status
                    run.set_noise(status.get('noise') or DEFAULT_NOISE)
            else:
                run.add(names[message.topic], msg, message.log_ns)
        run.set_noise(DEFAULT_NOISE)  # a bag without sim diagnostics
        assembler, estimator = run.assembler, run.estimator
        rejected = dict(assembler.rejected)
        if run.stale:
            rejected['stale'] = rejected.get('stale', 0) + run.stale
        final = estimator.solve() if passes == 1 else estimator.final()
        return BagEstimate(final, estimator.samples, rejected, truth, run.noise,
                           namespace, run.history, reader.note, sim_status)
