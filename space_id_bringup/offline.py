"""`space-id estimate BAG`: the estimator core run straight on a recorded bag.

The bag is read once, in log-time order: every measurement message is checked
(ReadingAssembler) and the sensor streams go through the estimation session the live
estimator node runs (session.py: the merge, the schedule of estimates), so a bag of a run
gives the estimate the live node gave (or would give, fed the bag by bag_player), as fast as
the CPU allows. What the merge still holds at the end of the bag stays there, as in the live
node: it could make no row (some stream has nothing past it). The noise preset the estimator
assumes is the one the sim reported in its diagnostics (the first ones come with step 0),
unless the caller names one; the row sources are every one whose inputs the bag carries,
unless the caller names them. The robot is the caller's URDF, else the bag's
robot_description (bag_robot); frames not named are those of a graph of ours recorded under
the bag's namespace (servicer/world under /servicer). No rclpy is needed.
"""

from dataclasses import dataclass, field
from pathlib import Path

from space_id_bringup.bags.reader import BagReader, BagReadError
from space_id_common.measurements import TargetTruth, sensors_for
from space_id_common.noise import PRESETS
from space_id_common.robot import RobotModel, load_robot_model, robot_from_urdf
from space_id_common.status import SimStatus, StatusError
from space_id_common.timebase import to_seconds
from space_id_estimator.estimator import Estimate, preset_config
from space_id_estimator.passes import TwoPassEstimator
from space_id_estimator.session import EstimationSession, config_from, session_from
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
    history: list  # (stamp s, Estimate) of the session's schedule (its publish_period)
    note: str = ''  # what was recovered from a bag that was not closed
    sim_status: dict | None = None  # the last diagnostics of the sim (its final state)
    sources: tuple[str, ...] = ()  # the row sources the estimate used
    robot: str = ''  # where the robot model came from
    # navigation samples weighed by their message's covariance or by the stated figures
    navigation_noise: dict = field(default_factory=dict)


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


WHOLE_RUN = 1e9  # s: the motion model's window offline with two passes (nothing leaves it)


class _BagEstimator:
    """The estimation session, created once the noise preset is known (the measurements
    that come before the sim's first diagnostics wait for it)."""

    def __init__(self, bag: Path, params: dict, robot: RobotModel, passes: int = 1) -> None:
        self.robot = robot
        self.bag, self.params, self.passes = bag, params, passes
        self.noise: str | None = None
        self.session: EstimationSession | None = None
        self.assembler: ReadingAssembler | None = None
        self.waiting: list[tuple[str, object]] = []
        self.history: list = []
        self._joints_checked = False

    def set_noise(self, noise: str) -> None:
        if self.session is not None:
            return
        if noise not in PRESETS:
            raise BagError(f'noise preset {noise!r} unknown (one of {sorted(PRESETS)})')
        self.noise = noise
        params = {**self.params, 'noise': noise}
        try:
            config = config_from(params, len(self.robot.joint_names))
            if self.passes == 2 and config.model == 'motion':
                # the whole run: no sample marginalised, fitted to convergence at the end
                params = {**params, 'window': WHOLE_RUN}
                estimator = None
            else:
                estimator = None if self.passes == 1 else TwoPassEstimator(self.robot, config)
            self.session = session_from(self.robot, params, estimator)
        except ValueError as exc:
            raise BagError(str(exc)) from None
        self.assembler = ReadingAssembler(
            self.robot.joint_names, self._ingest, refusal=self.session.refusal,
            require_effort='joint_effort' in self.session.estimator.config.sources,
            frames=contract.frames_from(params))
        waiting, self.waiting = self.waiting, []
        for topic, msg in waiting:
            self.assembler.add(topic, msg)

    def _ingest(self, reading) -> None:
        for report in self.session.add(reading):
            self.history.append((to_seconds(report.stamp_ns), report.estimate))

    def add(self, topic: str, msg, log_ns: int) -> None:
        if topic == contract.JOINT_STATES and not self._joints_checked:
            self._joints_checked = True
            missing = [n for n in self.robot.joint_names if n not in list(msg.name)]
            if missing:
                raise BagError(f'{self.bag}: joints {list(msg.name)} in {topic} lack '
                               f"this robot's {missing}")
        if self.assembler is None:
            self.waiting.append((topic, msg))
            first = self.waiting[0][1].header.stamp
            if log_ns - (first.sec * 1_000_000_000 + first.nanosec) > NOISE_WAIT_NS:
                self.set_noise(DEFAULT_NOISE)  # no sim diagnostics: the stated default
            return
        self.assembler.add(topic, msg)


def _first_message(reader: BagReader, topic: str):
    """The first message of `topic` in the bag, deserialized (None: none, or unreadable)."""
    if topic not in reader.topics:
        return None
    messages = reader.messages({topic})
    first = next(messages, None)
    messages.close()
    return reader.deserialize(first) if first is not None else None


