"""`space-id demo`: the scenario on the multi-process graph, recorded, then replayed offline.

Starts the controller, estimator, recorder and sim as separate processes on a private ROS
domain, runs the scenario in lockstep with a progress line of simulated time, prints the
identification table and the bag's path, estimates again from the bag and checks that both
estimates agree. Every process it started is stopped however it ends; a process that dies
makes the demo fail with its name.
"""

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from space_id_bringup.graph import (
    REALTIME_PRIORITY,
    Graph,
    GraphError,
    activate,
    graph_domain,
    private_environment,
    wait_for_samples,
)
from space_id_bringup.offline import estimate_bag
from space_id_bringup.progress import Progress
from space_id_bringup.reports import estimate_report
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario
from space_id_common.schedule import SensorSchedule
from space_id_common.timebase import to_ns
from space_id_ros import contract
from space_id_ros.qos import profile

AGREEMENT = 1e-9  # relative difference allowed between the live and the offline estimate


# wall s the controller holds a measurement for the estimator's report (its
# identification_timeout, given below), and the sim a step for the controller's command:
# long, since lockstep must stay exact on a busy machine (5 s was outlasted with another
# graph run and a 10x message flood sharing the two cores)
IDENTIFICATION_WAIT = 30.0


def _difference(live: dict, estimate) -> float | None:
    """Largest live - offline parameter difference relative to the largest parameter; None
    unless both have an estimate (a run without contact has none)."""
    if 'theta' not in live or estimate is None:
        return None
    theta = estimate.theta
    return float(np.max(np.abs(np.asarray(live['theta']) - theta)) / np.max(np.abs(theta)))


