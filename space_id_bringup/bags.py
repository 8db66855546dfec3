"""Rosbag2 recording and reading (rosbag2 format version 9, ROS 2 Jazzy message types).

Recording takes the CDR bytes exactly as rclpy received them (raw subscriptions), so the
recorder never deserializes; reading goes through rosbags' AnyReader, and, as a check by
an independent implementation, through the `mcap` reader with mcap_ros2's decoder.

What a killed recording leaves behind. rosbags writes `metadata.yaml` (and, for MCAP, the
summary section, chunk indexes and footer) only in `close()`, and until then keeps the
open MCAP chunk (up to 1 MiB) in memory and the whole sqlite3 recording in one open
transaction. `BagWriter` therefore flushes the storage every `flush_interval` seconds
(default 1 s: closes the MCAP chunk and fsyncs, or commits), and closes the bag on an
exception in a `with` block, on interpreter exit (so also after an unhandled
KeyboardInterrupt) and when a signal handler calls `close()`. SIGKILL, and SIGTERM
without a handler, skip all of that: the bag folder then holds no `metadata.yaml`, so
rosbags, AnyReader and `ros2 bag info` refuse it, and the messages of the last flush
interval are lost. What remains:

- MCAP: `<bag>/<bag>.mcap` with the header and every chunk flushed so far (schemas and
  channels are inside the chunks), but no summary or footer. `mcap.reader.make_reader`
  (seeking) fails on it (RecordLengthLimitExceeded, read from garbage where the footer
  should be); `mcap.reader.NonSeekingReader(...).iter_messages(log_time_order=False)`
  yields every flushed message, then raises `mcap.exceptions.EndOfFile`.
- sqlite3: `<bag>/<bag>.db3` with every commit so far and its `topics` table, the
  `metadata` table empty, often a hot `-journal` that the next opener rolls back (the
  open transaction only). Plain `sqlite3` reads the `messages` table.

Recovery (e.g. `mcap recover`, `ros2 bag reindex`) is not implemented or tested here.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import numbers
import os
import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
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
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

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


@functools.cache
def jazzy_typestore() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy (built once; ~0.1 s)."""
    return get_typestore(Stores.ROS2_JAZZY)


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


def _cdr_end(msgdef, data: bytes) -> int | None:
    """Where the CDR message in `data` ends (header included); None if it does not parse."""
    if data[:2] != b'\x00\x01':
        return None  # only little-endian CDR (what every rmw on x86/ARM writes) is walked
    try:
        ipos, _ = msgdef.getsize_cdr_to_ros1(memoryview(data)[4:], 0, None, 0,
                                             jazzy_typestore())
    except Exception:  # struct.error on short data; any failure means "not this type"
        return None
    return 4 + ipos


def _flush_storage(storage: object) -> None:
    """Push everything written so far to disk, so a killed process leaves it readable."""
    if isinstance(storage, McapWriter):
        if storage.chunk.bio.tell():
            storage.close_chunk()  # the open chunk lives in memory until closed
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()  # rosbags itself commits only in close()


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
        msgdefs = {}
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
                        end = _cdr_end(msgdefs[topic], data)
                        if end is None or end > len(data):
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
                        msgdefs[spec.name] = self._typestore.get_msgdef(spec.msgtype)
                        dirty = True
                    else:  # 'flush'
                        _flush_storage(writer.storage)
                        dirty = False
                        item[1].set()
                if time.monotonic() >= next_flush:
                    if dirty:
                        _flush_storage(writer.storage)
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


def read_messages(path: str | Path) -> Iterator[tuple[str, str, int, object]]:
    """(topic, msgtype, log time ns, deserialized message) in log-time order, via AnyReader.

    AnyReader deserializes with the definitions embedded in the bag; the Jazzy typestore
    is the fallback for bags without them.
    """
    with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
        for connection, stamp_ns, raw in reader.messages():
            yield (connection.topic, connection.msgtype, stamp_ns,
                   reader.deserialize(raw, connection.msgtype))


def topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic found by reading the whole bag with AnyReader (0 for empty topics)."""
    with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
        counts = dict.fromkeys(sorted({c.topic for c in reader.connections}), 0)
        for connection, _, _ in reader.messages():
            counts[connection.topic] += 1
    return counts


def _mcap_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in {path}')
    return files


def mcap_topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic by the independent `mcap` reader, decoding every message.

    Each message goes through mcap_ros2's DecoderFactory, so a schema or CDR that only
    rosbags understands raises here. `path` is the bag folder or an .mcap file.
    """
    counts: dict[str, int] = {}
    for file in _mcap_files(Path(path)):
        with file.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            for channel in (summary.channels.values() if summary else ()):
                counts.setdefault(channel.topic, 0)
            for _, channel, _, _ in reader.iter_decoded_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return dict(sorted(counts.items()))


