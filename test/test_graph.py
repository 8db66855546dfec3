"""The node graph over real DDS: separate processes, bags, replay, namespaces,
time modes, and a controller that dies."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from bagtools import mcap_topic_counts, topic_counts
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from rclpy.qos import QoSProfile
from rosgraph import ROBOT_PARAMS, SideNode, short_scenario
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from space_id_bringup.closed_loop import run_closed_loop
from space_id_bringup.demo import run_demo
from space_id_bringup.graph import REALTIME_PRIORITY, Graph, private_environment, random_domain
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_estimator.estimator import MomentumEstimator
from space_id_estimator.session import estimator_config
from space_id_ros.diagnostics import values_of
from space_id_ros.realtime import realtime_allowed
from space_id_sim.lockstep import REALTIME_LEAD

pytestmark = [pytest.mark.ros, pytest.mark.slow]
NAMESPACE = '/servicer'


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """One 20 s nominal run of the whole graph under a namespace, recorded and replayed
    offline by the demo, with an outside servicing node listening to the estimate."""
    tmp = tmp_path_factory.mktemp('graph')
    scenario = short_scenario(tmp, 20.0)
    domain = random_domain()
    side = SideNode('servicing_client', domain, namespace=NAMESPACE)
    received = []

    def on_inertia(msg):
        with side.lock:
            received.append(msg)

    covariances = []

    def on_covariance(msg):
        with side.lock:
            covariances.append(msg)

    # default QoS, as another servicing node would subscribe
    side.node.create_subscription(InertiaStamped, 'target/inertia', on_inertia, QoSProfile(
        depth=10))
    side.node.create_subscription(Float64MultiArray, 'target/inertia/covariance',
                                  on_covariance, QoSProfile(depth=10))
    try:
        report = run_demo(str(scenario), tmp / 'run', namespace=NAMESPACE, progress=False,
                          domain=domain)
        side.wait_for(lambda: len(received) >= 17, timeout=10.0)
    finally:
        side.close()
    return {'scenario': scenario, 'report': report, 'received': received, 'tmp': tmp,
            'covariances': covariances, 'domain': domain}


def test_graph_gives_the_in_process_estimate(recorded):
    scenario = load_scenario(recorded['scenario'])
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    theta = estimator.solve().theta
    graph_theta = np.asarray(recorded['report']['estimate']['theta'])
    assert np.max(np.abs(graph_theta - theta)) / np.max(np.abs(theta)) <= 1e-6
    assert recorded['report']['live_samples'] == scenario.steps
    assert recorded['report']['domain'] == recorded['domain']
    assert recorded['report']['ending'] == {'ending': 'duration',
                                            'reason': 'ran the 20.0 s of the scenario'}
    assert recorded['report']['timing']['deadline_misses'] == 0


def test_the_covariance_is_of_the_published_quantities_and_says_so(recorded):
    """In InertiaStamped's field order, each axis labelled with those fields, and paired
    with its estimate by the stamp in its layout."""
    from space_id_common.parameters import INERTIA_FIELD_INDEX, INERTIA_FIELDS, KEYS
    from space_id_ros.conversions import covariance_from_message

    assert len(recorded['covariances']) >= 17
    msg = recorded['covariances'][-1]
    stamp, labels, matrix = covariance_from_message(msg)
    assert labels == INERTIA_FIELDS and msg.layout.dim[2].label == msg.layout.dim[1].label
    stamps = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
              for m in recorded['received']}
    assert stamp in stamps  # its estimate, by stamp
    np.testing.assert_allclose(matrix, matrix.T)
    # its diagonal is the reported uncertainty of mass, CoM and inertia about the CoM, not
    # that of the parameters about the frame origin (their inertia variances differ)
    std = recorded['report']['estimate']['std_physical']
    np.testing.assert_allclose(np.sqrt(np.diag(matrix)),
                               [std[KEYS[i]] for i in INERTIA_FIELD_INDEX], rtol=0.05)


def test_bag_is_complete_for_both_readers(recorded):
    bag = recorded['report']['bag']
    steps = load_scenario(recorded['scenario']).steps
    counts = topic_counts(bag)
    assert counts == mcap_topic_counts(bag)
    for topic in ('joint_states', 'base/odom', 'base/wrench', 'target/odom',
                  'arm/joint_command', 'base/wrench_command'):
        assert counts[f'{NAMESPACE}/{topic}'] == steps, topic
    assert counts['/clock'] == steps
    assert counts[f'{NAMESPACE}/sim/contact'] == steps
    assert counts[f'{NAMESPACE}/robot_description'] == 1
    assert counts[f'{NAMESPACE}/sim/target_truth'] == 1
    assert counts[f'{NAMESPACE}/sim/markers'] >= 190
    assert counts[f'{NAMESPACE}/target/inertia'] >= 17  # every second once solvable
    assert counts['/tf'] == 2 * steps  # world -> base_link, world -> target: every step


def test_bag_tf_is_the_odometry_pose(recorded):
    from bagtools import read_messages

    poses, transforms = {}, []
    for topic, msgtype, _, msg in read_messages(recorded['report']['bag']):
        if msgtype == 'nav_msgs/msg/Odometry' and len(poses) < 400:
            p = msg.pose.pose
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            poses[(stamp, msg.child_frame_id)] = (p.position.x, p.position.y, p.position.z,
                                                  p.orientation.x, p.orientation.w)
        elif topic == '/tf' and len(transforms) < 200:
            transforms += msg.transforms
    # the graph's frames carry its namespace: two graphs never share a frame
    assert {t.child_frame_id for t in transforms} == {'servicer/base_link', 'servicer/target'}
    for t in transforms:
        assert t.header.frame_id == 'servicer/world'
        stamp = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
        r, q = t.transform.translation, t.transform.rotation
        assert poses[(stamp, t.child_frame_id)] == (r.x, r.y, r.z, q.x, q.w)


def test_offline_estimate_reproduces_the_live_one(recorded):
    report = recorded['report']
    assert report['live_offline_agree']
    assert report['live_offline_relative_difference'] <= 1e-9
    out = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'estimate',
                          report['bag'], '--json'], capture_output=True, text=True,
                         timeout=120, check=True)
    offline = json.loads(out.stdout)
    theta, live = np.asarray(offline['estimate']['theta']), np.asarray(
        report['estimate']['theta'])
    assert np.max(np.abs(theta - live)) / np.max(np.abs(live)) <= 1e-9


def test_outside_node_under_the_namespace_gets_good_estimates(recorded):
    received = recorded['received']
    assert len(received) >= 17
    last = received[-1].inertia
    truth = recorded['report']['truth']
    assert abs(last.m - truth['mass']) / truth['mass'] <= 0.005
    com = np.array([last.com.x, last.com.y, last.com.z])
    assert np.linalg.norm(com - truth['com']) <= 0.005
    # inertia: within the estimator's own reported 3 sigma (docs/estimator.md)
    std = recorded['report']['estimate']['std_physical']
    for key, value, true in (('inertia_xx', last.ixx, truth['inertia'][0][0]),
                             ('inertia_yy', last.iyy, truth['inertia'][1][1]),
                             ('inertia_zz', last.izz, truth['inertia'][2][2])):
        assert abs(value - true) <= 3 * std[key] + 1e-9, key


def test_player_feeds_a_live_estimator_the_same_estimate(recorded):
    report = recorded['report']
    answer = _replayed(report['bag'], recorded['tmp'] / 'replay_logs', report['live_samples'])
    assert answer['samples'] == report['live_samples']
    theta, live = np.asarray(answer['theta']), np.asarray(report['estimate']['theta'])
    assert np.max(np.abs(theta - live)) / np.max(np.abs(live)) <= 1e-9
    # the answer carries the floor of its own information: finite, positive, and below the
    # reported one-sigma of the mass (the bound is the information before any widening)
    bound = answer['bound']
    assert set(bound) == {'mass_rel', 'com_m', 'inertia_rel_fro'}
    assert all(np.isfinite(v) and v > 0 for v in bound.values())
    assert bound['mass_rel'] <= answer['std'][0] / answer['mass'] * (1 + 1e-9)


def _sim_diagnostics(side: SideNode, store: list) -> None:
    def on_diagnostics(msg):
        values = values_of(msg, '/sim')
        if values is not None:
            with side.lock:
                store.append((time.monotonic(), msg.status[0].level, msg.status[0].message,
                              values))
    side.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)


@pytest.mark.parametrize('priority', [0, REALTIME_PRIORITY])
def test_realtime_mode_is_wired_to_the_wall_clock(tmp_path, priority):
    """The sim node in `realtime` mode paces by the wall clock (the pacing itself, catch-up
    and holds included, is tested in-process with a fake clock in test_lockstep.py): here
    only that the node is wired to it, to the end of the scenario. What holds on a machine
    of any speed or load: simulated time never runs ahead of the sim's wall clock by more
    than the stepper's lead (lockstep.REALTIME_LEAD of a period), a sim
    that fell behind it counted the polls that came late, /clock carries the simulated time
    to the end. How close to 1 the rate comes is the machine's (measured by the realtime
    benchmark, not asserted). The target starts 2 m away without spin and the sensors are
    exact, so the arm holds still and the run makes no contact whatever the load: the
    controller's commands stay near zero however late they come (a tumbling face is followed
    by the wrist, and a controller that falls behind wall time can wind it to its limit)."""
    scenario = short_scenario(tmp_path, 5.0, noise='none')
    last_step = 5.0 - 0.005 - 1e-6  # the /clock of the last step integrated (5 ms period)
    text = scenario.read_text().replace('gap: 0.05', 'gap: 2.0')
    scenario.write_text(text.replace('angular_velocity: [0.15, 0.04, 0.04]',
                                     'angular_velocity: [0.0, 0.0, 0.0]'))
    domain = random_domain()
    side = SideNode('clock_watch', domain)
    clocks, diagnostics = [], []

    def on_clock(msg):
        with side.lock:
            clocks.append((time.monotonic(), msg.clock.sec + msg.clock.nanosec * 1e-9))

    side.node.create_subscription(Clock, '/clock', on_clock, 100)
    # readers of sim/contact and sim/markers too, so that the sim, told to wait for all
    # readers, starts only once this node is matched (on a busy machine discovery can take
    # longer than the window looked at)
    for kind, topic in ((WrenchStamped, 'sim/contact'), (MarkerArray, 'sim/markers')):
        side.node.create_subscription(kind, topic, lambda _: None, 10)
    _sim_diagnostics(side, diagnostics)
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            # at normal scheduling (the fair-turn executor) and at the demo's priority
            loop = {'realtime_priority': priority}
            graph.start('contact_controller', {'scenario': str(scenario), **loop})
            graph.start('sim', {'scenario': str(scenario), 'mode': 'realtime',
                                'wait_for_all_readers': 1, **loop})
            graph.expected_exit.add('sim')
            assert graph.wait('sim', timeout=90) == 0, graph.tail('sim')
        side.wait_for(lambda: bool(diagnostics) and diagnostics[-1][3]['state'] == 'done'
                      and bool(clocks) and clocks[-1][1] >= last_step, 30)
    finally:
        side.close()
    final = diagnostics[-1][3]
    assert final['ending'] == 'duration', final['ending_reason']
    assert final['mode'] == 'realtime'
    # the loop's threads at the realtime priority asked for, where this user may have it
    if not priority:
        assert final['scheduling'] == 'normal (realtime_priority 0)'
    elif realtime_allowed(priority):
        assert final['scheduling'] == f'SCHED_FIFO {priority}'
    else:
        assert final['scheduling'].startswith(f'normal (SCHED_FIFO {priority} refused')
    # simulated time over the sim's own wall time since its first step: never ahead by
    # more than the lead
    rate, sim_time = float(final['real_time_factor']), float(final['sim_time'])
    assert 0.0 < rate and sim_time - sim_time / rate <= REALTIME_LEAD * 0.005 + 1e-6, rate
    if rate < 0.9:  # behind: the sim saw polls come later than a period
        assert int(final['overruns']) >= 1, final
    assert 'deadline_misses' in final
    # the controller answered: its round trips are timed, in order of size
    trip = [float(final[f'round_trip_{k}_ms']) for k in ('p50', 'p90', 'max')]
    assert 0.0 < trip[0] <= trip[1] <= trip[2], trip
    # and how late the sim itself published its steps after their boundaries
    lag = [float(final[f'lag_{k}_ms']) for k in ('p50', 'p90', 'max')]
    assert 0.0 < lag[0] <= lag[1] <= lag[2], lag
    stamps = [t for _, t in clocks]
    assert stamps == sorted(stamps) and stamps[-1] >= last_step, stamps[-3:]


def test_a_dead_controller_puts_the_sim_in_its_safe_state(tmp_path):
    scenario = short_scenario(tmp_path, 30.0)
    domain = random_domain()
    side = SideNode('safety_watch', domain)
    diagnostics = []
    _sim_diagnostics(side, diagnostics)
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('contact_controller', {'scenario': str(scenario)})
            graph.start('sim', {'scenario': str(scenario), 'diagnostics_period': 0.1})
            assert side.wait_for(lambda: any(float(d[3]['sim_time']) >= 2.0
                                             for d in diagnostics), 60)
            os.kill(graph.procs['contact_controller'][0].pid, signal.SIGKILL)
            assert side.wait_for(lambda: any(d[3]['state'] == 'safe' for d in diagnostics),
                                 30)
            assert graph.alive('sim')  # still simulating, braked
    finally:
        side.close()
    safe = next(d for d in diagnostics if d[3]['state'] == 'safe')
    assert safe[1] == DiagnosticStatus.ERROR
    assert int(safe[3]['deadline_misses']) >= 1
    assert float(safe[3]['safe_since']) >= 2.0


def test_demo_fails_naming_a_process_that_died(tmp_path):
    scenario = short_scenario(tmp_path, 30.0)
    out = tmp_path / 'run'
    demo = subprocess.Popen([sys.executable, '-m', 'space_id_bringup.cli', 'demo',
                             str(scenario), '--out', str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        pids = out / 'logs' / 'pids.json'
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
                pids.exists() and 'sim' in json.loads(pids.read_text() or '{}')):
            time.sleep(0.2)
        time.sleep(3.0)
        os.kill(json.loads(pids.read_text())['contact_controller'], signal.SIGKILL)
        _, err = demo.communicate(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode != 0
    assert 'contact_controller' in err
    # every process the demo started is gone
    for pid in json.loads(pids.read_text()).values():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def _released_in_process(tmp_path, extra: str = '') -> tuple:
    """Target A released once identified (with `extra` scenario keys): the scenario's
    path, and the in-process run's estimator and result."""
    path = tmp_path / 'release.yaml'
    # 60 s, the scenario's own: the release ends it (later with realistic sensors than 10 s)
    path.write_text((short_scenario(tmp_path, 60.0, base='target_a')).read_text() + extra
                    + 'controller: {release_when_identified: true}\n'
                    'estimator: {accuracy: {mass: 0.05, com: 0.05, inertia: 0.5}}\n')
    scenario = load_scenario(path)
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    result = run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    assert result.ending['ending'] == 'released'
    return path, estimator, result


