"""/tf for the bag: world -> base_link and world -> target, from the recorded odometry (or
the target's pose-only navigation).

The stack here has no tf2_msgs for rclpy, so the recorder makes the transforms itself, from
the same measured poses the odometry carries (base/odom, target/odom: header frame `world`,
child frame the body) or target/pose carries (header frame `world`; the child, which a
PoseWithCovarianceStamped does not name, is the graph's target frame), serialized with the
rosbags typestore. A bag then shows the robot and the target in rviz or Foxglove, and
resolves the `target` frame of the estimate. Where tf2_msgs imports, the sim publishes /tf
live and the recorder records it as it comes.
"""

from space_id_bringup.bags.typestore import jazzy_typestore

TF_TOPIC = '/tf'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
POSE_TYPE = 'geometry_msgs/msg/PoseWithCovarianceStamped'


def tf_from_odometry(data: bytes) -> bytes:
    """A serialized TFMessage holding the one transform a serialized Odometry states."""
    odometry = jazzy_typestore().deserialize_cdr(data, ODOMETRY_TYPE)
    return _tf(odometry.header, odometry.child_frame_id, odometry.pose.pose)


def tf_from_pose(data: bytes, child_frame: str) -> bytes:
    """A serialized TFMessage holding the transform to `child_frame` that a serialized
    PoseWithCovarianceStamped states."""
    pose = jazzy_typestore().deserialize_cdr(data, POSE_TYPE)
    return _tf(pose.header, child_frame, pose.pose.pose)


def _tf(header, child_frame: str, pose) -> bytes:
    store = jazzy_typestore()
    types = store.types
    transform = types['geometry_msgs/msg/TransformStamped'](
        header=header, child_frame_id=child_frame,
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](
                x=pose.position.x, y=pose.position.y, z=pose.position.z),
            rotation=pose.orientation))
    return bytes(store.serialize_cdr(types[TF_TYPE](transforms=[transform]), TF_TYPE))
