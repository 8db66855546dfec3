"""Stopping the nodes: Ctrl-C (SIGINT) ends every node that uses run() with status 130 after
a clean shutdown, wherever it is (the player mid-bag or waiting for a reader that
acknowledges nothing, any node idle), SIGTERM with 0; a recorder output that cannot be
written is refused at start-up in one line, and a player with too few readers names the
topics that lack them."""

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rosgraph import ROBOT_PARAMS, SideNode, short_scenario
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from streams import MEASUREMENT_TYPES, write_measurement_bag

from space_id_bringup.graph import Graph, node_command, private_environment, random_domain
from space_id_common.exit_codes import ExitCode
from space_id_ros import contract
from space_id_ros.node_tools import ShutdownError, publish_reliably, try_publish
from space_id_ros.qos import profile

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STEPS = 1000  # of the bag: 5 s at 200 Hz, four measurement topics, 4000 messages
STOP_WITHIN = 2.0  # wall s from the signal to the exit (the bound)
# the line each node logs at the end of its construction: it is in its loop from then on
READY = {'estimator': 'estimator ready', 'bag_recorder': 'recording',
         'contact_controller': 'ready', 'sim': 'waiting for the graph',
         'bag_player': 'waiting for readers'}


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    """The measurements of a 5 s closed-loop run as a bag."""
    tmp = tmp_path_factory.mktemp('shutdown')
    path = tmp / 'bag'
    assert write_measurement_bag(path, short_scenario(tmp, 5.0)) == STEPS
    return path


def _read_measurements(side: SideNode, topics: dict = MEASUREMENT_TYPES) -> list[int]:
    """Live readers of `topics` (the player waits for a reader of each measurement topic)
    on the side node; the joint_states they took, in a one-item list."""
    got = [0]

    def take(_data: bytes) -> None:
        with side.lock:
            got[0] += 1

    for topic, kind in topics.items():
        side.node.create_subscription(kind, topic,
                                      take if topic == contract.JOINT_STATES else _ignore,
                                      profile(contract.MEASUREMENT_QOS), raw=True)
    return got


def _ignore(_data: bytes) -> None:
    """Take a message and drop it."""


def _log(graph: Graph, name: str) -> str:
    return (graph.log_dir / f'{name}.log').read_text(errors='replace')


def _wait_ready(graph: Graph, name: str, timeout: float = 60.0) -> None:
    """Until the node has logged its READY line (its signal handlers are in place)."""
    deadline = time.monotonic() + timeout
    while READY[name] not in _log(graph, name):
        graph.check()
        assert time.monotonic() < deadline, f'{name} not ready in {timeout} s: ' \
                                            f'{graph.tail(name)}'
        time.sleep(0.05)


def _stop(graph: Graph, name: str, signum: int = signal.SIGINT,
          within: float = STOP_WITHIN) -> int | None:
    """Send `signum` to the node; its exit status if it ended within `within` s."""
    graph.procs[name][0].send_signal(signum)
    return graph.wait(name, within)


def test_ctrl_c_on_the_player_mid_bag_exits_130_at_once(tmp_path, bag):
    side = SideNode('shutdown_reader', random_domain())
    got = _read_measurements(side)
    try:
        with Graph(private_environment(side.domain), tmp_path / 'logs') as graph:
            graph.start('bag_player', {'bag': str(bag), 'rate': 1.0, 'start_delay': 0.2})
            # 0.5 s into the 5 s of the bag
            assert side.wait_for(lambda: got[0] >= 100, 60), graph.tail('bag_player')
            code = _stop(graph, 'bag_player')
            assert code == ExitCode.INTERRUPTED, (code, graph.tail('bag_player', 10))
            log = _log(graph, 'bag_player')
    finally:
        side.close()
    assert got[0] < STEPS  # it stopped mid-bag, not at its end
    assert 'played' not in log and 'Traceback' not in log and 'Exception' not in log, log