def test_graph_releases_on_the_same_step_as_in_process(tmp_path):
    """The estimator's progress crosses the graph on target/identification, the release
    ends the run through controller/ending: same ending, same last step, same estimate."""
    path, estimator, result = _released_in_process(tmp_path)
    report = run_demo(str(path), tmp_path / 'run', progress=False)
    assert report['ending'] == result.ending
    assert report['timing']['sim_s'] == pytest.approx(result.timing['sim_s'])
    assert report['live_samples'] == estimator.samples
    theta = estimator.solve().theta
    graph_theta = np.asarray(report['estimate']['theta'])
    assert np.max(np.abs(graph_theta - theta)) / np.max(np.abs(theta)) <= 1e-6
    assert report['contact']['separations_after_settle'] == 0
    assert report['timing']['deadline_misses'] == 0


def test_player_leaves_out_what_would_steer_or_duplicate_a_live_graph():
    from space_id_bringup.player_node import _skipped

    for topic in ('target/inertia', 'target/inertia/covariance', 'estimator/markers'):
        assert _skipped(f'{NAMESPACE}/{topic}', keep_estimates=False)
        assert not _skipped(f'{NAMESPACE}/{topic}', keep_estimates=True)
    for topic in ('arm/joint_command', 'controller/ending', 'target/identification'):
        assert _skipped(f'{NAMESPACE}/{topic}', keep_estimates=True)
    assert not _skipped(f'{NAMESPACE}/target/odom', keep_estimates=False)


