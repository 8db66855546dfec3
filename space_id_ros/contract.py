"""The graph's contract (docs/design.md, "Interfaces"): topic and service names, frames,
types, QoS.

Plain data, no rclpy: the bag tools and the offline estimate read it without ROS, and
`space_id_ros.qos` turns the QoS specs into rclpy profiles for the nodes. Every name but
/clock and /diagnostics is relative, so a namespace moves the whole graph. Measurements are
reliable with keep-all history on both ends: a slow consumer slows a lockstep run down
instead of losing samples. The truth, the robot description and the latest estimate are
transient-local, so a node that joins late still gets them.
"""

from dataclasses import asdict, dataclass

from space_id_common.measurements import SOURCE_SENSORS
from space_id_common.scenario import SENSORS

CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
JOINT_STATES = 'joint_states'
BASE_ODOM = 'base/odom'
BASE_WRENCH = 'base/wrench'
TARGET_ODOM = 'target/odom'
# pose-only relative navigation (scenario sensors: target_pose): the target's pose alone
TARGET_POSE = 'target/pose'
SIM_CONTACT = 'sim/contact'
TARGET_TRUTH = 'sim/target_truth'
JOINT_COMMAND = 'arm/joint_command'
WRENCH_COMMAND = 'base/wrench_command'
INERTIA = 'target/inertia'
INERTIA_COVARIANCE = 'target/inertia/covariance'
# the estimator's progress against the accuracy asked for, at each estimate (every one is
# kept: the controller releases on it, in step with the estimates)
IDENTIFICATION = 'target/identification'
# the controller is done (released, or stopped by its guard): the run ends at its stamp
CONTROLLER_ENDING = 'controller/ending'
ROBOT_DESCRIPTION = 'robot_description'
SIM_MARKERS = 'sim/markers'
ESTIMATE_MARKERS = 'estimator/markers'
# the estimator's services are private (~/): under the node's own name, wherever it runs
ESTIMATOR_NODE = 'estimator'
RESET_SERVICE = '~/reset'
SOLVE_SERVICE = '~/solve'


def client_name(node: str, private: str) -> str:
    """The relative name another node calls a private `~/name` service of `node` by."""
    return f"{node}/{private.removeprefix('~/')}"

WORLD_FRAME = 'world'
BASE_FRAME = 'base_link'
TOOL_FRAME = 'tool'
TARGET_FRAME = 'target'


@dataclass(frozen=True)
class Frames:
    """The frames the measurements come in (a stack's own: the nodes' `world_frame`,
    `base_frame`, `target_frame` parameters): the inertial frame of both odometries, the
    base's body frame (its twist, the base wrench) and the target's."""

    world: str = WORLD_FRAME
    base: str = BASE_FRAME
    target: str = TARGET_FRAME


DEFAULT_FRAMES = Frames()


def prefixed(frames: Frames, prefix: str) -> Frames:
    """`frames` with `prefix` before each (a graph's own frames: `servicer/world`)."""
    return Frames(prefix + frames.world, prefix + frames.base, prefix + frames.target)


def frame_prefix_of(namespace: str) -> str:
    """The frame prefix of a namespace: `servicer/` for `/servicer`, none at the root."""
    name = namespace.strip('/')
    return f'{name}/' if name else ''


def frames_from(params) -> Frames:
    """The frames a node's `world_frame`, `base_frame`, `target_frame` parameters name (the
    defaults where absent)."""
    return Frames(params.get('world_frame', WORLD_FRAME), params.get('base_frame', BASE_FRAME),
                  params.get('target_frame', TARGET_FRAME))


def frame_parameters(frames: Frames) -> dict[str, str]:
    """The `world_frame`, `base_frame`, `target_frame` parameters that name `frames` (what
    frames_from reads back)."""
    return {'world_frame': frames.world, 'base_frame': frames.base,
            'target_frame': frames.target}

# every measurement topic; a run publishes one of the two navigation topics (target/odom,
# or target/pose for a pose-only navigation: Scenario.navigation)
MEASUREMENT_TOPICS = (JOINT_STATES, BASE_ODOM, BASE_WRENCH, TARGET_ODOM, TARGET_POSE)
# the sensor (scenario `sensors`, measurements.FIELDS) each measurement topic carries
SENSOR_TOPICS = dict(zip(SENSORS, MEASUREMENT_TOPICS, strict=True))
TOPIC_SENSORS = {topic: sensor for sensor, topic in SENSOR_TOPICS.items()}
# what each row source of the estimator reads (either navigation topic: a run has one)
SOURCE_TOPICS = {source: tuple(SENSOR_TOPICS[s] for s in sensors)
                 for source, sensors in SOURCE_SENSORS.items()}


