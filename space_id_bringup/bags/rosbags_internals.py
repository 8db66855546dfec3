"""The two things the bag tools need that rosbags (0.11) has no public API for.

Both are kept here alone, each in one function, and `test/test_rosbags_internals.py`
exercises them directly: if rosbags renames what they touch, that test fails naming it,
rather than a recording silently losing its crash safety.
"""

import os

from rosbags.rosbag2 import Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys.store import Typestore


def flush_storage(writer: Writer) -> None:
    """Push everything written so far to disk, so a killed process leaves it readable.

    rosbags keeps the open MCAP chunk (up to 1 MiB) in memory and the whole sqlite3
    recording in one open transaction until `close()`; there is no public flush. For MCAP
    this closes the open chunk (`storage.chunk`, `close_chunk()`) and fsyncs the file
    (`storage.bio`); for sqlite3 it commits (`storage.conn`).
    """
    storage = writer.storage
    if isinstance(storage, McapWriter):
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()
    else:
        raise TypeError(f'cannot flush a rosbags storage of type {type(storage).__name__}')


def cdr_message_end(typestore: Typestore, msgtype: str, data: bytes) -> int | None:
    """Where the little-endian CDR message in `data` ends (header included); None if it
    does not parse as `msgtype` or is cut short. rosbags' public (de)serialisers refuse
    trailing bytes but never say where a message ends; its message definition's size
    walker does."""
    if data[:2] != b'\x00\x01':
        return None  # only little-endian CDR (what every rmw on x86/ARM writes) is walked
    try:
        end, _ = typestore.get_msgdef(msgtype).getsize_cdr_to_ros1(
            memoryview(data)[4:], 0, None, 0, typestore)
    except Exception:  # noqa: BLE001 - struct.error on short data; any failure: not this type
        return None
    return 4 + end if 4 + end <= len(data) else None