def test_nodes_yaml_reaches_a_node_under_a_namespace(tmp_path):
    from rcl_interfaces.srv import GetParameters

    from space_id_common.paths import config_dir

    params = tmp_path / 'nodes.yaml'
    text = (config_dir() / 'nodes.yaml').read_text()
    assert '    block: 0.5\n' in text
    params.write_text(text.replace('    block: 0.5\n', '    block: 0.7\n'))
    domain = random_domain()
    side = SideNode('parameter_client', domain, namespace=NAMESPACE)
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', None, NAMESPACE, params_file=params)
            request = GetParameters.Request(names=['block', 'use_sim_time'])
            result = side.call(GetParameters, 'estimator/get_parameters', timeout=30.0,
                               request=request)
            graph.check()
    finally:
        side.close()
    assert result is not None
    block, sim_time = result.values
    assert block.double_value == 0.7  # the file's value, not the declared default
    assert sim_time.bool_value is True


def test_a_parameter_set_at_runtime_applies_or_is_refused(tmp_path):
    """What `ros2 param set` does: a parameter the node reads as it goes changes; one read
    at start-up only is read-only, and the set is refused with the reason."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    domain = random_domain()
    side = SideNode('parameter_setter', domain, namespace=NAMESPACE)

    def value(kind, **field):
        return ParameterValue(type=kind, **field)

    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('contact_controller', {'start_timeout': 0.0}, NAMESPACE)
            request = SetParameters.Request(parameters=[
                Parameter(name='diagnostics_period',
                          value=value(ParameterType.PARAMETER_DOUBLE, double_value=0.25)),
                Parameter(name='scenario',
                          value=value(ParameterType.PARAMETER_STRING, string_value='target_b'))])
            result = side.call(SetParameters, 'contact_controller/set_parameters',
                               timeout=30.0, request=request)
            get = side.call(GetParameters, 'contact_controller/get_parameters', timeout=10.0,
                            request=GetParameters.Request(names=['diagnostics_period',
                                                                 'scenario']))
            graph.check()
    finally:
        side.close()
    dynamic, read_only = result.results
    assert dynamic.successful
    assert not read_only.successful and 'read-only' in read_only.reason
    assert get.values[0].double_value == 0.25
    assert get.values[1].string_value == 'paper_cube'


def test_a_measurement_subscription_takes_a_qos_override(tmp_path):
    from rclpy.qos import ReliabilityPolicy

    domain = random_domain()
    side = SideNode('qos_reader', domain, namespace=NAMESPACE)
    topic = f'{NAMESPACE}/target/odom'
    override = {f'qos_overrides.{topic}.subscription.reliability': 'best_effort'}
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', {**override, **ROBOT_PARAMS}, NAMESPACE)
            deadline = time.monotonic() + 30.0
            infos = []
            while not infos and time.monotonic() < deadline:
                infos = side.node.get_subscriptions_info_by_topic(topic)
                time.sleep(0.1)
            others = side.node.get_subscriptions_info_by_topic(f'{NAMESPACE}/joint_states')
            graph.check()
    finally:
        side.close()
    assert [i.qos_profile.reliability for i in infos] == [ReliabilityPolicy.BEST_EFFORT]
    assert [i.qos_profile.reliability for i in others] == [ReliabilityPolicy.RELIABLE]


def test_deactivating_the_controller_puts_the_sim_in_its_safe_state(tmp_path):
    """The controller is a managed node: driven to active by hand, then deactivated, it
    stops commanding and the sim holds, then brakes; the node itself keeps running."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    scenario = short_scenario(tmp_path, 30.0)
    domain = random_domain()
    side = SideNode('lifecycle_driver', domain)
    diagnostics = []
    _sim_diagnostics(side, diagnostics)

    def change(transition):
        request = ChangeState.Request(transition=Transition(id=transition))
        return side.call(ChangeState, 'contact_controller/change_state', timeout=30.0,
                         request=request)

    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('contact_controller', {'scenario': str(scenario), 'autostart': False})
            graph.start('sim', {'scenario': str(scenario), 'diagnostics_period': 0.1})
            assert change(Transition.TRANSITION_CONFIGURE).success
            assert change(Transition.TRANSITION_ACTIVATE).success
            assert side.wait_for(lambda: any(float(d[3]['sim_time']) >= 2.0
                                             for d in diagnostics), 60)
            assert change(Transition.TRANSITION_DEACTIVATE).success
            assert side.wait_for(lambda: any(d[3]['state'] == 'safe' for d in diagnostics),
                                 30)
            assert graph.alive('sim') and graph.alive('contact_controller')
    finally:
        side.close()
    safe = next(d for d in diagnostics if d[3]['state'] == 'safe')
    assert float(safe[3]['safe_since']) >= 2.0


