"""bag_player: publishes a recorded bag's topics (and its /clock) so that live nodes, an
estimator above all, consume it as they would the simulator.

Messages go out as recorded (serialized bytes, no re-encoding) in log-time order, paced at
`rate` times simulated time (0: as fast as the readers take them; measurements are
reliable keep-all, so nothing is lost either way): a topic of the graph on its relative
name (the recorded namespace left out), so the player's own namespace applies, every other
one under the name it was recorded with. /diagnostics, the commands, controller/ending and
target/identification (what would steer a live graph) are left out unless `topics` names
them, and so are the recorded estimates unless `keep_estimates` (a live estimator
publishes its own).

The first message of a latched topic (the robot description) goes out at start-up, before
the player waits for the readers of the measurements.

No callback ever blocks: readers that are behind (a full history, or acknowledgements still
due at rate 0 and at the end of the bag) are waited for over the next timer turns, so
Ctrl-C ends the player at once (exit status 130) wherever it is in the bag.
"""

import time
from pathlib import Path

from rclpy.duration import Duration
from rclpy.node import Node

from space_id_bringup.bags.reader import BagReader, BagReadError
from space_id_common.exit_codes import ExitCode
from space_id_ros import contract
from space_id_ros.node_tools import (
    STEADY,
    Param,
    ShutdownError,
    StartupError,
    declare,
    run,
    stopping,
    try_publish,
)
from space_id_ros.qos import profile

PARAMS = (
    Param('bag', '', 'bag folder to play'),
    Param('rate', 1.0, 'times simulated time; 0: as fast as possible', low=0.0),
    Param('topics', [''], 'topics to publish (as recorded); empty: all but diagnostics, '
          'commands, controller/ending, target/identification and the estimates'),
    Param('keep_estimates', False, "also publish the recorded estimator's outputs "
          '(target/inertia, its covariance and markers): for a graph with no live estimator'),
    Param('wait_for_subscribers', 1, 'readers of every measurement topic to wait for',
          low=0),
    Param('start_delay', 0.5, 'wall seconds after discovery before the first message',
          low=0.0),
    Param('start_timeout', 60.0, 'wall seconds to wait for readers; 0: forever', low=0.0),
    Param('start', 0.0, 'log time (s) of the first message played', low=0.0),
    Param('end', 0.0, 'log time (s) after which nothing is played; 0: the end'),
)

FLOW_BATCH = 400  # messages between waits for acknowledgement at rate 0
# wall s readers may stay behind (not acknowledging, or the history full) before a warning,
# repeated as long as they do; the player waits for them however long it takes
ACK_WARN = 10.0
NOW = Duration(nanoseconds=0)  # wait_for_all_acked: answer at once

# what would steer a live graph: the commands, the controller's ending and the estimator's
# progress the controller releases on
SKIPPED = (contract.DIAGNOSTICS, contract.JOINT_COMMAND, contract.WRENCH_COMMAND,
           contract.CONTROLLER_ENDING, contract.IDENTIFICATION)
# the recorded estimator's outputs: beside a live estimator they would be a second publisher
ESTIMATES = (contract.INERTIA, contract.INERTIA_COVARIANCE, contract.ESTIMATE_MARKERS)


def _skipped(name: str, keep_estimates: bool) -> bool:
    skipped = SKIPPED if keep_estimates else SKIPPED + ESTIMATES
    return any(contract.is_topic(name, s) for s in skipped)


def _recorded_namespace(topics) -> str:
    """The namespace the bag's graph was recorded under ('' at the root, or with none)."""
    found = {contract.namespace_of(t, contract.JOINT_STATES) for t in topics
             if contract.is_topic(t, contract.JOINT_STATES)}
    return found.pop() if len(found) == 1 else ''


def _played_name(name: str, topic, recorded: str) -> str:
    """The name a recorded topic is played on: a topic of the graph recorded under the
    bag's namespace goes out on its relative name, so the player's own namespace applies
    (a bag recorded at the root replays into `/servicer` with `-r __ns:=/servicer`);
    absolute names (/clock, /tf, /diagnostics) and other topics as recorded."""
    if topic is None or topic.name.startswith('/'):
        return name
    return topic.name if contract.namespace_of(name, topic.name) == recorded else name


