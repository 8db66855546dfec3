"""The two places where the bag tools reach into rosbags (space_id_bringup/bags/
rosbags_internals.py), exercised directly: if rosbags renames what they use, these fail
naming it, instead of a recording silently losing its crash safety."""

import sqlite3

import pytest
from mcap.reader import NonSeekingReader
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin

from space_id_bringup.bags.rosbags_internals import cdr_message_end, flush_storage
from space_id_bringup.bags.typestore import jazzy_typestore

CLOCK = 'rosgraph_msgs/msg/Clock'
STRING = 'std_msgs/msg/String'


def _clock_cdr(sec: int) -> bytes:
    store = jazzy_typestore()
    time = store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=7)
    return bytes(store.serialize_cdr(store.types[CLOCK](clock=time), CLOCK))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_flush_makes_what_was_written_readable_before_close(tmp_path, storage):
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(tmp_path / 'bag', version=9, storage_plugin=plugin)
    writer.open()
    for name in ('storage', 'close'):
        assert hasattr(writer, name), f'rosbags Writer has no {name!r} any more'
    connection = writer.add_connection('/clock', CLOCK, typestore=jazzy_typestore())
    for k in range(5):
        writer.write(connection, k, _clock_cdr(k))
    flush_storage(writer)
    # read while the writer is still open, as after a SIGKILL
    if storage == 'mcap':
        file = next((tmp_path / 'bag').glob('*.mcap'))
        with file.open('rb') as stream:
            got = []
            try:
                for _, channel, message in NonSeekingReader(stream).iter_messages(
                        log_time_order=False):
                    got.append((channel.topic, message.log_time))
            except Exception:  # noqa: BLE001 - the file has no footer yet
                pass
    else:
        file = next((tmp_path / 'bag').glob('*.db3'))
        db = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
        got = [('/clock', t) for (t,) in db.execute('SELECT timestamp FROM messages')]
        db.close()
    assert got == [('/clock', k) for k in range(5)]
    writer.close()


def test_the_end_of_a_cdr_message_is_found():
    store = jazzy_typestore()
    data = _clock_cdr(3)
    assert cdr_message_end(store, CLOCK, data) == len(data)
    assert cdr_message_end(store, CLOCK, data + bytes(8)) == len(data)  # rmw's padding
    text = bytes(store.serialize_cdr(store.types[STRING](data='hello'), STRING))
    assert cdr_message_end(store, STRING, text + bytes(16)) in range(len(text) - 3,
                                                                   len(text) + 1)
    assert cdr_message_end(store, CLOCK, data[:6]) is None  # cut short
    assert cdr_message_end(store, CLOCK, b'\x00\x00' + data[2:]) is None  # big-endian
