"""`space-id estimate BAG`: the estimator core run straight on a recorded bag.

The four measurement topics are read in log-time order, synchronised by stamp and checked
exactly as the live estimator node does (MeasurementAssembler), so a bag of a run gives the
estimate the live node gave, as fast as the CPU allows.
"""

from dataclasses import dataclass
from pathlib import Path

from space_id_bringup.bags import read_bag
from space_id_common import contract
from space_id_common.conversions import inertia_from_message
from space_id_common.measurement_stream import MeasurementAssembler
from space_id_common.measurements import TargetTruth
from space_id_common.noise import PRESETS
from space_id_common.robot import load_robot_model
from space_id_common.timebase import to_ns
from space_id_estimator.estimator import Estimate, EstimatorConfig, MomentumEstimator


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


def _namespace_of(topics: set[str]) -> str:
    """The namespace under which the bag's measurement topics were recorded."""
    candidates = {t[: -len(contract.JOINT_STATES)].rstrip('/') for t in topics
                  if t.endswith('/' + contract.JOINT_STATES)}
    if not candidates:
        raise BagError(f'no {contract.JOINT_STATES} topic in the bag (topics: '
                       f'{sorted(topics)})')
    if len(candidates) > 1:
        raise BagError(f'several graphs in one bag: namespaces {sorted(candidates)}')
    return candidates.pop()


def estimate_bag(path: str | Path, noise: str | None = None, control_dt: float = 0.005,
                 every: float | None = None) -> BagEstimate:
    """Run the estimator over the bag (recovering what a cut one still holds); `noise`
    defaults to the preset the sim reported in its diagnostics."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    robot = load_robot_model()
    try:
        _, contents = read_bag(path, topics=set())
    except Exception as exc:  # noqa: BLE001 - anything a broken file can raise
        raise BagError(f'{path}: not a readable bag ({exc})') from None
    topics = set(contents.counts)
    namespace = _namespace_of(topics)
    names = {contract.resolve(namespace, t): t for t in contract.MEASUREMENT_TOPICS}
    missing = [t for t in names if t not in topics]
    if missing:
        raise BagError(f'{path}: missing topics {missing}'
                       + (f' ({contents.note})' if contents.note else ''))
    truth_topic = contract.resolve(namespace, contract.TARGET_TRUTH)
    if noise is None:
        messages, _ = read_bag(path, topics={contract.DIAGNOSTICS})
        noise = next((kv.value for _, _, _, msg in messages for status in msg.status
                      if status.name.endswith('sim') for kv in status.values
                      if kv.key == 'noise'), None) or 'nominal'
    if noise not in PRESETS:
        raise BagError(f'noise preset {noise!r} unknown (one of {sorted(PRESETS)})')
    preset = PRESETS[noise]
    estimator = MomentumEstimator(robot, EstimatorConfig(
        wrench_sigma=(preset.base_force, preset.base_torque)))
    history = []
    next_solve = [every]

    def ingest(m):
        estimator.ingest(m)
        if every and m.stamp >= next_solve[0] - 1e-9:
            next_solve[0] += every
            history.append((m.stamp, estimator.solve()))

    assembler = MeasurementAssembler(robot.joint_names, to_ns(control_dt), ingest,
                                     on_wrench=estimator.ingest_wrench)
    truth = None
    joint_topic = contract.resolve(namespace, contract.JOINT_STATES)
    messages, _ = read_bag(path, topics=set(names) | {truth_topic})
    for topic, _, _, msg in messages:
        if topic == truth_topic:
            truth = inertia_from_message(msg)
            continue
        if topic == joint_topic and assembler.accepted == 0 and \
                list(msg.name) != list(robot.joint_names):
            raise BagError(f'{path}: joints {list(msg.name)} in {joint_topic} are not this '
                           f"robot's {list(robot.joint_names)}")
        assembler.add(names[topic], msg)
    assembler.flush()
    rejected = {k: v for k, v in {**assembler.rejected, **assembler.sync.rejected}.items()}
    return BagEstimate(estimator.solve(), estimator.samples, rejected, truth, noise,
                       namespace, history, contents.note)
