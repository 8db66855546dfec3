"""Messages kept serialised (wire.py) give the bytes rclpy serialises for the same message.

The sim publishes its clock, its four measurement messages and the contact wrench, and the
controller its two commands, as bytes rewritten in place; every reader (the nodes, the
recorder's bags) must get what publishing the message object would have sent.
"""

import numpy as np
import pytest
from geometry_msgs.msg import Point, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from space_id_common.measurements import Command, Reading
from space_id_common.timebase import split
from space_id_ros import contract
from space_id_ros.conversions import (
    CommandWires,
    SensorWires,
    WrenchWire,
    command_messages,
    fill_wrench,
    reading_message,
)
from space_id_ros.wire import Wire


def same(data: bytes, msg) -> bool:
    """`data` is the serialised `msg`: as long as what rclpy serialises, and the same message
    read back (rclpy leaves the alignment padding as it finds it in memory, a wire zeroes
    it: the bytes themselves differ there)."""
    return (len(data) == len(serialize_message(msg))
            and deserialize_message(data, type(msg)) == msg)

NAMES = [f'joint_{i}' for i in range(1, 7)]


def _messages() -> dict:
    return {contract.JOINT_STATES: JointState(), contract.BASE_ODOM: Odometry(),
            contract.BASE_WRENCH: WrenchStamped(), contract.TARGET_ODOM: Odometry()}


def _readings(rng, ns: int) -> list[Reading]:
    def quaternion():
        q = rng.normal(size=4)
        return q / np.linalg.norm(q)

    return [
        Reading('joint_states', ns, {'joint_position': rng.normal(size=6),
                                     'joint_velocity': rng.normal(size=6) * 1e-9,
                                     'joint_effort': rng.normal(size=6) * 1e3}),
        Reading('base_odom', ns, {'base_position': rng.normal(size=3),
                                  'base_orientation': quaternion(),
                                  'base_twist': rng.normal(size=6)}),
        Reading('base_wrench', ns, {'base_wrench': rng.normal(size=6)}),
        Reading('target_odom', ns, {'target_position': rng.normal(size=3),
                                    'target_orientation': quaternion(),
                                    'target_twist': rng.normal(size=6),
                                    'target_pose_sigma': rng.uniform(0, 1, 6),
                                    'target_twist_sigma': rng.uniform(0, 1, 6)}),
    ]


@pytest.mark.parametrize('ns', [0, 5_000_000, 1_234_567_891_011, 2**31 * 10**9 - 1])
def test_sensor_wires_give_the_bytes_of_the_filled_messages(ns):
    wires, rng = SensorWires(NAMES, _messages()), np.random.default_rng(ns % 97)
    for _ in range(3):  # rewritten again and again in place
        for reading in _readings(rng, ns):
            msg = _messages()[contract.SENSOR_TOPICS[reading.sensor]]
            reading_message(reading, NAMES, msg)
            assert same(wires.serialized(reading), msg), reading.sensor


def test_command_and_contact_wires_give_the_bytes_of_the_filled_messages():
    rng = np.random.default_rng(3)
    wires = CommandWires(NAMES, JointState(), WrenchStamped())
    contact = WrenchWire(WrenchStamped(), contract.TOOL_FRAME)
    for step in range(3):
        command = Command(step, 0.005 * step, rng.normal(size=6), rng.normal(size=6))
        ns = 5_000_000 * step + 7
        joint_msg, wrench_msg = JointState(), WrenchStamped()
        command_messages(command, ns, NAMES, joint_msg, wrench_msg)
        joint, wrench = wires.serialized(command, ns)
        assert same(joint, joint_msg) and same(wrench, wrench_msg)
        wrench = rng.normal(size=6)
        msg = WrenchStamped()
        fill_wrench(msg, ns, contract.TOOL_FRAME, wrench)
        assert same(contact.serialized(ns, wrench), msg)


def test_a_clock_wire_gives_the_clock():
    wire = Wire(Clock(), stamp='clock')
    for ns in (0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234):
        wire.stamp(ns)
        clock = deserialize_message(wire.data(), Clock).clock
        assert (clock.sec, clock.nanosec) == split(ns)


def test_the_layout_holds_for_every_kind_of_field():
    """Strings, bools, bytes, float32, sequences of messages and nested messages: each
    numeric field rewritten through its view reads back as rclpy serialises it."""
    marker = Marker()
    marker.header.frame_id = 'target'
    marker.ns, marker.id, marker.type = 'tips', 7, Marker.SPHERE_LIST
    marker.points = [Point(x=1.0 + i, y=2.0, z=3.0) for i in range(3)]
    marker.color.r, marker.frame_locked, marker.text = 0.5, True, 'odd length'
    marker.mesh_use_embedded_materials = False
    wire = Wire(marker)
    wire.view('points.1.y')[:] = 0.25
    marker.points[1].y = 0.25
    wire.view('color.r')[:] = 0.75  # float32
    marker.color.r = 0.75
    wire.view('scale.x', 3)[:] = (1.0, 2.0, 3.0)
    marker.scale.x, marker.scale.y, marker.scale.z = 1.0, 2.0, 3.0
    wire.view('pose.orientation.w')[:] = -1.0
    marker.pose.orientation.w = -1.0
    wire.view('id')[:] = 42
    marker.id = 42
    wire.view('frame_locked')[:] = False
    marker.frame_locked = False
    assert same(wire.data(), marker)


def test_a_wire_refuses_what_it_does_not_hold():
    wire = Wire(WrenchStamped())
    with pytest.raises(KeyError, match='no numeric field'):
        wire.view('wrench.force.w')
    with pytest.raises(ValueError, match='fewer than 7 adjacent'):
        wire.view('wrench.force.x', 7)
    with pytest.raises(KeyError, match='no stamp'):
        Wire(Point()).stamp(0)


def test_a_wire_is_the_same_bytes_in_every_process():
    """The padding between fields is zeroed: the bytes depend on the numbers only."""
    marker = Marker()
    marker.header.frame_id, marker.ns, marker.text = 'target', 'tips', 'odd length'
    data = Wire(marker).data()
    assert data == Wire(marker).data()
    offset = 4 + 8 + 4 + len('target') + 1  # the frame id's end: padding to 4 follows
    assert data[offset:offset + 1] == b'\x00'


def test_a_covariance_goes_out_in_inertia_order_labelled_and_stamped_and_reads_back():
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from space_id_common.parameters import INERTIA_FIELDS
    from space_id_ros.conversions import MessageError, covariance_from_message, fill_covariance

    matrix = np.arange(100.0).reshape(10, 10)
    msg = Float64MultiArray()
    fill_covariance(msg, matrix, MultiArrayDimension, INERTIA_FIELDS, 1_234_000_000_007)
    assert [d.size for d in msg.layout.dim] == [1, 10, 10]
    assert msg.layout.dim[0].label == 'stamp_ns=1234000000007'
    stamp, labels, back = covariance_from_message(msg)
    assert stamp == 1_234_000_000_007 and labels == INERTIA_FIELDS
    np.testing.assert_array_equal(back, matrix)
    msg.data = msg.data[:-1]
    with pytest.raises(MessageError, match='square'):
        covariance_from_message(msg)
