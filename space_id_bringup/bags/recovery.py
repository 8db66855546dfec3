"""What a killed recording left behind, read without the index it never wrote.

A recorder killed with SIGKILL (or a file cut short) leaves no `metadata.yaml`, so
rosbags, AnyReader and `ros2 bag info` refuse the folder. What remains:

- MCAP: `<bag>/<bag>.mcap` with the header and every chunk flushed so far (schemas and
  channels are inside the chunks), but no summary or footer. A seeking reader fails on it;
  `mcap.reader.NonSeekingReader(...).iter_messages(log_time_order=False)` yields every
  flushed message, then raises at the cut.
- sqlite3: `<bag>/<bag>.db3` with every commit so far and its `topics` table, often a hot
  `-journal` that the next opener rolls back (the open transaction only); plain `sqlite3`
  reads the `messages` table. A read-only open cannot roll a hot journal back ("attempt to
  write a readonly database"), so then a copy of the two files is read, and the bag is
  left as it was.
"""

import shutil
import sqlite3
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import NonSeekingReader


@dataclass(frozen=True)
class RawRow:
    """One stored message: log time, topic, ROS type name and its CDR bytes."""

    log_ns: int
    topic: str
    msgtype: str
    data: bytes


def storage_files(path: Path, suffix: str) -> list[Path]:
    """The storage files of a bag folder (or the file itself)."""
    if path.is_file():
        return [path]
    return sorted(path.glob(f'*{suffix}'))


def _mcap_rows(path: Path) -> list[RawRow]:
    rows = []
    for file in storage_files(path, '.mcap'):
        with file.open('rb') as stream:
            reader = NonSeekingReader(stream, validate_crcs=False)
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    rows.append(RawRow(message.log_time, channel.topic,
                                       schema.name if schema else '', bytes(message.data)))
            except Exception:  # noqa: BLE001 - the cut: EndOfFile, a short record, ...
                pass
    return rows


def _sqlite_rows(path: Path) -> list[RawRow]:
    rows = []
    for file in storage_files(path, '.db3'):
        journal = file.with_name(file.name + '-journal')
        if not journal.is_file():
            rows += _sqlite_file_rows(f'file:{file}?mode=ro')
            continue
        with tempfile.TemporaryDirectory() as tmp:  # the copy's opener rolls it back
            copy = Path(tmp) / file.name
            shutil.copyfile(file, copy)
            shutil.copyfile(journal, copy.with_name(journal.name))
            rows += _sqlite_file_rows(f'file:{copy}')
    return rows


def _sqlite_file_rows(uri: str) -> list[RawRow]:
    rows = []
    connection = sqlite3.connect(uri, uri=True)
    try:
        topics = {i: (name, kind) for i, name, kind in connection.execute(
            'SELECT id, name, type FROM topics')}
        for topic_id, stamp, data in connection.execute(
                'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp'):
            name, kind = topics[topic_id]
            rows.append(RawRow(stamp, name, kind, bytes(data)))
    finally:
        connection.close()
    return rows


def recover(path: Path, storage: str) -> list[RawRow]:
    """Every message an unfinished bag still holds, in log-time order."""
    rows = _mcap_rows(path) if storage == 'mcap' else _sqlite_rows(path)
    rows.sort(key=lambda row: row.log_ns)
    return rows