def test_ctrl_c_gets_through_while_the_player_waits_for_a_silent_reader(tmp_path, bag):
    """A recorder stopped (SIGSTOP) while the player plays acknowledges nothing more: at
    the end of its 3 s of the bag the player waits for it, and Ctrl-C still ends the wait
    at once; the recorder, let go, still closes its bag on Ctrl-C with 130."""
    side = SideNode('shutdown_reader', random_domain())
    got = _read_measurements(side)
    output = tmp_path / 'recorded'
    try:
        with Graph(private_environment(side.domain), tmp_path / 'logs') as graph:
            graph.start('bag_recorder', {'output': str(output)})
            # the side node and the recorder: it plays to both
            graph.start('bag_player', {'bag': str(bag), 'rate': 1.0, 'end': 3.0,
                                       'start_delay': 0.2, 'wait_for_subscribers': 2})
            recorder = graph.procs['bag_recorder'][0]
            try:
                assert side.wait_for(lambda: got[0] >= 1, 60), graph.tail('bag_player')
                recorder.send_signal(signal.SIGSTOP)
                # all of the 3 s reached the live reader: the player is past its last message
                assert side.wait_for(lambda: got[0] >= 3 * STEPS // 5, 30), got
                time.sleep(1.0)
                assert graph.alive('bag_player'), graph.tail('bag_player')  # still waiting
                code = _stop(graph, 'bag_player')
                assert code == ExitCode.INTERRUPTED, (code, graph.tail('bag_player', 10))
            finally:
                recorder.send_signal(signal.SIGCONT)
            assert graph.interrupt('bag_recorder') == ExitCode.INTERRUPTED, \
                graph.tail('bag_recorder')
            log = _log(graph, 'bag_player')
    finally:
        side.close()
    assert 'played' not in log and 'Traceback' not in log, log
    assert (output / 'metadata.yaml').is_file()  # the bag was closed


IDLE = ['estimator', 'bag_recorder', 'contact_controller', 'sim', 'bag_player']


@pytest.mark.parametrize(('name', 'signum', 'status'),
                         [(name, signal.SIGINT, ExitCode.INTERRUPTED) for name in IDLE]
                         + [(name, signal.SIGTERM, ExitCode.OK)
                            for name in ('estimator', 'bag_recorder')])
def test_a_signal_ends_an_idle_node_cleanly(tmp_path, bag, name, signum, status):
    """Each node idle (the estimator active with no input, the sim and the player waiting
    for readers, ...): SIGINT is 130, SIGTERM 0, and close() ran (the estimator writes its
    snapshot, the recorder closes its bag, in a folder made at start-up)."""
    state = tmp_path / 'estimator.state'
    output = tmp_path / 'new' / 'recorded'
    params = {'estimator': {'state_file': str(state), 'autostart': True, **ROBOT_PARAMS},
              'bag_recorder': {'output': str(output)},
              'bag_player': {'bag': str(bag)}}.get(name, {})
    with Graph(private_environment(random_domain()), tmp_path / 'logs') as graph:
        graph.start(name, params)
        _wait_ready(graph, name)
        code = _stop(graph, name, signum, within=10.0)
        log = _log(graph, name)
    assert code == status, (code, log[-2000:])
    assert 'Traceback' not in log, log
    if name == 'estimator':
        assert state.is_file() and 'snapshot written' in log, log
    if name == 'bag_recorder':
        assert (output / 'metadata.yaml').is_file() and 'bag closed' in log, log


@pytest.mark.parametrize('where', ['under_a_file', 'deeper_under_a_file', 'existing'])
def test_an_unwritable_recorder_output_is_refused_at_start_up(tmp_path, where):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder\n')
    output = {'under_a_file': blocker / 'bag', 'deeper_under_a_file': blocker / 'x' / 'bag',
              'existing': blocker}[where]
    result = subprocess.run(node_command('bag_recorder', {'output': str(output)}),
                            env=private_environment(random_domain()), capture_output=True,
                            text=True, timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == ExitCode.BAD_INPUT, result.stderr
    assert len(lines) == 1, result.stderr
    assert 'parameter output' in lines[0] and str(output) in lines[0], lines
    assert blocker.read_text() == 'not a folder\n'


def test_the_player_names_the_topics_without_enough_readers(tmp_path, bag):
    """One reader of joint_states, two asked for: all four measurement topics lack one."""
    side = SideNode('shutdown_reader', random_domain())
    _read_measurements(side, {contract.JOINT_STATES: JointState})
    try:
        with Graph(private_environment(side.domain), tmp_path / 'logs') as graph:
            graph.start('bag_player', {'bag': str(bag), 'wait_for_subscribers': 2,
                                       'start_timeout': 2.0})
            code = graph.wait('bag_player', 60)
            log = _log(graph, 'bag_player')
    finally:
        side.close()
    assert code == ExitCode.NO_PEER, log
    line = next(line for line in log.splitlines() if 'no reader found' in line)
    assert re.search(r'/joint_states \([01] of 2\)', line), line
    for topic in (contract.BASE_ODOM, contract.BASE_WRENCH, contract.TARGET_ODOM):
        assert f'/{topic} (0 of 2)' in line, line


@pytest.mark.parametrize('end', ['context_shut_down', 'publisher_destroyed'])
def test_publish_reliably_stops_retrying_once_its_node_is_gone(end):
    """After Ctrl-C rclpy refuses with `publisher's context is invalid`, which no retry
    mends: publish_reliably gives up at once (no exception, no wait), try_publish says
    why."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=random_domain())
    node = rclpy.create_node('shutdown_publisher', context=context)
    pub = node.create_publisher(Clock, contract.CLOCK, profile(contract.CLOCK_QOS))
    try:
        assert publish_reliably(pub, Clock(), timeout=5.0) == 0  # a live one publishes
        if end == 'context_shut_down':
            rclpy.shutdown(context=context)
        else:
            node.destroy_publisher(pub)
        start = time.monotonic()
        assert publish_reliably(pub, Clock(), timeout=5.0) == 0
        assert time.monotonic() - start < 1.0
        with pytest.raises(ShutdownError, match=contract.CLOCK):
            try_publish(pub, Clock())
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
