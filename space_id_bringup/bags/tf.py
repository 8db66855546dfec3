"""/tf for the bag: world -> base_link and world -> target, from the recorded odometry.

The stack here has no tf2_msgs for rclpy, so the recorder makes the transforms itself, from
the same measured poses the odometry carries (base/odom, target/odom: header frame `world`,
child frame the body), serialized with the rosbags typestore. A bag then shows the robot
and the target in rviz or Foxglove, and resolves the `target` frame of the estimate. Where
tf2_msgs imports, the sim publishes /tf live and the recorder records it as it comes.
"""

from space_id_bringup.bags.typestore import jazzy_typestore

TF_TOPIC = '/tf'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'


def tf_from_odometry(data: bytes) -> bytes:
    """A serialized TFMessage holding the one transform a serialized Odometry states."""
    store = jazzy_typestore()
    types = store.types
    odometry = store.deserialize_cdr(data, ODOMETRY_TYPE)
    pose = odometry.pose.pose
    transform = types['geometry_msgs/msg/TransformStamped'](
        header=odometry.header, child_frame_id=odometry.child_frame_id,
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](
                x=pose.position.x, y=pose.position.y, z=pose.position.z),
            rotation=pose.orientation))
    return bytes(store.serialize_cdr(types[TF_TYPE](transforms=[transform]), TF_TYPE))