def _thinned_bag(source, path) -> dict:
    """The measurement topics of a recorded bag, thinned so that they share no stamp:
    target/odom keeps every 10th message, joint_states and base/odom the odd ones (each
    message untouched, still the measurement of its own stamp); returns what was kept."""
    from space_id_bringup.bags.reader import BagReader
    from space_id_bringup.bags.writer import BagWriter, TopicSpec
    from space_id_ros import contract

    keep = {'target/odom': lambda k: k % 10 == 0, 'joint_states': lambda k: k % 2 == 1,
            'base/odom': lambda k: k % 2 == 1, 'base/wrench': lambda k: True,
            'robot_description': lambda k: True}
    names = {f'{NAMESPACE}/{t}': t for t in keep}
    qos = {t.name: t.qos.as_dict() for t in contract.GRAPH_TOPICS}
    seen, kept = dict.fromkeys(keep, 0), dict.fromkeys(keep, 0)
    with BagReader(source) as reader, BagWriter(path) as writer:
        for name, short in names.items():
            writer.add_topic(TopicSpec(name, reader.topics[name], qos[short]))
        for message in reader.messages(set(names)):
            short = names[message.topic]
            if keep[short](seen[short]):
                writer.write(message.topic, message.log_ns, message.data)
                kept[short] += 1
            seen[short] += 1
    return kept


