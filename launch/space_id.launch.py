"""The space_id graph on a full ROS 2 install: the same nodes and parameters as
`space-id demo` (sim, contact controller, estimator, bag recorder).

    ros2 launch space_id space_id.launch.py scenario:=target_b namespace:=/servicer \
        bag:=bags/target_b storage:=mcap mode:=lockstep record:=true use_sim_time:=true

Every node's parameters come from `space_id_bringup.run_config.node_parameters`, the
function `space-id demo` uses, so both run the same graph: in realtime mode the sim and the
controller run at SCHED_FIFO 50 (`realtime_priority`; lockstep at normal scheduling), and
the estimator's noise preset, row sources, measurement period and accuracy come from the
scenario file;
the controller and the estimator are managed nodes, configured then activated once here (a
later deactivate by an operator is kept); `use_sim_time` (true by default) is given to the
controller, the estimator and the recorder, never to the sim, which owns the clock; when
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
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node

from space_id_bringup.launch_actions import flag, managed
from space_id_bringup.run_config import GraphOptions, node_parameters
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario
from space_id_common.threads import BLAS_THREADS

# the nodes on the sim's clock, which take the use_sim_time argument (the sim publishes it)
SIM_CLOCK_NODES = ('contact_controller', 'estimator', 'bag_recorder')


def _graph(context) -> list:
    """The graph's actions for the launch arguments in `context`: run_config's parameters,
    `use_sim_time` given to the nodes on the sim's clock."""
    params = os.path.join(get_package_share_directory('space_id'), 'config', 'nodes.yaml')
    name = LaunchConfiguration('scenario').perform(context)
    namespace = LaunchConfiguration('namespace').perform(context)
    record = flag('record', LaunchConfiguration('record').perform(context))
    priority = LaunchConfiguration('realtime_priority').perform(context)
    options = GraphOptions(mode=LaunchConfiguration('mode').perform(context), record=record,
                           bag=LaunchConfiguration('bag').perform(context),
                           storage=LaunchConfiguration('storage').perform(context),
                           realtime_priority=int(priority) if priority else None,
                           namespace=namespace)
    path = scenario_path(name)
    # the same parameters as `space-id demo` gives (run_config.py)
    overrides = node_parameters(load_scenario(path), path, options)
    sim_time = flag('use_sim_time', LaunchConfiguration('use_sim_time').perform(context))
    for node_name in SIM_CLOCK_NODES:
        if node_name in overrides:
            overrides[node_name] = {**overrides[node_name], 'use_sim_time': sim_time}
    # one BLAS thread per node, as `space-id demo` (threads.BLAS_THREADS); a value set outside wins
    env = {name: os.environ.get(name, '1') for name in BLAS_THREADS}
    # the graph's Fast DDS profile, opted in here as the demo does (dds_profile:='' for none)
    profile = LaunchConfiguration('dds_profile').perform(context)
    if profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile

    def node(kind, executable: str, node_name: str, **kwargs):
        return kind(package='space_id', executable=executable, name=node_name,
                    namespace=namespace, additional_env=env,
                    parameters=[params, overrides[node_name]], **kwargs)

    controller = node(LifecycleNode, 'contact_controller_node', 'contact_controller')
    estimator = node(LifecycleNode, 'estimator_node', 'estimator')
    sim = node(Node, 'sim_node', 'sim')
    recorder = [node(Node, 'bag_recorder_node', 'bag_recorder')] if record else []
    shutdown = RegisterEventHandler(OnProcessExit(
        target_action=sim, on_exit=[EmitEvent(event=Shutdown(reason='the sim ended'))]))
    return [*managed(controller), *managed(estimator), *recorder, sim, shutdown]


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument('scenario', default_value='paper_cube',
                              description='scenario YAML: a path or a name under config/'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the whole graph'),
        DeclareLaunchArgument('record', default_value='true',
                              description='true | false: record the graph to a bag'),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description="true | false: the controller, the estimator and "
                              "the recorder run on the sim's /clock (the sim itself never)"),
        DeclareLaunchArgument('dds_profile', default_value=os.path.join(
            get_package_share_directory('space_id'), 'config', 'fastdds.xml'),
            description="Fast DDS profile of the graph's nodes (10 ms heartbeats: the "
            "lockstep sim's flow control waits less); empty: the middleware's defaults"),
        DeclareLaunchArgument('bag', default_value='', description='bag folder to create'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap | sqlite3'),
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='lockstep | realtime'),
        DeclareLaunchArgument('realtime_priority', default_value='',
                              description='SCHED_FIFO priority of the sim and the '
                              'controller (1-99; 0: normal scheduling); empty: the '
                              "mode's default (50 in realtime, 0 in lockstep)"),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_graph)])