def bag_qos(path: str | Path) -> dict[str, list]:
    """Per topic, the offered QoS profiles of metadata.yaml, parsed back to dicts.

    Version 9 stores them as a YAML list; older bags as a YAML string, parsed here too.
    """
    path = Path(path)
    metafile = path if path.is_file() else path / 'metadata.yaml'
    info = yaml.safe_load(metafile.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
    result: dict[str, list] = {}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        profiles = meta.get('offered_qos_profiles') or []
        if isinstance(profiles, str):
            profiles = yaml.safe_load(profiles) or []
        result.setdefault(meta['name'], []).extend(profiles)
    return result


# ---------------------------------------------------------------------- recovery
@dataclass
class BagContents:
    """What a bag yielded: whether it was complete, and if not what could be recovered."""

    path: Path
    complete: bool
    storage: str
    counts: dict[str, int]
    note: str  # one line for the user; empty for a complete bag


def _raw_mcap(path: Path) -> list:
    """Every message an unfinished (or cut) MCAP file still holds, in file order."""
    from mcap.reader import NonSeekingReader

    rows = []
    for file in _mcap_files(path):
        with file.open('rb') as stream:
            reader = NonSeekingReader(stream, validate_crcs=False)
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    rows.append((message.log_time, channel.topic,
                                 schema.name if schema else '', bytes(message.data)))
            except Exception:  # noqa: BLE001 - the cut: EndOfFile, a short record, ...
                pass
    return rows


def _raw_sqlite(path: Path) -> list:
    """Every committed message of an unfinished sqlite3 bag."""
    import sqlite3

    rows = []
    for file in sorted(path.glob('*.db3')) if path.is_dir() else [path]:
        connection = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
        try:
            topics = {i: (name, kind) for i, name, kind in connection.execute(
                'SELECT id, name, type FROM topics')}
            for topic_id, stamp, data in connection.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp'):
                name, kind = topics[topic_id]
                rows.append((stamp, name, kind, bytes(data)))
        finally:
            connection.close()
    return rows


def read_bag(path: str | Path, topics: set[str] | None = None
             ) -> tuple[Iterator[tuple[str, str, int, object]], BagContents]:
    """(messages, contents) of a bag, complete or not; only `topics` if given.

    A closed bag is streamed with AnyReader. One without metadata.yaml (the recorder was
    killed) or whose file was cut is recovered into memory: the MCAP chunks written before
    the cut, or the sqlite3 rows committed; `contents.note` says what was recovered.
    Messages come as (topic, msgtype, log time ns, deserialized message) in log-time order.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'{path}: no such bag')
    typestore = jazzy_typestore()
    storage = 'mcap' if (path.suffix == '.mcap' or list(path.glob('*.mcap'))) else 'sqlite3'
    note = ''
    if (path / 'metadata.yaml').is_file():
        try:
            with AnyReader([path], default_typestore=typestore) as reader:
                counts: dict[str, int] = {}
                for c in reader.connections:
                    counts[c.topic] = counts.get(c.topic, 0) + c.msgcount

            def stream():
                with AnyReader([path], default_typestore=typestore) as reader:
                    conns = [c for c in reader.connections
                             if topics is None or c.topic in topics]
                    if not conns:  # (an empty list would mean every connection)
                        return
                    for c, stamp, raw in reader.messages(connections=conns):
                        yield c.topic, c.msgtype, stamp, reader.deserialize(raw, c.msgtype)

            return stream(), BagContents(path, True, storage, dict(sorted(counts.items())), '')
        except Exception as exc:  # noqa: BLE001 - rosbags raises many types for a cut file
            note = f'unreadable as a closed bag ({type(exc).__name__}: {exc}); '
    else:
        note = 'not closed (no metadata.yaml: the recorder was killed); '
    rows = _raw_mcap(path) if storage == 'mcap' else _raw_sqlite(path)
    rows.sort(key=lambda row: row[0])
    counts = {}
    for _, topic, _, _ in rows:
        counts[topic] = counts.get(topic, 0) + 1
    last = f' up to log time {rows[-1][0] / 1e9:.3f} s' if rows else ''
    note += f'recovered {len(rows)} messages{last} from the {storage} data written'

    def recovered():
        for stamp, topic, kind, data in rows:
            if topics is not None and topic not in topics:
                continue
            try:
                yield topic, kind, stamp, typestore.deserialize_cdr(data, kind)
            except Exception:  # noqa: BLE001 - a message cut in the middle: skip it
                continue

    return recovered(), BagContents(path, False, storage, dict(sorted(counts.items())), note)
