"""The multi-process node graph: start, watch and stop sim, controller, estimator and
recorder as separate processes on a private ROS domain (what `space-id demo` runs and the
launch file describes for a full ROS 2 install)."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from space_id_bringup.run_config import REALTIME_PRIORITY
from space_id_common.exit_codes import ExitCode
from space_id_common.paths import config_dir
from space_id_common.threads import one_blas_thread
from space_id_ros.node_tools import use_dds_profile
from space_id_ros.shared_memory import clear_broken_ports

NODES = {  # process name -> module with main()
    'sim': 'space_id_sim.node',
    'contact_controller': 'space_id_control.node',
    'estimator': 'space_id_estimator.node',
    'bag_recorder': 'space_id_bringup.recorder_node',
    'bag_player': 'space_id_bringup.player_node',
}


__all__ = ['REALTIME_PRIORITY', 'Graph', 'GraphError', 'activate', 'graph_domain',
           'node_command', 'private_environment', 'random_domain', 'solve_estimate',
           'wait_for_estimator']


class GraphError(Exception):
    """A process of the graph failed, or the graph stalled; the message names it, `code` is
    the exit status it stands for (exit_codes.py), `answer` the estimator's last answer."""

    def __init__(self, message: str, code: int = ExitCode.FAILED,
                 answer: dict | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.answer = answer


# a node's own exit status that the graph's passes on (its failure is the run's)
PASSED_ON = (ExitCode.BAD_INPUT, ExitCode.WORKSPACE, ExitCode.DIVERGED, ExitCode.NO_PEER)
# wall s the estimator may take no new measurement before the graph counts as stalled: long,
# since only a dead or hung estimator stops taking them (a busy one is slow, not stopped)
STALL_WAIT = 120.0
QUIET_WAIT = 3.0  # realtime: wall s without a new measurement that end the wait


DOMAINS = (1, 101)  # ids Fast DDS maps to free ports
DOMAINS_VARIABLE = 'SPACE_ID_DOMAINS'


def domain_range() -> tuple[int, int]:
    """The ids random domains come from: $SPACE_ID_DOMAINS as `LO-HI` within 1-101, else all
    of 1-101. Concurrent users of one host (two test workers) give each other disjoint
    ranges, so their private graphs never meet by chance."""
    value = os.environ.get(DOMAINS_VARIABLE, '').strip()
    if not value:
        return DOMAINS
    lo, sep, hi = value.partition('-')
    if not (sep and lo.strip().isdigit() and hi.strip().isdigit()
            and DOMAINS[0] <= int(lo) <= int(hi) <= DOMAINS[1]):
        raise ValueError(f'{DOMAINS_VARIABLE}={value!r}: expected LO-HI with '
                         f'{DOMAINS[0]} <= LO <= HI <= {DOMAINS[1]}')
    return int(lo), int(hi)


def random_domain() -> int:
    """A ROS domain id for a private graph, drawn from `domain_range()`, its broken
    shared-memory ports cleared (shared_memory.py) before anyone joins it."""
    domain = random.SystemRandom().randint(*domain_range())
    clear_broken_ports(domain)
    return domain


def graph_domain(domain: int | None = None) -> int:
    """The domain a graph runs in: the one given, else $ROS_DOMAIN_ID, else a random one."""
    if domain is not None:
        return domain
    value = os.environ.get('ROS_DOMAIN_ID', '').strip()
    return int(value) if value.isdigit() else random_domain()


def private_environment(domain: int | None = None) -> dict[str, str]:
    """The environment for a private graph: its own domain (its broken shared-memory ports
    cleared), discovery on this host only."""
    if domain is None:
        domain = random_domain()
    else:
        clear_broken_ports(domain)
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('PYTHONUNBUFFERED', '1')
    one_blas_thread(env)  # (graph.md, realtime mode)
    use_dds_profile(env)
    return env


def node_command(name: str, params: dict | None = None, namespace: str = '',
                 params_file: Path | None = None,
                 remaps: dict[str, str] | None = None,
                 text_file: Path | None = None) -> list[str]:
    """`python -m <module> --ros-args ...`: the same as `ros2 run space_id <name>_node`
    (`params_file` in place of config/nodes.yaml, `remaps` FROM -> TO as `-r`). A text of
    several lines (a robot_description) is no `-p` value: those go to `text_file`, a
    parameters file of their own, written here."""
    cmd = [sys.executable, '-m', NODES[name], '--ros-args',
           '--params-file', str(params_file or config_dir() / 'nodes.yaml')]
    params = dict(params or {})
    texts = {k: params.pop(k) for k in list(params)
             if isinstance(params[k], str) and '\n' in params[k]}
    if texts:
        if text_file is None:
            raise ValueError(f'{sorted(texts)}: texts of several lines need a text_file')
        text_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': texts}}))
        cmd += ['--params-file', str(text_file)]
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif value == '':
            value = "''"  # (rcl refuses `-p key:=`: YAML's empty string)
        cmd += ['-p', f'{key}:={value}']
    for source, target in (remaps or {}).items():
        cmd += ['-r', f'{source}:={target}']
    if namespace:
        cmd += ['-r', f'__ns:={namespace}']
    return cmd


@dataclass
class Graph:
    """Child processes with their logs; stops all of them however the caller leaves."""

    env: dict
    log_dir: Path
    procs: dict = field(default_factory=dict)
    expected_exit: set = field(default_factory=set)

    def start(self, name: str, params: dict | None = None, namespace: str = '',
              params_file: Path | None = None, remaps: dict[str, str] | None = None) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f'{name}.log', 'wb')  # noqa: SIM115 - closed in stop()
        command = node_command(name, params, namespace, params_file, remaps,
                               self.log_dir / f'{name}.params.yaml')
        proc = subprocess.Popen(command,
                                env=self.env,
                                stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs[name] = (proc, log)
        # for an operator (or a test) who needs to signal one node of the graph
        pids = {n: p.pid for n, (p, _) in self.procs.items()}
        (self.log_dir / 'pids.json').write_text(json.dumps(pids) + '\n')

    def check(self) -> None:
        """GraphError naming the first process that ended unexpectedly."""
        for name, (proc, _) in self.procs.items():
            code = proc.poll()
            if code is not None and not (name in self.expected_exit and code == 0):
                raise GraphError(f'{name} exited with status {code} (log: '
                                 f'{self.log_dir / (name + ".log")}): {self.tail(name)}',
                                 code if code in PASSED_ON else ExitCode.FAILED)

    def tail(self, name: str, lines: int = 3) -> str:
        try:
            text = (self.log_dir / f'{name}.log').read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return ' | '.join(text[-lines:])

    def alive(self, name: str) -> bool:
        return name in self.procs and self.procs[name][0].poll() is None

    def wait(self, name: str, timeout: float) -> int | None:
        proc = self.procs[name][0]
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def interrupt(self, name: str, timeout: float = 30.0) -> int | None:
        """SIGINT (a clean shutdown: the recorder closes its bag), SIGKILL if it hangs (a
        recorder writing out what it holds can take several seconds on a busy machine)."""
        if name not in self.procs:
            return None
        proc = self.procs[name][0]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def stop(self) -> None:
        for name in list(self.procs):
            self.interrupt(name)
        for _, log in self.procs.values():
            log.close()

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _complete(node, future, timeout: float, spun: bool) -> None:
    """Wait for `future`: spinning `node` here, or, `spun`, letting the executor that
    already spins it on a thread of its own (a side node's) answer."""
    import rclpy

    if not spun:
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        return
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)


