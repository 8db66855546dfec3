"""The estimator alone, for a servicing stack that brings its own measurements (no sim, no
controller, no recorder): it is configured then activated once, as in space_id.launch.py.

    ros2 launch space_id estimator.launch.py namespace:=/servicer use_sim_time:=false \
        noise:=nominal sources:=base_wrench,joint_effort params_file:=/path/to/nodes.yaml

The stack publishes, under the namespace and reliably (the estimator reads reliable,
keep-all): `robot_description` (std_msgs/String, latched, as robot_state_publisher does;
or the params file sets the `robot_description` parameter), `joint_states`
(sensor_msgs/JointState: positions and velocities of the robot's joints, by name; efforts
for `sources:=joint_effort`), `base/odom` and `target/odom` (nav_msgs/Odometry, the
target's with its covariance) and `base/wrench` (geometry_msgs/WrenchStamped, the base
control wrench; not needed with `sources:=joint_effort`). Its frames and `contact_link`
come from the params file. It gets, under the namespace: `target/inertia`
(geometry_msgs/InertiaStamped), `target/inertia/covariance` (std_msgs/Float64MultiArray),
`target/identification` (diagnostic_msgs/DiagnosticArray) and the services `~/solve` and
`~/reset` (`estimator/solve`, `estimator/reset`, std_srvs/Trigger).

The node's parameters are the params file's (`config/nodes.yaml` by default), then `noise`,
`sources` (comma-separated; empty: the params file's) and `use_sim_time` from the arguments;
`autostart` is false, since the transitions are driven here.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode

from space_id_bringup.launch_actions import flag, managed


def _sources(text: str) -> list[str]:
    """The `sources` argument ('a,b' or '[a, b]') as the node's string-array parameter."""
    return [s.strip() for s in text.strip().strip('[]').split(',') if s.strip()]


def _estimator(context) -> list:
    """The estimator's actions for the launch arguments in `context`."""
    def argument(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    overrides = {'noise': argument('noise'),
                 'use_sim_time': flag('use_sim_time', argument('use_sim_time')),
                 'autostart': False}
    sources = _sources(argument('sources'))
    if sources:
        overrides['sources'] = sources
    node = LifecycleNode(package='space_id', executable='estimator_node', name='estimator',
                         namespace=argument('namespace'),
                         parameters=[argument('params_file'), overrides])
    return managed(node)


def generate_launch_description() -> LaunchDescription:
    """The estimator's launch arguments and the node they configure."""
    params = os.path.join(get_package_share_directory('space_id'), 'config', 'nodes.yaml')
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the estimator and of its topics'),
        DeclareLaunchArgument('params_file', default_value=params,
                              description='parameters file (keys /**/estimator)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true | false: read time from /clock'),
        DeclareLaunchArgument('noise', default_value='nominal',
                              description='noise preset whose sensor sigmas are assumed'),
        DeclareLaunchArgument('sources', default_value='',
                              description='row sources, comma-separated: base_wrench, '
                              "joint_effort or both; empty: the params file's"),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_estimator)])
