"""A sqlite3 bag killed inside a transaction: its hot journal makes a read-only open fail
("attempt to write a readonly database"); recovery reads a copy, so the committed
messages come back, the open transaction's do not, and the bag is left as it was."""

import sqlite3

import pytest

from space_id_bringup.bags.recovery import recover


def _killed_bag(folder):
    """A bag folder whose .db3 has 30 committed messages and a hot journal of an open
    transaction (a small cache spills its pages to the file, as a long write does)."""
    folder.mkdir()
    live = folder.parent / 'live'
    live.mkdir()
    db = live / 'bag_0.db3'
    connection = sqlite3.connect(db)
    connection.execute('CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT)')
    connection.execute('CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, '
                       'timestamp INTEGER, data BLOB)')
    connection.execute("INSERT INTO topics VALUES (1, '/clock', 'rosgraph_msgs/msg/Clock')")
    connection.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                           [(k, bytes([k])) for k in range(30)])
    connection.commit()
    connection.execute('PRAGMA cache_size=1')
    connection.execute('BEGIN')
    connection.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                           [(1000 + k, b'x' * 1000) for k in range(2000)])
    # the files as a SIGKILL would leave them
    for name in ('bag_0.db3', 'bag_0.db3-journal'):
        (folder / name).write_bytes((live / name).read_bytes())
    connection.rollback()
    connection.close()
    return folder


def test_a_hot_journal_is_rolled_back_on_a_copy(tmp_path):
    bag = _killed_bag(tmp_path / 'bag')
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    assert 'bag_0.db3-journal' in before, 'the transaction left a hot journal'
    with pytest.raises(sqlite3.OperationalError, match='readonly'):
        ro = sqlite3.connect(f'file:{bag / "bag_0.db3"}?mode=ro', uri=True)
        ro.execute('SELECT count(*) FROM messages').fetchall()
    rows = recover(bag, 'sqlite3')
    assert [r.log_ns for r in rows] == list(range(30))
    assert all(r.topic == '/clock' and r.msgtype == 'rosgraph_msgs/msg/Clock' for r in rows)
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
