"""`space-id demo`: the scenario on the multi-process graph, recorded, then replayed offline.

Starts the controller, estimator, recorder and sim as separate processes on a private ROS
domain, with the parameters of the one run configuration (run_config.py), runs the scenario
with a progress line of simulated time, prints the identification table and the bag's path,
estimates again from the bag and checks that both estimates agree. In lockstep no sample is
lost (the sim waits for its readers), so the estimator gets every measurement the sim
published; in realtime a measurement may be lost, and the report counts the missing ones
per topic. Every process it started is stopped however it ends; a process that dies makes
the demo fail with its name, a graph that stalls with its own exit status (`results.json`
and the bag are still written).
"""

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from space_id_bringup.graph import (
    Graph,
    GraphError,
    activate,
    graph_domain,
    private_environment,
    wait_for_estimator,
)
from space_id_bringup.offline import estimate_bag
from space_id_bringup.progress import Progress
from space_id_bringup.reports import estimate_report
from space_id_bringup.run_config import GraphOptions, node_parameters
from space_id_common.exit_codes import ExitCode
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario
from space_id_common.status import SimStatus, StatusError
from space_id_ros import contract
from space_id_ros.diagnostics import values_of
from space_id_ros.qos import profile

AGREEMENT = 1e-9  # relative difference allowed between the live and the offline estimate


def _difference(live: dict, estimate) -> float | None:
    """Largest live - offline parameter difference relative to the largest parameter; None
    unless both have an estimate (a run without contact has none)."""
    if 'theta' not in live or estimate is None:
        return None
    theta = estimate.theta
    return float(np.max(np.abs(np.asarray(live['theta']) - theta)) / np.max(np.abs(theta)))


def published_by_topic(status: SimStatus) -> dict[str, int]:
    """The measurement messages the sim reports it published, by topic."""
    return {contract.SENSOR_TOPICS[sensor]: n for sensor, n in status.published.items()}


def missing_by_topic(status: SimStatus | None, received: dict) -> dict[str, int]:
    """Measurements the sim published that the estimator did not receive, by topic."""
    if status is None:
        return {}
    return {topic: n - int(received.get(topic, 0))
            for topic, n in published_by_topic(status).items()}


class _SimWatch:
    """The demo's view of the sim: simulated time from /clock, its state from its
    diagnostics (the typed record; the last one is its final state)."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock

        self.time = 0.0
        self.status: SimStatus | None = None
        node.create_subscription(Clock, contract.CLOCK, self._on_clock,
                                 profile(contract.CLOCK_READER_QOS))
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                 profile(contract.DIAGNOSTICS_QOS))

    def _on_clock(self, msg) -> None:
        self.time = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_diagnostics(self, msg) -> None:
        values = values_of(msg, '/sim')
        if values is not None:
            try:
                self.status = SimStatus.from_values(values)
            except StatusError:
                pass  # not our sim's (another node named sim on the domain)


def graph_parameters(path: Path, mode: str, bag: Path, storage: str,
                     namespace: str = '') -> dict[str, dict]:
    """Every node's parameters for the demo's graph: the run configuration's, recorded."""
    return node_parameters(load_scenario(path), path, GraphOptions(
        mode=mode, bag=str(bag), storage=storage, namespace=namespace))