def solve_estimate(node, client, timeout: float = 5.0) -> dict | None:
    """Call the estimator's ~/solve from `node` and return its JSON answer."""
    from std_srvs.srv import Trigger

    if not client.wait_for_service(timeout_sec=timeout):
        return None
    future = client.call_async(Trigger.Request())
    _complete(node, future, timeout, spun=False)
    if not future.done() or future.result() is None:
        return None
    return json.loads(future.result().message)


# the managed nodes of the graph (lifecycle): started with autostart false, then driven
MANAGED = ('contact_controller', 'estimator')


def activate(node, graph: Graph, names: tuple[str, ...] = MANAGED,
             timeout: float = 60.0, spun: bool = False) -> None:
    """Drive each managed node of the graph through configure and activate (its
    ~/change_state service) from `node` (`spun`: an executor of its own spins it on another
    thread); GraphError naming the node and the transition that failed."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    for name in names:
        client = node.create_client(ChangeState, f'{name}/change_state')
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                graph.check()
                raise GraphError(f'{name}: no lifecycle service within {timeout} s (its '
                                 f'log: {graph.tail(name) or "empty, it never came up"})')
            for label, transition in (('configure', Transition.TRANSITION_CONFIGURE),
                                      ('activate', Transition.TRANSITION_ACTIVATE)):
                future = client.call_async(ChangeState.Request(
                    transition=Transition(id=transition)))
                _complete(node, future, timeout, spun)
                if not future.done() or future.result() is None or \
                        not future.result().success:
                    graph.check()
                    raise GraphError(f'{name}: {label} failed: {graph.tail(name)}')
        finally:
            node.destroy_client(client)


def wait_for_estimator(node, client, graph: Graph, published: dict[str, int] | None,
                       every: bool, stall: float = STALL_WAIT,
                       quiet: float = QUIET_WAIT) -> dict:
    """Ask the estimator (its ~/solve) until it has received what the sim published, by
    topic (`every`: lockstep, where nothing is lost), or (realtime) until that or until it
    has taken nothing new for `quiet` s; its last answer. Only a wait without progress ends
    in failure: GraphError with ExitCode.TIMING after `stall` s without a new measurement."""
    answer, last, since = None, None, time.monotonic()
    while True:
        graph.check()
        got = solve_estimate(node, client)
        now = time.monotonic()
        if got is not None:
            answer = got
            received = got.get('received', {})
            if published is not None and all(received.get(t, 0) >= n
                                             for t, n in published.items()):
                return answer
            if received != last:
                last, since = received, now
            elif not every and now - since > quiet:
                return answer
        if now - since > stall:
            raise GraphError(f'the estimator took no measurement for {stall:.0f} s (received '
                             f'{last or "nothing"} of {published})', ExitCode.TIMING, answer)
        time.sleep(0.2)
