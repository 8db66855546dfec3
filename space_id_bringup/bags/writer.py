"""Recording: serialized (CDR) messages to a rosbag2, version 9, with the Jazzy typestore.

Recording takes the CDR bytes exactly as rclpy received them (raw subscriptions), so the
recorder never deserializes. rosbags writes `metadata.yaml` (and, for MCAP, the summary
section, chunk indexes and footer) only in `close()`; `BagWriter` therefore flushes the
storage every `flush_interval` seconds (rosbags_internals.flush_storage), and closes the
bag on an exception in a `with` block, on interpreter exit (so also after an unhandled
KeyboardInterrupt) and when a signal handler calls `close()`. SIGKILL, and SIGTERM
without a handler, skip all of that: the folder then holds no `metadata.yaml`, the
messages of the last flush interval are lost, and reader.py recovers the rest.
"""

from __future__ import annotations

import atexit
import contextlib
import numbers
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin

from space_id_bringup.bags.rosbags_internals import cdr_message_end, flush_storage
from space_id_bringup.bags.typestore import jazzy_typestore

STORAGES = ('mcap', 'sqlite3')
_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9

# What rmw reports for an unset QoS duration (RMW_DURATION_INFINITE) and rosbag2 records.
_INFINITE = QosTime(9223372036, 854775807)
_RELIABILITY = {'reliable': QosReliability.RELIABLE, 'best_effort': QosReliability.BEST_EFFORT}
_DURABILITY = {'volatile': QosDurability.VOLATILE,
               'transient_local': QosDurability.TRANSIENT_LOCAL}
_HISTORY = {'keep_last': QosHistory.KEEP_LAST, 'keep_all': QosHistory.KEEP_ALL}
_QOS_KEYS = ('reliability', 'durability', 'history', 'depth')

_CLOSE = object()  # queue sentinel: finish the bag and stop the writer thread


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: absolute name, ROS type name and the offered QoS (plain dict)."""

    name: str
    msgtype: str
    qos: dict


def _offered_qos(name: str, qos: dict) -> Qos:
    """The rosbags QoS profile of a TopicSpec's plain QoS dict; refuses bad keys or values."""
    if not isinstance(qos, dict) or set(qos) != set(_QOS_KEYS):
        raise ValueError(f'{name}: qos must have exactly the keys {", ".join(_QOS_KEYS)}'
                         f' (got {qos!r})')
    for key, table in (('reliability', _RELIABILITY), ('durability', _DURABILITY),
                       ('history', _HISTORY)):
        if qos[key] not in table:
            raise ValueError(f'{name}: qos.{key} must be one of {", ".join(table)}'
                             f' (got {qos[key]!r})')
    depth = qos['depth']
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f'{name}: qos.depth must be an integer >= 0 (got {depth!r})')
    return Qos(_HISTORY[qos['history']], depth, _RELIABILITY[qos['reliability']],
               _DURABILITY[qos['durability']], _INFINITE, _INFINITE,
               QosLiveliness.AUTOMATIC, _INFINITE, False)