def _replayed(bag, tmp, samples: int) -> dict:
    """The answer of ~/solve of a live estimator fed `bag` by bag_player."""
    from space_id_ros import contract

    domain = random_domain()
    side = SideNode('replay_client', domain, namespace=NAMESPACE)
    try:
        with Graph(private_environment(domain), tmp) as graph:
            # the frames of the graph that recorded it (its namespace's: run_config.py)
            frames = contract.frame_parameters(contract.prefixed(
                contract.DEFAULT_FRAMES, contract.frame_prefix_of(NAMESPACE)))
            graph.start('estimator', {'noise': 'nominal', **frames}, NAMESPACE)
            graph.start('bag_player', {'bag': str(bag), 'rate': 0.0}, NAMESPACE)
            graph.expected_exit.add('bag_player')
            assert graph.wait('bag_player', timeout=180) == 0, graph.tail('bag_player')
            answer = side.solve_until(samples)
            graph.check()
    finally:
        side.close()
    return answer


def test_a_bag_whose_topics_share_no_stamp_gives_one_estimate_offline_and_replayed(recorded):
    thinned = recorded['tmp'] / 'thinned'
    kept = _thinned_bag(recorded['report']['bag'], thinned)
    out = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'estimate',
                          str(thinned), '--noise', 'nominal', '--json'], capture_output=True,
                         text=True, timeout=120, check=True)
    offline = json.loads(out.stdout)
    assert offline['rejected'] == {}
    # every navigation sample but those the merge still holds at the end (no stream past)
    assert kept['target/odom'] - 2 <= offline['samples'] <= kept['target/odom']
    estimate = offline['estimate']
    assert estimate is not None and estimate['physical']
    truth = recorded['report']['truth']
    # a tenth of the navigation, half the robot state: still the target, within 3 sigma
    assert abs(estimate['mass'] - truth['mass']) <= 3 * estimate['std'][0]
    live = _replayed(thinned, recorded['tmp'] / 'thinned_logs', offline['samples'])
    assert live['samples'] == offline['samples']
    assert live['theta'] == estimate['theta']  # the same merge, the same numbers: exactly


def test_graph_equals_in_process_with_sensors_at_their_own_rates(tmp_path):
    """Navigation at 10 Hz and 100 ms late, joints at 500 Hz, base at 100 Hz, the wrench at
    200 Hz: the controller acts on the latest of each, the estimator merges them, the
    release waits for the report the navigation latency delays; the graph gives the same
    run as in-process, exactly."""
    path, estimator, result = _released_in_process(tmp_path, 'sensors: realistic\n')
    assert result.contact['impacts'] == 1
    report = run_demo(str(path), tmp_path / 'run', progress=False)
    assert report['ending'] == result.ending
    assert report['timing']['sim_s'] == result.timing['sim_s']
    assert report['live_samples'] == estimator.samples
    assert report['estimate']['theta'] == estimator.solve().theta.tolist()
    assert report['contact']['impacts'] == result.contact['impacts']
    assert report['timing']['deadline_misses'] == 0
    assert report['live_offline_agree']
