"""The space_id graph on a full ROS 2 install: the same nodes and parameters as
`space-id demo` (sim, contact controller, estimator, bag recorder).

    ros2 launch space_id space_id.launch.py scenario:=target_b namespace:=/servicer \
        bag:=bags/target_b storage:=mcap mode:=lockstep record:=true

The sim and the controller run at `realtime_priority` (SCHED_FIFO, default 50; 0: normal
scheduling), as `space-id demo` runs them.

The estimator's noise preset, measurement period and accuracy come from the scenario file;
the controller and the estimator are managed nodes, configured then activated here; when
the sim ends its run, everything is shut down.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown, matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

from space_id_bringup.graph import BLAS_THREADS, REALTIME_PRIORITY
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario


def _managed(node: LifecycleNode) -> list:
    """Configure `node` now, and activate it once it is inactive (configured)."""
    def change(transition: int) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                           transition_id=transition))
    return [node, RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=node, goal_state='inactive',
                entities=[change(Transition.TRANSITION_ACTIVATE)])),
            change(Transition.TRANSITION_CONFIGURE)]


def _graph(context) -> list:
    params = os.path.join(get_package_share_directory('space_id'), 'config', 'nodes.yaml')
    name = LaunchConfiguration('scenario').perform(context)
    namespace = LaunchConfiguration('namespace').perform(context)
    scenario = load_scenario(scenario_path(name))
    accuracy = scenario.estimator.accuracy
    sim_time = {'use_sim_time': True}
    loop = {'realtime_priority': int(LaunchConfiguration('realtime_priority').perform(context))}
    # one BLAS thread per node, as `space-id demo` (graph.BLAS_THREADS); a value set outside wins
    env = {name: os.environ.get(name, '1') for name in BLAS_THREADS}
    controller = LifecycleNode(
        package='space_id', executable='contact_controller_node', name='contact_controller',
        namespace=namespace,
        additional_env=env,
        parameters=[params, sim_time, loop, {'scenario': name, 'wait_for_command_readers': 2,
                                             'autostart': False}])
    estimator = LifecycleNode(
        package='space_id', executable='estimator_node', name='estimator',
        namespace=namespace,
        additional_env=env,
        parameters=[params, sim_time, {
            'noise': scenario.noise, 'control_dt': scenario.control_dt,
            'sources': list(scenario.estimator.sources), 'autostart': False,
            'accuracy': [accuracy.mass, accuracy.com, accuracy.inertia] if accuracy
            else [0.0]}])
    recorder = Node(
        package='space_id', executable='bag_recorder_node', name='bag_recorder',
        namespace=namespace, condition=IfCondition(LaunchConfiguration('record')),
        additional_env=env,
        parameters=[params, sim_time, {'output': LaunchConfiguration('bag'),
                                       'storage': LaunchConfiguration('storage')}])
    readers = 3 if LaunchConfiguration('record').perform(context).lower() == 'true' else 2
    sim = Node(
        package='space_id', executable='sim_node', name='sim', namespace=namespace,
        additional_env=env,
        parameters=[params, loop, {'scenario': name, 'mode': LaunchConfiguration('mode'),
                                   'wait_for_subscribers': readers,
                                   'wait_for_all_readers': 1 if readers == 3 else 0}])
    shutdown = RegisterEventHandler(OnProcessExit(
        target_action=sim, on_exit=[EmitEvent(event=Shutdown(reason='the sim ended'))]))
    return [*_managed(controller), *_managed(estimator), recorder, sim, shutdown]


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument('scenario', default_value='paper_cube',
                              description='scenario YAML: a path or a name under config/'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the whole graph'),
        DeclareLaunchArgument('record', default_value='true',
                              description='true | false: record the graph to a bag'),
        DeclareLaunchArgument('bag', default_value='', description='bag folder to create'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap | sqlite3'),
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='lockstep | realtime'),
        DeclareLaunchArgument('realtime_priority', default_value=str(REALTIME_PRIORITY),
                              description='SCHED_FIFO priority of the sim and the '
                              'controller (1-99); 0: normal scheduling'),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_graph)])
