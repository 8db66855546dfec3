"""Measurement streams of the in-process closed loop, for tests that replay them."""

from types import SimpleNamespace

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from space_id_bringup.bags.writer import BagWriter, TopicSpec
from space_id_bringup.closed_loop import LoopResult, run_closed_loop
from space_id_common.measurements import measurement_of
from space_id_common.robot import load_robot_model, urdf_path
from space_id_common.scenario import ROW_SOURCES, load_scenario
from space_id_common.timebase import to_ns
from space_id_ros import contract
from space_id_ros.conversions import measurement_messages

MEASUREMENT_TYPES = {contract.JOINT_STATES: JointState, contract.BASE_ODOM: Odometry,
                     contract.BASE_WRENCH: WrenchStamped, contract.TARGET_ODOM: Odometry}


class _Recorder:
    """Takes the estimator's place in the loop and keeps every reading, in merge order (of
    the robot's streams and the run's navigation: what both row sources read)."""

    def __init__(self, navigation: str = 'target_odom') -> None:
        self.readings = []
        self.config = SimpleNamespace(sources=ROW_SOURCES, navigation=navigation)

    def ingest_reading(self, reading, in_contact) -> None:
        self.readings.append((reading, in_contact))

    def solve(self) -> None:
        return None


def record_readings(scenario, robot) -> tuple[list, LoopResult]:
    """((reading, in_contact) in merge order, the loop's result) of one run."""
    recorder = _Recorder(scenario.navigation)
    result = run_closed_loop(scenario, robot, estimator=recorder, progress=False)
    return recorder.readings, result


def record_measurements(scenario, robot) -> tuple[list, LoopResult]:
    """((measurement, in_contact) for every step, the loop's result) of one run with the
    default sensor streams (every sensor at every step)."""
    readings, result = record_readings(scenario, robot)
    period = to_ns(scenario.control_dt)
    samples = [(measurement_of([r for r, _ in readings[i:i + 4]], readings[i][0].stamp_ns
                               // period), readings[i + 3][1])
               for i in range(0, len(readings) - 3, 4)]
    assert all(m.stamp == readings[4 * i + 3][0].stamp for i, (m, _) in enumerate(samples))
    return samples, result


def write_measurement_bag(path, scenario_path, names: dict | None = None,
                          edit=None) -> int:
    """The in-process closed loop's measurements as a bag (no DDS needed); returns steps.
    `names`: the bag's name of each measurement topic (a stack's own; default /<topic>),
    `edit(topic, msg)`: changes each message before it is written (a stack's frames)."""
    scenario = load_scenario(scenario_path)
    robot = load_robot_model()
    samples, _ = record_measurements(scenario, robot)
    names = {t: (names or {}).get(t, '/' + t)
             for t in (*MEASUREMENT_TYPES, contract.ROBOT_DESCRIPTION)}
    with BagWriter(path) as writer:
        for topic in contract.GRAPH_TOPICS:
            if topic.name in names:
                writer.add_topic(TopicSpec(names[topic.name], topic.msgtype,
                                           topic.qos.as_dict()))
        # the robot, latched at the start as the sim (robot_state_publisher) publishes it
        writer.write(names[contract.ROBOT_DESCRIPTION], to_ns(samples[0][0].stamp),
                     serialize_message(String(data=urdf_path().read_text())))
        for m, _ in samples:
            ns = to_ns(m.stamp)
            msgs = measurement_messages(m, ns, robot.joint_names,
                                        {t: k() for t, k in MEASUREMENT_TYPES.items()})
            for topic, msg in msgs.items():
                if edit is not None:
                    edit(topic, msg)
                writer.write(names[topic], ns, serialize_message(msg))
    return len(samples)
