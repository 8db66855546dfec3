"""The space_id graph on a full ROS 2 install: the same nodes and parameters as
`space-id demo` (sim, contact controller, estimator, bag recorder).

    ros2 launch space_id space_id.launch.py scenario:=target_b namespace:=/servicer \
        bag:=bags/target_b storage:=mcap mode:=lockstep
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory('space_id'), 'config', 'nodes.yaml')
    scenario = LaunchConfiguration('scenario')
    namespace = LaunchConfiguration('namespace')
    arguments = [
        DeclareLaunchArgument('scenario', default_value='paper_cube',
                              description='scenario YAML: a path or a name under config/'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the whole graph'),
        DeclareLaunchArgument('noise', default_value='nominal',
                              description="the scenario's noise preset (estimator's wrench "
                              'sigma)'),
        DeclareLaunchArgument('accuracy', default_value='[0.0]',
                              description="the scenario's estimator.accuracy [mass rel, CoM "
                              'm, inertia rel], reported on target/identification; [0.0]: '
                              'none'),
        DeclareLaunchArgument('bag', default_value='', description='bag folder to create'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap | sqlite3'),
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='lockstep | realtime'),
    ]
    sim_time = {'use_sim_time': True}
    nodes = [
        Node(package='space_id', executable='contact_controller_node',
             name='contact_controller', namespace=namespace,
             parameters=[params, sim_time, {'scenario': scenario,
                                            'wait_for_command_readers': 2}]),
        Node(package='space_id', executable='estimator_node', name='estimator',
             namespace=namespace,
             parameters=[params, sim_time, {'noise': LaunchConfiguration('noise'),
                                            'accuracy': LaunchConfiguration('accuracy')}]),
        Node(package='space_id', executable='bag_recorder_node', name='bag_recorder',
             namespace=namespace,
             parameters=[params, sim_time, {'output': LaunchConfiguration('bag'),
                                            'storage': LaunchConfiguration('storage')}]),
        Node(package='space_id', executable='sim_node', name='sim', namespace=namespace,
             parameters=[params, {'scenario': scenario, 'mode': LaunchConfiguration('mode'),
                                  'wait_for_subscribers': 3, 'wait_for_all_readers': 1}]),
    ]
    return LaunchDescription(arguments + nodes)