class PlayerNode(Node):
    """Replays one bag, then leaves."""

    NODE_NAME = 'bag_player'

    def __init__(self, **kwargs) -> None:
        """`kwargs`: rclpy Node's (node_name, namespace, parameter_overrides, context, ...),
        so the node composes into a process of the user's."""
        super().__init__(kwargs.pop('node_name', self.NODE_NAME), **kwargs)
        self.params = declare(self, PARAMS)
        if not self.params['bag']:
            raise StartupError('parameter bag: no bag given')
        self.exit_code = ExitCode.OK
        self.finished = False
        self.published = 0
        try:
            self.reader = BagReader(Path(self.params['bag']))
        except BagReadError as exc:
            raise StartupError(f"bag {self.params['bag']}: {exc}") from None
        if self.reader.note:
            self.get_logger().warn(f"bag {self.params['bag']}: {self.reader.note}")
        wanted = [t for t in self.params['topics'] if t]
        played = [name for name in self.reader.topics
                  if (name in wanted if wanted else
                      not _skipped(name, self.params['keep_estimates']))]
        self.pubs = {}
        recorded = _recorded_namespace(self.reader.topics)
        for name in played:
            topic = contract.graph_topic(name)
            qos = topic.qos if topic is not None else contract.MEASUREMENT_QOS
            try:
                kind = contract.message_class(self.reader.topics[name])
            except ImportError:  # e.g. /tf where tf2_msgs is not installed
                self.get_logger().warn(f'{name} not played: no Python type for '
                                       f'{self.reader.topics[name]} here')
                continue
            self.pubs[name] = self.create_publisher(kind, _played_name(name, topic, recorded),
                                                    profile(qos))
        start_ns = int(self.params['start'] * 1e9)
        stop_ns = int(self.params['end'] * 1e9) if self.params['end'] > 0 else None
        self._early = self._publish_latched(start_ns, stop_ns)
        self._messages = self.reader.messages(set(self.pubs), start_ns, stop_ns)
        self._created = time.monotonic()
        self._discovered = None
        self._start_wall = None
        self._start_log = None
        self._next = None  # a message read but not yet due (or refused: readers behind)
        self._played_all = False
        self._unacked = []  # publishers whose readers have not acknowledged all sent
        self._waiting_since = 0.0
        self._refused_since: float | None = None
        self.timer = self.create_timer(0.002, self._on_timer, clock=STEADY)
        self.get_logger().info(f"playing {len(self.pubs)} topics of {self.params['bag']}: "
                               'waiting for readers')

    def _publish_latched(self, start_ns: int, stop_ns: int | None) -> set[tuple[str, int]]:
        """Each latched topic's message as of `start_ns` (the latest before it, else its
        first after: the robot description, the truth) goes out at once, as its publisher
        (robot_state_publisher) sends it at start-up: a node that subscribes to its
        measurements only once it has the robot gets it before the player waits for that
        node. Returns (topic, log time) of each, not played again."""
        early = set()
        for name, pub in self.pubs.items():
            topic = contract.graph_topic(name)
            if topic is None or topic.qos != contract.LATCHED_QOS:
                continue
            first = None
            messages = self.reader.messages({name}, None, stop_ns)
            for message in messages:
                if first is not None and message.log_ns > start_ns:
                    break
                first = message
            messages.close()
            if first is not None and try_publish(pub, first.data):
                early.add((name, first.log_ns))
                self.published += 1
        return early

    def _missing_readers(self) -> list[str]:
        """The measurement topics with fewer readers matched than `wait_for_subscribers`,
        each with its count (a reliable writer only keeps what it sends for readers it has
        matched, so playing starts once this is empty); a topic the bag holds no message of
        is none (the navigation a run did not have: target/odom or target/pose)."""
        wanted = self.params['wait_for_subscribers']
        missing = []
        for topic, pub in self.pubs.items():
            if self.reader.counts.get(topic, 0) and \
                    any(contract.is_topic(topic, t) for t in contract.MEASUREMENT_TOPICS):
                count = pub.get_subscription_count()
                if count < wanted:
                    missing.append(f'{pub.topic_name} ({count} of {wanted})')
        return missing

    def _on_timer(self) -> None:
        """One turn of playing: never blocks (readers behind, or a stop, end the turn), so
        the executor stays free and Ctrl-C gets through at once."""
        now = time.monotonic()
        if self._start_wall is None:
            missing = self._missing_readers()
            if missing:
                timeout = self.params['start_timeout']
                if timeout and now - self._created > timeout:
                    self.get_logger().error(f'no reader found within {timeout:g} s: '
                                            f'{", ".join(missing)}')
                    self.exit_code, self.finished = ExitCode.NO_PEER, True
                return
            self._discovered = self._discovered or now
            if now - self._discovered < self.params['start_delay']:
                return
            self._start_wall = now
        if self._unacked and not self._acknowledged(now):
            return  # readers behind: asked again at the next turn
        if self._played_all:
            self.get_logger().info(f'played {self.published} messages')
            self.finished = True
            return
        self._play()

    def _play(self) -> None:
        """Publish what is due, for at most 50 ms; at the end of the bag, and at rate 0
        every FLOW_BATCH messages, wait (over the next turns) for every reader's
        acknowledgement: all readers together, since each topic is its own reader and one
        far behind the others makes a synchroniser wait."""
        rate = self.params['rate']
        budget = time.monotonic() + 0.05
        while time.monotonic() < budget and not stopping(self):
            if self._next is None:
                self._next = next(self._messages, None)
                if self._next is None:
                    self._played_all = True
                    self._await_acks()
                    return
            message = self._next
            if (message.topic, message.log_ns) in self._early:
                self._next = None  # published at start-up
                continue
            if self._start_log is None:
                self._start_log = message.log_ns
            if rate > 0 and self._start_wall + (message.log_ns - self._start_log) / 1e9 / rate \
                    > time.monotonic():
                return  # not due yet
            try:
                sent = try_publish(self.pubs[message.topic], message.data)
            except ShutdownError:
                return  # the node is stopping: run() ends it
            if not sent:
                self._refused(message.topic)
                return  # the history is full: the same message at the next turn
            self._refused_since = None
            self.published += 1
            self._next = None
            if rate == 0 and self.published % FLOW_BATCH == 0:
                self._await_acks()
                return

    def _await_acks(self) -> None:
        """Start waiting (without blocking) for every reader to acknowledge all sent."""
        self._unacked = list(self.pubs.values())
        self._waiting_since = time.monotonic()

    def _acknowledged(self, now: float) -> bool:
        """Whether every reliable reader has acknowledged everything sent so far, asked
        without waiting; warns, throttled, naming the topics whose readers stay silent."""
        self._unacked = [pub for pub in self._unacked if not pub.wait_for_all_acked(NOW)]
        if not self._unacked:
            return True
        if now - self._waiting_since > ACK_WARN:
            topics = ', '.join(pub.topic_name for pub in self._unacked)
            self.get_logger().warn(f'readers of {topics} have not acknowledged what was '
                                   f'sent for {now - self._waiting_since:.0f} s',
                                   throttle_duration_sec=ACK_WARN)
        return False

    def _refused(self, topic: str) -> None:
        """Note back-pressure on `topic`; warns, throttled, if it lasts (a reader that
        takes nothing keeps the player waiting, never losing a message)."""
        now = time.monotonic()
        self._refused_since = self._refused_since or now
        if now - self._refused_since > ACK_WARN:
            self.get_logger().warn(f'readers of {topic} have taken nothing for '
                                   f'{now - self._refused_since:.0f} s (the history is full)',
                                   throttle_duration_sec=ACK_WARN)

    def close(self) -> None:
        self.reader.close()


def main(args: list[str] | None = None) -> int:
    return run(PlayerNode, args, until=lambda node: node.finished)


if __name__ == '__main__':
    raise SystemExit(main())
