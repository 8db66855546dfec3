"""What every space_id node shares at the ROS edge: declared parameters, clean start-up
errors, signal handling and the main loop (the shape of ros2/demos demo_nodes_py)."""

import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from space_id_common.exit_codes import ExitCode
from space_id_common.paths import scenario_path
from space_id_common.scenario import Scenario, ScenarioError, load_scenario

STEADY = Clock(clock_type=ClockType.STEADY_TIME)


class StartupError(Exception):
    """Bad parameters or input at start-up: one line in the log and exit status 2."""


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    # the node reads it each time it is used, so `ros2 param set` applies at once; every
    # other parameter is read-only (set at start-up only): nothing is silently ignored
    dynamic: bool = False


def declare(node: Node, params: tuple[Param, ...]) -> dict[str, Any]:
    """Declare every parameter with a descriptor (type, range, meaning, read-only unless
    dynamic); return the values (the defaults unless --params-file or -p override them),
    checked against the choices. A dynamic parameter set at runtime updates the returned
    mapping, which is where the node reads it."""
    values = {}
    dynamic = {p.name: p for p in params if p.dynamic}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description, read_only=not p.dynamic)
        if p.choices:
            descriptor.additional_constraints = f'one of {", ".join(map(str, p.choices))}'
        if p.low is not None and isinstance(p.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(p.low), to_value=float(p.high if p.high is not None
                                                        else 1e300), step=0.0)]
        if p.low is not None and isinstance(p.default, int) and not isinstance(p.default,
                                                                               bool):
            descriptor.integer_range = [IntegerRange(
                from_value=int(p.low), to_value=int(p.high if p.high is not None
                                                    else 2**31 - 1), step=0)]
        try:
            value = node.declare_parameter(p.name, p.default, descriptor).value
        except Exception as exc:  # rclpy raises several types for a bad override
            raise StartupError(f'parameter {p.name}: {exc}') from None
        if p.choices and value not in p.choices:
            raise StartupError(f'parameter {p.name}: {value!r} is not one of {p.choices}')
        values[p.name] = value

    def on_set(changes) -> SetParametersResult:
        for change in changes:  # read-only ones never get here: rclpy refuses them first
            p = dynamic.get(change.name)
            if p is not None and p.choices and change.value not in p.choices:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name}: not one of {p.choices}')
        for change in changes:
            if change.name in dynamic:
                values[change.name] = change.value
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


AUTOSTART = Param('autostart', True, 'configure and activate at start-up; false: wait for '
                  'the lifecycle transitions (the demo and the launch file drive them)')


class ManagedNode(LifecycleNode):
    """A lifecycle node: `configure` builds the node's work (`_configure`, which raises
    StartupError on bad parameters), `activate` lets it act on its inputs, `deactivate`
    stops that (inputs are then counted and dropped). With the `autostart` parameter it
    goes to active by itself, and a bad parameter ends it with exit status 2 as any node."""

    def __init__(self, name: str, params: tuple[Param, ...]) -> None:
        super().__init__(name)
        self.params = declare(self, (*params, AUTOSTART))
        self.active = False
        self.inactive_inputs = 0
        self.startup_error: str | None = None
        if self.params['autostart']:
            self.trigger_configure()
            if self.startup_error:
                raise StartupError(self.startup_error)
            self.trigger_activate()

    def _configure(self) -> None:
        raise NotImplementedError

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        try:
            self._configure()
        except StartupError as exc:
            self.startup_error = str(exc)
            if not self.params['autostart']:  # with autostart, run() reports it in one line
                self.get_logger().error(str(exc))
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        self.active = True
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        return TransitionCallbackReturn.SUCCESS

    def take(self) -> bool:
        """Whether an input is to be acted on (active); counts the ones dropped."""
        if not self.active:
            self.inactive_inputs += 1
        return self.active


def scenario_from_parameter(value: str) -> Scenario:
    """The scenario named by a node's `scenario` parameter; StartupError names the file."""
    path = scenario_path(value)
    try:
        return load_scenario(path)
    except ScenarioError as exc:
        raise StartupError(str(exc)) from None


def use_dds_profile(env: dict | None = None) -> None:
    """Point Fast DDS at config/fastdds.xml (10 ms heartbeats for reliable writers) unless
    the caller chose a profile; must run before rclpy.init."""
    from space_id_common.paths import config_dir

    env = os.environ if env is None else env
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_dir() / 'fastdds.xml'))