def bag_navigation(reader: BagReader, recorded: dict[str, str]) -> str:
    """The bag's navigation sensor (`recorded`: the bag's name of each measurement topic):
    target_pose where it holds poses on target/pose and no target/odom message (a
    pose-only run), else target_odom."""
    if reader.counts.get(recorded[contract.TARGET_POSE], 0) and \
            not reader.counts.get(recorded[contract.TARGET_ODOM], 0):
        return 'target_pose'
    return 'target_odom'


def bag_sources(reader: BagReader, recorded: dict[str, str]) -> tuple[str, ...]:
    """Every row source whose inputs the bag carries (`recorded`: the bag's name of each
    measurement topic): base_wrench where it has the base wrench, joint_effort where its
    joint states carry efforts (fused when both)."""
    sources = []
    wrench = recorded[contract.BASE_WRENCH]
    if wrench in reader.topics:
        sources.append('base_wrench')
    joints = recorded[contract.JOINT_STATES]
    msg = _first_message(reader, joints)
    if msg is not None and len(msg.effort) == len(msg.name) > 0:
        sources.append('joint_effort')
    if not sources:
        raise BagError(f'{reader.path}: no row source has its inputs in the bag (neither '
                       f'{wrench} nor joint efforts in {joints})')
    return tuple(sources)


def bag_robot(reader: BagReader, recorded: dict[str, str], params: dict,
              robot: str | Path | None) -> tuple[RobotModel, str]:
    """The robot of the estimate and where it came from: the URDF file `robot`, else the
    `robot_description` parameter, else the bag's robot_description (its first message),
    else the packaged space robot (a bag of ours from before robots were recorded)."""
    contact = params.get('contact_link', contract.TOOL_FRAME) \
        if 'joint_effort' in params.get('sources', ()) else None
    if robot is not None:
        path = Path(robot)
        try:
            xml, source = path.read_text(), f'--robot {path}'
        except OSError as exc:
            raise BagError(f'--robot {path}: {exc.strerror or exc}') from None
    elif params.get('robot_description'):
        xml, source = params['robot_description'], 'robot_description parameter'
    else:
        topic = recorded[contract.ROBOT_DESCRIPTION]
        msg = _first_message(reader, topic)
        if msg is None:
            return load_robot_model(), f'the packaged space robot (no {topic} in the bag)'
        xml, source = msg.data, f'{topic} in the bag'
    try:
        return robot_from_urdf(xml, contact, source), source
    except ValueError as exc:
        raise BagError(str(exc)) from None


def _recorded_names(topics, remaps: dict[str, str]) -> dict[str, str]:
    """The bag's name of each measurement topic: `remaps` (the estimator's name := the
    bag's, as `-r` remaps the node's subscriptions) first, else the contract's name under
    the namespace the bag's graph was recorded in."""
    ours = {name.lstrip('/'): ('/' + to.lstrip('/')) for name, to in remaps.items()}
    inputs = (*contract.MEASUREMENT_TOPICS, contract.ROBOT_DESCRIPTION)
    unknown = sorted(set(ours) - set(inputs))
    if unknown:
        raise BagError(f"remap: {unknown} are none of the estimator's inputs {list(inputs)}")
    namespace = '' if contract.JOINT_STATES in ours else _namespace_of(topics)
    return {t: ours.get(t, contract.resolve(namespace, t)) for t in inputs}


