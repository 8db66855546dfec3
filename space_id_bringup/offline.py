"""`space-id estimate BAG`: the estimator core run straight on a recorded bag.

The four measurement topics are read in log-time order, synchronised by stamp and checked
exactly as the live estimator node does (MeasurementAssembler), so a bag of a run gives the
estimate the live node gave, as fast as the CPU allows.
"""

from dataclasses import dataclass
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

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
    """Run the estimator over the bag; `noise` defaults to the preset the sim reported."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    robot = load_robot_model()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
        namespace = _namespace_of(topics)
        names = {contract.resolve(namespace, t): t for t in contract.MEASUREMENT_TOPICS}
        missing = [t for t in names if t not in topics]
        if missing:
            raise BagError(f'{path}: missing topics {missing}')
        truth_topic = contract.resolve(namespace, contract.TARGET_TRUTH)
        diag = contract.DIAGNOSTICS
        wanted = [c for c in reader.connections
                  if c.topic in names or c.topic in (truth_topic, diag)]
        truth, reported_noise = None, None
        if noise is None:
            for c, _, raw in reader.messages(connections=[c for c in wanted
                                                          if c.topic == diag]):
                msg = reader.deserialize(raw, c.msgtype)
                for status in msg.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if 'noise' in values and status.name.endswith('sim'):
                        reported_noise = values['noise']
                        break
                if reported_noise:
                    break
        noise = noise or reported_noise or 'nominal'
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
        for c, _, raw in reader.messages(connections=[c for c in wanted if c.topic != diag]):
            msg = reader.deserialize(raw, c.msgtype)
            if c.topic == truth_topic:
                truth = inertia_from_message(msg)
            else:
                assembler.add(names[c.topic], msg)
        assembler.flush()
    rejected = {k: v for k, v in {**assembler.rejected, **assembler.sync.rejected}.items()}
    return BagEstimate(estimator.solve(), estimator.samples, rejected, truth, noise,
                       namespace, history)