class BagWriter:
    """Writes serialized (CDR) messages to a rosbag2 (version 9) with the Jazzy typestore.

    All storage work happens on one writer thread fed by a queue: `write()` only checks
    its arguments and enqueues, so a subscription callback never waits for the disk, and
    a signal handler (which Python runs between any two bytecodes of the main thread)
    can call `close()` at any moment without finding the storage half-way through a
    record. `close()` drains the queue, finishes the bag and returns; it also runs on
    interpreter exit. The queue is unbounded: a disk slower than the message rate costs
    memory (see `pending`), never messages.
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', *,
                 flush_interval: float = 1.0) -> None:
        if storage not in STORAGES:
            raise ValueError(f'unknown bag storage {storage!r}; expected one of'
                             f' {", ".join(STORAGES)}')
        if not flush_interval > 0:
            raise ValueError(f'flush_interval must be > 0 s (got {flush_interval!r})')
        self.path = Path(path)
        self.storage = storage
        if os.path.lexists(self.path):
            raise ValueError(f'bag path {self.path} exists already; refusing to overwrite it')
        self._flush_interval = float(flush_interval)
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=_PLUGINS[storage])
        self._typestore = jazzy_typestore()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._specs: dict[str, TopicSpec] = {}
        self._counts: dict[str, int] = {}
        self._malformed: dict[str, int] = {}
        self._closed = False
        self._error: BaseException | None = None
        self._error_reported = False
        opened = threading.Event()
        # sqlite3 connections belong to the thread that opens them: open on the writer thread
        self._thread = threading.Thread(target=self._run, args=(opened,), daemon=True,
                                        name=f'bag-writer {self.path.name}')
        self._thread.start()
        opened.wait()
        if self._error is not None:
            self._thread.join()
            error, self._error = self._error, None
            if isinstance(error, WriterError):
                raise ValueError(f'cannot create bag {self.path}: {error}') from error
            raise error
        atexit.register(self.close)

    def add_topic(self, spec: TopicSpec) -> None:
        """Register a topic before writing to it; the same spec again is a no-op.

        The QoS goes into metadata.yaml (and the storage's own topic table) as rosbag2's
        offered_qos_profiles: a one-element list of full profiles, unset durations infinite
        and liveliness automatic, as Jazzy's rosbag2 records them.
        """
        self._check_open()
        known = self._specs.get(spec.name)
        if known is not None:
            if known != spec:
                raise ValueError(f'topic {spec.name} was added as {known}; refusing {spec}')
            return
        if not spec.name.startswith('/'):
            raise ValueError(f'topic name must be absolute (got {spec.name!r})')
        qos = _offered_qos(spec.name, spec.qos)
        if spec.msgtype not in self._typestore.fielddefs:
            raise ValueError(f'{spec.name}: message type {spec.msgtype!r} is not in the'
                             ' ROS 2 Jazzy typestore')
        msgdef, _ = self._typestore.generate_msgdef(spec.msgtype, ros_version=2)
        rihs01 = self._typestore.hash_rihs01(spec.msgtype)
        self._specs[spec.name] = spec
        self._counts[spec.name] = 0
        self._queue.put(('topic', spec, msgdef, rihs01, qos))

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Queue one message (CDR bytes as received from rclpy) with its log time in ns.

        The bytes are stored as given, with one exception: bytes beyond the end of the
        CDR message (more than the 3 alignment bytes readers accept) are cut off.
        `rclpy.serialization.serialize_message` (rmw_fastrtps' rmw_serialize) returns
        its size estimate, not the written length: e.g. 8 uninitialised bytes after a
        JointState with empty velocity and effort, which rosbags refuses to read. Samples
        taken from DDS (raw subscriptions) are exact and pass unchanged.
        """
        self._check_open()
        if topic not in self._specs:
            raise ValueError(f'topic {topic} was not added to bag {self.path}')
        if type(stamp_ns) is not int:
            if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, numbers.Integral):
                raise ValueError(f'{topic}: stamp_ns must be an integer (got {stamp_ns!r})')
            stamp_ns = int(stamp_ns)
        if stamp_ns < 0:
            raise ValueError(f'{topic}: stamp_ns must be >= 0 (got {stamp_ns!r})')
        if not isinstance(data, bytes):
            data = bytes(data)  # the caller may reuse a bytearray/memoryview buffer
        self._queue.put(('msg', topic, stamp_ns, data))

    def flush(self) -> None:
        """Write out everything queued so far and push it to disk; returns when done."""
        if self._closed:
            return
        done = threading.Event()
        self._queue.put(('flush', done))
        while not done.wait(0.1):
            if not self._thread.is_alive():
                break
        self._raise_error()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written to the storage per topic (exact after flush() or close())."""
        return dict(self._counts)

    @property
    def malformed(self) -> dict[str, int]:
        """Messages per topic whose CDR did not parse as the topic's type (stored as given)."""
        return dict(self._malformed)

    @property
    def pending(self) -> int:
        """Queued items the writer thread has not written yet."""
        return self._queue.qsize()

    @property
    def closed(self) -> bool:
        """Whether close() has been called."""
        return self._closed

    def close(self) -> None:
        """Write out the queue and finish the bag (index, metadata.yaml); idempotent.

        Safe from a signal handler, also one that interrupts write() or close() itself:
        the handler's call waits for the writer thread, which needs nothing from the
        interrupted code. A write() it interrupted past its open check is dropped;
        later ones raise RuntimeError.
        """
        if not self._closed:
            self._closed = True
            self._queue.put(_CLOSE)
        if threading.current_thread() is not self._thread:
            self._thread.join()
        atexit.unregister(self.close)
        self._raise_error()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, exc_value, traceback) -> None:
        self.close()  # keep what was recorded, also when the block raised

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f'bag {self.path} is closed')
        if self._error is not None:  # every write after a failure raises
            raise RuntimeError(f'writing bag {self.path} failed: {self._error}') \
                from self._error

    def _raise_error(self) -> None:
        """Report a writer-thread failure once from flush()/close() (close stays idempotent)."""
        if self._error is not None and not self._error_reported:
            self._error_reported = True
            raise RuntimeError(f'writing bag {self.path} failed: {self._error}') \
                from self._error

    def _run(self, opened: threading.Event) -> None:
        """Writer thread: open the bag, serve the queue, flush periodically, close."""
        writer = self._writer
        try:
            writer.open()
        except BaseException as error:  # reported by __init__
            self._error = error
            return
        finally:
            opened.set()
        connections = {}
        types = {}
        dirty = False
        next_flush = time.monotonic() + self._flush_interval
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
                except queue.Empty:
                    item = None
                if item is _CLOSE:
                    break
                if item is not None:
                    kind = item[0]
                    if kind == 'msg':
                        _, topic, stamp_ns, data = item
                        end = cdr_message_end(self._typestore, types[topic], data)
                        if end is None:
                            self._malformed[topic] = self._malformed.get(topic, 0) + 1
                        elif len(data) > end + 3:
                            data = data[:end]  # rmw_serialize's size estimate, see write()
                        writer.write(connections[topic], stamp_ns, data)
                        self._counts[topic] += 1
                        dirty = True
                    elif kind == 'topic':
                        _, spec, msgdef, rihs01, qos = item
                        connections[spec.name] = writer.add_connection(
                            spec.name, spec.msgtype, msgdef=msgdef, rihs01=rihs01,
                            offered_qos_profiles=[qos])
                        types[spec.name] = spec.msgtype
                        dirty = True
                    else:  # 'flush'
                        flush_storage(writer)
                        dirty = False
                        item[1].set()
                if time.monotonic() >= next_flush:
                    if dirty:
                        flush_storage(writer)
                        dirty = False
                    next_flush = time.monotonic() + self._flush_interval
        except BaseException as error:  # surfaced by write(), flush() and close()
            self._error = error
        finally:
            self._finish()

    def _finish(self) -> None:
        """Close the rosbags writer (abort if even that fails) and release flush() waiters."""
        try:
            self._writer.close()
        except BaseException as error:
            self._error = self._error or error
            with contextlib.suppress(Exception):  # the first error is the one to report
                self._writer.abort()
        while True:  # wake flush() callers whose request arrived after _CLOSE
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not _CLOSE and item[0] == 'flush':
                item[1].set()