def topics_of(sensors) -> tuple[str, ...]:
    """The measurement topics of `sensors` (Scenario.streams, measurements.sensors_for)."""
    return tuple(SENSOR_TOPICS[s] for s in sensors)


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain values (the form rosbag2's metadata stores)."""

    reliability: str = 'reliable'  # reliable | best_effort
    durability: str = 'volatile'  # volatile | transient_local
    history: str = 'keep_last'  # keep_last | keep_all
    depth: int = 10

    def as_dict(self) -> dict:
        return asdict(self)


MEASUREMENT_QOS = QosSpec(history='keep_all')
COMMAND_QOS = MEASUREMENT_QOS
# a realtime sim holds the latest command only: older ones queued behind it are worth nothing
# (and read one per turn of its executor, they would fall further behind with every step)
REALTIME_COMMAND_READER_QOS = QosSpec(depth=1)
LATCHED_QOS = QosSpec(durability='transient_local', depth=1)
# the estimates and the estimator's reports: reliable, transient local, the latest
# ESTIMATE_DEPTH kept in the writer, so every reader gets every estimate through QoS (a late
# joiner the latest ones) and the writer never waits for a reader: one that stops reading
# (a stopped `ros2 topic echo`) loses the oldest beyond the depth, and slows nothing
ESTIMATE_DEPTH = 100
ESTIMATE_QOS = QosSpec(durability='transient_local', depth=ESTIMATE_DEPTH)
# keep-all as the measurements: a recorder that falls behind slows the sim instead of losing
# ticks (rclpy's own time source reads it best-effort, depth 1, and never holds it back)
CLOCK_QOS = MEASUREMENT_QOS
CLOCK_READER_QOS = QosSpec(reliability='best_effort', depth=1)
DIAGNOSTICS_QOS = QosSpec()  # rmw's system default: reliable, volatile, keep last 10


@dataclass(frozen=True)
class Topic:
    name: str  # relative unless it starts with '/'
    msgtype: str  # ROS 2 type name, as rosbag2 writes it
    qos: QosSpec


# what the recorder writes and the player replays
GRAPH_TOPICS = (
    Topic(CLOCK, 'rosgraph_msgs/msg/Clock', CLOCK_QOS),
    Topic(JOINT_STATES, 'sensor_msgs/msg/JointState', MEASUREMENT_QOS),
    Topic(BASE_ODOM, 'nav_msgs/msg/Odometry', MEASUREMENT_QOS),
    Topic(BASE_WRENCH, 'geometry_msgs/msg/WrenchStamped', MEASUREMENT_QOS),
    Topic(TARGET_ODOM, 'nav_msgs/msg/Odometry', MEASUREMENT_QOS),
    Topic(TARGET_POSE, 'geometry_msgs/msg/PoseWithCovarianceStamped', MEASUREMENT_QOS),
    Topic(SIM_CONTACT, 'geometry_msgs/msg/WrenchStamped', MEASUREMENT_QOS),
    Topic(TARGET_TRUTH, 'geometry_msgs/msg/InertiaStamped', LATCHED_QOS),
    Topic(JOINT_COMMAND, 'sensor_msgs/msg/JointState', COMMAND_QOS),
    Topic(WRENCH_COMMAND, 'geometry_msgs/msg/WrenchStamped', COMMAND_QOS),
    Topic(INERTIA, 'geometry_msgs/msg/InertiaStamped', ESTIMATE_QOS),
    Topic(INERTIA_COVARIANCE, 'std_msgs/msg/Float64MultiArray', ESTIMATE_QOS),
    Topic(IDENTIFICATION, 'diagnostic_msgs/msg/DiagnosticArray', ESTIMATE_QOS),
    Topic(CONTROLLER_ENDING, 'diagnostic_msgs/msg/DiagnosticArray', LATCHED_QOS),
    Topic(ROBOT_DESCRIPTION, 'std_msgs/msg/String', LATCHED_QOS),
    Topic(SIM_MARKERS, 'visualization_msgs/msg/MarkerArray', MEASUREMENT_QOS),
    Topic(ESTIMATE_MARKERS, 'visualization_msgs/msg/MarkerArray', ESTIMATE_QOS),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', MEASUREMENT_QOS),
)


# world -> base_link and world -> target, from the same poses as the odometry (or the
# target's pose-only navigation; absolute, where rviz and tf2 look); recorded to bags
# always, published live where tf2_msgs imports
TF_TOPIC = Topic('/tf', 'tf2_msgs/msg/TFMessage', MEASUREMENT_QOS)


def resolve(namespace: str, name: str) -> str:
    """Absolute topic name of a relative one under a namespace (for bags and tests)."""
    if name.startswith('/'):
        return name
    namespace = namespace.rstrip('/')
    return f'{namespace}/{name}' if namespace else f'/{name}'


def is_topic(absolute: str, name: str) -> bool:
    """Whether an absolute topic name is the contract's `name` under some namespace."""
    return absolute == name or absolute.endswith('/' + name.lstrip('/'))


def namespace_of(absolute: str, name: str) -> str:
    """The namespace an absolute topic name puts the contract's `name` under ('' at the
    root); ValueError if it is not that topic."""
    if not is_topic(absolute, name):
        raise ValueError(f'{absolute} is not {name} under a namespace')
    return absolute[: len(absolute) - len(name.lstrip('/'))].rstrip('/')


def graph_topic(absolute: str) -> Topic | None:
    """The contract's topic an absolute (recorded) name stands for, if any."""
    return next((t for t in GRAPH_TOPICS if is_topic(absolute, t.name)), None)


def message_class(msgtype: str) -> type:
    """The Python message class of a ROS 2 type name such as 'sensor_msgs/msg/JointState'."""
    import importlib

    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)