def run_demo(scenario_arg: str, out: Path | None = None, storage: str = 'mcap',
             mode: str = 'lockstep', namespace: str = '', progress: bool = True,
             domain: int | None = None) -> dict:
    """Run the graph on one scenario; returns DESIGN.md's results object plus the bag."""
    path = scenario_path(scenario_arg)
    scenario = load_scenario(path)
    out = Path(out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}")
    bag = out / 'bag'
    if bag.exists():
        raise GraphError(f'{bag} exists already: give another --out')
    out.mkdir(parents=True, exist_ok=True)
    domain = graph_domain(domain)
    # printed first, so that a user's own nodes (rviz, a servicing stack) can attach
    print(f'space-id demo: ROS domain {domain} (ROS_DOMAIN_ID={domain}, '
          'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)', file=sys.stderr, flush=True)
    env = private_environment(domain)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = env['FASTRTPS_DEFAULT_PROFILES_FILE']
    import rclpy
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    rclpy.init(args=[])
    node = rclpy.create_node('space_id_demo', namespace=namespace or None)
    sim_time = [0.0]
    node.create_subscription(Clock, contract.CLOCK,
                             lambda m: sim_time.__setitem__(0, m.clock.sec
                                                            + m.clock.nanosec * 1e-9),
                             profile(contract.CLOCK_READER_QOS))
    client = node.create_client(Trigger, contract.client_name(contract.ESTIMATOR_NODE,
                                                              contract.SOLVE_SERVICE))
    bar = Progress(scenario.duration, f'{scenario.name} (graph)') if progress else None
    start = time.perf_counter()
    try:
        with Graph(env, out / 'logs') as graph:
            common = {'use_sim_time': True}
            # the control loop's two nodes ahead of the rest of the machine (graph.md)
            loop = {'realtime_priority': REALTIME_PRIORITY}
            # the managed nodes wait for their transitions, driven below
            graph.start('contact_controller', {**common, **loop, 'scenario': str(path),
                                               'wait_for_command_readers': 2,
                                               'identification_timeout': IDENTIFICATION_WAIT,
                                               'autostart': False}, namespace)
            accuracy = scenario.estimator.accuracy
            graph.start('estimator', {**common, 'noise': scenario.noise,
                                      'control_dt': scenario.control_dt,
                                      **({'accuracy': [accuracy.mass, accuracy.com,
                                                       accuracy.inertia]} if accuracy else {}),
                                      'autostart': False}, namespace)
            activate(node, graph)
            graph.start('bag_recorder', {**common, 'output': str(bag), 'storage': storage},
                        namespace)
            sim_params = {**loop, 'scenario': str(path), 'mode': mode,
                          'wait_for_subscribers': 3, 'wait_for_all_readers': 1}
            if scenario.controller.release_when_identified:
                # the controller holds a measurement until the estimator's report of the step
                # before: the sim waits longer than that for the command before it counts a
                # deadline miss, so lockstep stays exact
                sim_params['command_timeout'] = IDENTIFICATION_WAIT + 1.0
            graph.start('sim', sim_params, namespace)
            graph.expected_exit.add('sim')
            while graph.alive('sim'):
                rclpy.spin_once(node, timeout_sec=0.1)
                graph.check()
                if bar:
                    bar.update(sim_time[0])
            graph.check()
            if bar:
                bar.close()
                bar = None
            # every navigation sample the estimator's merge hands on by the sim's last step
            # (an early ending too): one per step with the default sensor streams
            last_ns = min(scenario.steps, round(sim_time[0] / scenario.control_dt)) \
                * to_ns(scenario.control_dt)
            samples = SensorSchedule(scenario).merged_by('target_odom', last_ns)
            live = wait_for_samples(node, client, samples, graph, timeout=60.0)
            wall = time.perf_counter() - start
            graph.expected_exit.add('bag_recorder')
            if graph.interrupt('bag_recorder') != 0:
                raise GraphError(f"bag_recorder did not close the bag cleanly: "
                                 f"{graph.tail('bag_recorder')}")
    finally:
        if bar:
            bar.close()
        node.destroy_node()
        rclpy.try_shutdown()
    offline = estimate_bag(bag, noise=scenario.noise, every=1.0)
    difference = _difference(live, offline.estimate)
    status = offline.sim_status or {}
    report = {'scenario': scenario.name, **estimate_report(offline.estimate, offline.truth),
              'contact': {'impacts': int(status.get('impacts', 0)),
                          'separations': int(status.get('separations', 0)),
                          'separations_after_settle': int(status.get(
                              'separations_after_settle', 0)),
                          'min_distance': float(status.get('min_distance', 'nan'))},
              'ending': {'ending': status.get('ending', 'duration'),
                         'reason': status.get('ending_reason', '')},
              'timing': {'sim_s': float(status.get('sim_time', scenario.duration)),
                         'wall_s': wall,
                         'real_time_factor': float(status.get('sim_time', scenario.duration))
                         / wall,
                         # the sim's own, from its first step (start-up left out): the
                         # lockstep graph's speed, 1 in realtime mode
                         'sim_real_time_factor': float(status.get('real_time_factor', 0.0)),
                         'deadline_misses': int(status.get('deadline_misses', 0)),
                         # when the latest misses came (the host's monotonic clock, s)
                         'miss_times': [float(t) for t in
                                        str(status.get('miss_times', '')).split(',') if t]},
              'bag': str(bag), 'domain': domain, 'live_samples': live['samples'],
              'offline_samples': offline.samples,
              'live_offline_relative_difference': difference,
              'live_offline_agree': (difference <= AGREEMENT if difference is not None
                                     else 'theta' not in live and offline.estimate is None)}
    from space_id_bringup.plots import plot_estimates

    history = [(t, e) for t, e in offline.history if e is not None]
    if history and offline.truth is not None:
        arrays = {
            't': np.array([t for t, _ in history]),
            'parameters': np.array([e.parameters for _, e in history]),
            'parameters_std': np.array([e.parameters_std for _, e in history]),
        }
        report['plots'] = [str(plot_estimates(out / 'estimate.png', arrays, offline.truth,
                                              scenario.name))]
    (out / 'results.json').write_text(json.dumps(report, indent=2) + '\n')
    return report