def run_demo(scenario_arg: str, out: Path | None = None, storage: str = 'mcap',
             mode: str = 'lockstep', namespace: str = '', progress: bool = True,
             domain: int | None = None) -> dict:
    """Run the graph on one scenario; returns the results object (the `space-id run` keys,
    the bag, the live and offline agreement, the samples missing by topic, and `stall`
    where the graph stalled)."""
    path = scenario_path(scenario_arg)
    scenario = load_scenario(path)
    out = Path(out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}")
    bag = out / 'bag'
    if bag.exists():
        raise GraphError(f'{bag} exists already: give another --out', ExitCode.BAD_INPUT)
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
    from std_srvs.srv import Trigger

    rclpy.init(args=[])
    node = rclpy.create_node('space_id_demo', namespace=namespace or None)
    watch = _SimWatch(node)
    client = node.create_client(Trigger, contract.client_name(contract.ESTIMATOR_NODE,
                                                              contract.SOLVE_SERVICE))
    bar = Progress(scenario.duration, f'{scenario.name} (graph)') if progress else None
    params = graph_parameters(path, mode, bag, storage, namespace)
    stall = None
    start = time.perf_counter()
    try:
        with Graph(env, out / 'logs') as graph:
            graph.start('contact_controller', params['contact_controller'], namespace)
            graph.start('estimator', params['estimator'], namespace)
            activate(node, graph)
            graph.start('bag_recorder', params['bag_recorder'], namespace)
            graph.start('sim', params['sim'], namespace)
            graph.expected_exit.add('sim')
            while graph.alive('sim'):
                rclpy.spin_once(node, timeout_sec=0.1)
                graph.check()
                if bar:
                    bar.update(watch.time)
            graph.check()
            if bar:
                bar.close()
                bar = None
            rclpy.spin_once(node, timeout_sec=0.1)  # the sim's last diagnostics
            published = (published_by_topic(watch.status) if watch.status is not None
                         else None)
            try:
                # lockstep: every measurement the sim published reaches the estimator
                live = wait_for_estimator(node, client, graph, published,
                                          every=mode == 'lockstep')
            except GraphError as exc:
                if exc.code != ExitCode.TIMING:
                    raise
                stall, live = str(exc), exc.answer or {}
            wall = time.perf_counter() - start
            graph.expected_exit.add('bag_recorder')
            if graph.interrupt('bag_recorder') not in (ExitCode.OK, ExitCode.INTERRUPTED):
                raise GraphError(f"bag_recorder did not close the bag cleanly: "
                                 f"{graph.tail('bag_recorder')}")
    finally:
        if bar:
            bar.close()
        node.destroy_node()
        rclpy.try_shutdown()
    report = _report(scenario, out, bag, domain, live, wall, params['estimator'])
    if stall:
        report['stall'] = stall
    (out / 'results.json').write_text(json.dumps(report, indent=2) + '\n')
    return report


def _report(scenario, out: Path, bag: Path, domain: int, live: dict, wall: float,
            estimator_params: dict) -> dict:
    """The results object: the offline estimate of the bag (the same session, the same
    parameters as the live estimator) beside the live one, the sim's final state."""
    offline = estimate_bag(bag, params=estimator_params)
    difference = _difference(live, offline.estimate)
    try:
        status = SimStatus.from_values(offline.sim_status) if offline.sim_status else None
    except StatusError as exc:
        raise GraphError(f'the sim reported an unreadable final state: {exc}') from None
    contact = status.contact if status is not None else None
    sim_s = status.sim_time if status is not None else 0.0
    report = {'scenario': scenario.name, 'sources': list(offline.sources),
              **estimate_report(offline.estimate, offline.truth),
              'contact': {'impacts': contact.impacts if contact else 0,
                          'separations': contact.separations if contact else 0,
                          'separations_after_settle': (contact.separations_after_settle
                                                       if contact else 0),
                          'min_distance': contact.min_distance if contact else float('nan')},
              'ending': {'ending': status.ending if status else 'duration',
                         'reason': status.ending_reason if status else ''},
              'timing': {'sim_s': sim_s, 'wall_s': wall, 'real_time_factor': sim_s / wall,
                         # the sim's own, from its first step (start-up left out): the
                         # lockstep graph's speed, 1 in realtime mode
                         'sim_real_time_factor': status.real_time_factor if status else 0.0,
                         'deadline_misses': status.deadline_misses if status else 0,
                         'reader_waits': status.reader_waits if status else 0,
                         # when the latest misses came (the host's monotonic clock, s)
                         'miss_times': list(status.miss_times) if status else []},
              'bag': str(bag), 'domain': domain, 'live_samples': live.get('samples', 0),
              'offline_samples': offline.samples,
              # measurements the sim published that the live estimator never received
              'missing': missing_by_topic(status, live.get('received', {})),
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
    return report