def _executor(node: Node):
    """rclpy's C++ events executor (a fraction of the per-callback cost of the Python
    one; docs/graph.md), unless SPACE_ID_EXECUTOR=single asks for the classic one or the
    node needs fair turns (`node.fair_turns`): the events executor runs an overdue timer
    again before the messages that came in during its callback (measured: a 5 ms timer
    whose callback takes 6 ms let 80 of 600 messages through in 3 s, the classic executor
    all of them), which starves the commands of a realtime sim whose step overruns."""
    if (os.environ.get('SPACE_ID_EXECUTOR', 'events') == 'events'
            and not getattr(node, 'fair_turns', False)):
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor()


# wall s a node that ends by itself waits, in all, for its readers to acknowledge its last
# messages (a recorder a few seconds behind the sim still gets the end of the run)
ACK_WAIT = 10.0
QUIET = 0.2  # wall s without a new message that ends a drain
DRAIN_LIMIT = 3.0  # wall s a drain may take at most


def run(factory: Callable[[], Node], args: list[str] | None = None,
        until: Callable[[Node], bool] | None = None, drain: bool = False) -> int:
    """Create the node, spin it until shutdown (Ctrl-C, SIGTERM, or `until(node)`), clean up;
    returns the exit status (exit_codes.py): OK, BAD_INPUT for a start-up error, or the
    node's `exit_code`.

    A node that ends by itself first waits (up to ACK_WAIT) until its reliable readers have
    acknowledged what it published, so its final diagnostics are not lost with the process.
    With `drain` (the recorder), SIGINT and SIGTERM only request a stop: the node keeps
    taking what has already arrived until its `received` count is quiet for QUIET s.
    """
    use_dds_profile()
    stop: list[int] = []
    try:
        if drain:
            rclpy.init(args=args if args is not None else sys.argv,
                       signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=args if args is not None else sys.argv)
    except Exception as exc:  # rcl refuses malformed --ros-args with its own error types
        print(f'[space_id] error: command line: {str(exc).splitlines()[0]}', file=sys.stderr)
        return ExitCode.BAD_INPUT
    if drain:
        signal.signal(signal.SIGINT, lambda signum, _: stop.append(signum))
        signal.signal(signal.SIGTERM, lambda signum, _: stop.append(signum))
    else:
        signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    code = ExitCode.OK
    try:
        node = factory()
        executor = _executor(node)
        executor.add_node(node)
        while rclpy.ok() and not stop and not (until is not None and until(node)):
            executor.spin_once(timeout_sec=0.05)
        code = getattr(node, 'exit_code', ExitCode.OK)
        if stop:
            _drain(executor, node)
        elif rclpy.ok():
            _wait_for_acks(node)
    except StartupError as exc:
        name = node.get_name() if node is not None else 'space_id'
        print(f'[{name}] error: {exc}', file=sys.stderr)
        code = ExitCode.BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = getattr(node, 'exit_code', ExitCode.OK) if node is not None else ExitCode.OK
    finally:
        if node is not None:
            closer = getattr(node, 'close', None)
            if closer is not None:
                closer()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _drain(executor, node: Node) -> None:
    """Take what the middleware already holds for `node` (messages sent before the stop)."""
    deadline = time.monotonic() + DRAIN_LIMIT
    last, quiet_since = node.received, time.monotonic()
    while (now := time.monotonic()) < deadline and now - quiet_since < QUIET:
        executor.spin_once(timeout_sec=0.02)
        if node.received != last:
            last, quiet_since = node.received, time.monotonic()


def _wait_for_acks(node: Node) -> None:
    deadline = time.monotonic() + ACK_WAIT
    for publisher in node.publishers:
        left = deadline - time.monotonic()
        if left <= 0 or not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            node.get_logger().warn('some readers did not acknowledge the last messages')
            return


def publish_latest(publisher, msg, timeout: float = 1.0) -> bool:
    """Publish on a reliable writer that keeps only its latest sample (transient local,
    depth 1: the latest for late joiners) and wait until every reader has it: the next
    sample would otherwise replace it in the writer before a reader that fell behind got
    it (a recorder under load lost estimates so). False if one did not within `timeout`."""
    publisher.publish(msg)
    return publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9)))


def publish_reliably(publisher, msg, timeout: float = 30.0) -> int:
    """Publish on a reliable keep-all writer whose readers may be behind: when the writer's
    history is full the middleware refuses the sample; wait and try again (back-pressure
    slows the source down instead of losing samples). Returns the number of retries."""
    from rclpy._rclpy_pybind11 import RCLError

    deadline = None
    retries = 0
    while True:
        try:
            publisher.publish(msg)
            return retries
        except RCLError:
            now = time.monotonic()
            deadline = deadline or now + timeout
            if now > deadline:
                raise
            retries += 1
            time.sleep(0.001)