def estimate_bag(path: str | Path, noise: str | None = None,
                 sources: tuple[str, ...] | None = None, passes: int = 1,
                 params: dict | None = None, remaps: dict[str, str] | None = None,
                 robot: str | Path | None = None) -> BagEstimate:
    """Run the estimator over the bag, reading it once (recovering what a cut one still
    holds), through the session the estimator node runs; `params` are the estimator node's
    parameters (the run configuration's, or a user's), `remaps` its topic remaps (ours :=
    the bag's), `robot` a URDF file (bag_robot: else the parameter, else the bag's),
    `noise` defaults to the preset the sim reported in its diagnostics,
    `sources` to every source whose inputs the bag carries; `passes` 2: the second pass
    weighted at the first's estimate (passes.py)."""
    if passes not in (1, 2):
        raise BagError(f'passes: must be 1 or 2 (got {passes!r})')
    path = Path(path)
    params = dict(params or {})
    if noise is not None:
        params['noise'] = noise
    try:
        reader = BagReader(path)
    except BagReadError as exc:
        raise BagError(str(exc)) from None
    with reader:
        recorded = _recorded_names(reader.topics, remaps or {})
        namespace = contract.namespace_of(recorded[contract.JOINT_STATES],
                                          contract.JOINT_STATES) \
            if contract.is_topic(recorded[contract.JOINT_STATES], contract.JOINT_STATES) else ''
        if sources is not None:
            params['sources'] = list(sources)
        elif 'sources' not in params:
            params['sources'] = list(bag_sources(reader, recorded))
        try:
            chosen = preset_config('none', tuple(params['sources'])).sources
        except ValueError as exc:
            raise BagError(str(exc)) from None
        names = {bag_name: t for t, bag_name in recorded.items()}
        navigation = bag_navigation(reader, recorded)
        for source in chosen:
            needed = [recorded[t] for t in contract.topics_of(sensors_for((source,),
                                                                          navigation))]
            lacking = [t for t in needed if t not in reader.topics]
            if lacking:
                raise BagError(f'{path}: sources: {source} needs {lacking}, missing from the '
                               'bag' + (f' ({reader.note})' if reader.note else ''))
        read = set(contract.topics_of(sensors_for(chosen, navigation)))
        names = {topic: name for topic, name in names.items()
                 if topic in reader.topics and name in read}
        truth_topic = contract.resolve(namespace, contract.TARGET_TRUTH)
        # frames not named: those of a graph of ours recorded under that namespace
        graph_frames = contract.prefixed(contract.DEFAULT_FRAMES,
                                         contract.frame_prefix_of(namespace))
        params = {**contract.frame_parameters(graph_frames), **params}
        params.setdefault('navigation', navigation)  # the bag's, unless the parameters say
        model, robot_source = bag_robot(reader, recorded, params, robot)
        run = _BagEstimator(path, params, model, passes)
        if 'noise' in params:
            run.set_noise(params['noise'])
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
                    try:
                        run.set_noise(SimStatus.from_values(status).noise)
                    except StatusError:  # another sim's: the stated default
                        run.set_noise(DEFAULT_NOISE)
            else:
                run.add(names[message.topic], msg, message.log_ns)
        run.set_noise(DEFAULT_NOISE)  # a bag without sim diagnostics
        session = run.session
        rejected = dict(run.assembler.rejected)
        for reason, count in session.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + count
        estimator = session.estimator
        # the estimate of every row, as the live node's ~/solve answers at the end; with two
        # passes the second pass's, or the motion model's whole run fitted to convergence
        if passes == 1:
            final = estimator.solve()
        else:
            final = getattr(estimator, 'final_fit', getattr(estimator, 'final', None))()
        return BagEstimate(final, estimator.samples, rejected, truth, run.noise,
                           namespace, run.history, reader.note, sim_status,
                           tuple(estimator.config.sources), robot_source,
                           dict(estimator.noise_from))


# what a user's estimator parameters file may hold: the node's parameters (its own list,
# space_id_estimator/node.py PARAMS, the test holds the two equal) and the standard ones
ESTIMATOR_PARAMETERS = ('rows', 'noise', 'sources', 'wrench_sigma', 'effort_sigma',
                        'state_sigma', 'navigation', 'model', 'window',
                        'control_dt', 'block', 'publish_period', 'final_after', 'accuracy',
                        'diagnostics_period', 'world_frame', 'base_frame', 'target_frame',
                        'robot_description', 'contact_link', 'state_file', 'autostart',
                        'use_sim_time')


def load_parameters(path: str | Path, node: str = 'estimator') -> dict:
    """The `ros__parameters` of `node` in a ROS 2 parameters file (keyed `/**/node`, `node`,
    `/node` or `/**`, as `--params-file` reads it); BagError naming a missing node or an
    unknown key."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f'params {path}: {str(exc).splitlines()[0]}') from None
    if not isinstance(data, dict):
        raise BagError(f'params {path}: not a ROS 2 parameters file (a mapping of nodes)')
    for key in (f'/**/{node}', node, f'/{node}', '/**'):
        entry = data.get(key)
        if isinstance(entry, dict) and isinstance(entry.get('ros__parameters'), dict):
            params = dict(entry['ros__parameters'])
            break
    else:
        raise BagError(f'params {path}: no ros__parameters for {node} (keys {sorted(data)})')
    unknown = sorted(k for k in params if k not in ESTIMATOR_PARAMETERS
                     and not k.startswith('qos_overrides.'))
    if unknown:
        raise BagError(f'params {path}: {unknown} are not parameters of the {node} '
                       f'(it has {list(ESTIMATOR_PARAMETERS)})')
    return params


def parse_remaps(pairs: list[str]) -> dict[str, str]:
    """`FROM:=TO` pairs (the estimator's topic := the bag's) as a mapping; BagError naming
    a malformed one."""
    out = {}
    for pair in pairs:
        ours, sep, theirs = pair.partition(':=')
        if not (sep and ours.strip() and theirs.strip()):
            raise BagError(f'remap: {pair!r} is not FROM:=TO')
        out[ours.strip()] = theirs.strip()
    return out
