"""StampSynchronizer: exact-stamp grouping of several topics, released in stamp order.

Checked: complete groups come out in stamp order; an incomplete group is released once every
topic it lacks has delivered a later stamp, and not before; duplicate, out-of-order and stale
messages are refused and counted; at most `max_pending` groups wait under a flood of stamps
one topic never completes; `flush()` releases everything in order; `reset()` forgets.
"""

import pytest

from space_id_ros.sync import StampSynchronizer

TOPICS = ('a', 'b', 'c')


def _stamps(groups: list[tuple[int, dict]]) -> list[int]:
    return [stamp for stamp, _ in groups]


def test_a_complete_group_is_released_by_its_last_message_with_every_topic():
    sync = StampSynchronizer(TOPICS)
    assert sync.add('a', 10, 'a10') == []
    assert sync.add('b', 10, 'b10') == []
    assert sync.add('c', 10, 'c10') == [(10, {'a': 'a10', 'b': 'b10', 'c': 'c10'})]
    assert sum(sync.rejected.values()) == 0


def test_complete_groups_are_released_in_stamp_order_when_one_topic_lags_behind():
    sync = StampSynchronizer(TOPICS)
    for stamp in (1, 2, 3):
        assert sync.add('a', stamp, f'a{stamp}') == []
        assert sync.add('b', stamp, f'b{stamp}') == []
    out = []
    for stamp in (1, 2, 3):
        released = sync.add('c', stamp, f'c{stamp}')
        assert _stamps(released) == [stamp]
        out += released
    assert out == [(s, {'a': f'a{s}', 'b': f'b{s}', 'c': f'c{s}'}) for s in (1, 2, 3)]


def test_a_later_stamp_of_the_missing_topic_releases_the_incomplete_group_first():
    sync = StampSynchronizer(TOPICS)
    sync.add('a', 1, 'a1')
    sync.add('b', 1, 'b1')
    sync.add('a', 2, 'a2')
    sync.add('b', 2, 'b2')
    # c lost its stamp-1 message: its stamp 2 proves it will not come
    assert sync.add('c', 2, 'c2') == [(1, {'a': 'a1', 'b': 'b1'}),
                                       (2, {'a': 'a2', 'b': 'b2', 'c': 'c2'})]


def test_an_incomplete_group_waits_until_every_missing_topic_has_moved_past_it():
    sync = StampSynchronizer(TOPICS)
    assert sync.add('a', 1, 'a1') == []
    # b has moved past stamp 1, but c has not delivered anything yet
    assert sync.add('b', 2, 'b2') == []
    assert sync.add('a', 2, 'a2') == []
    # c moves past 1: group 1 (only a) goes; group 2 is then complete
    assert sync.add('c', 2, 'c2') == [(1, {'a': 'a1'}), (2, {'a': 'a2', 'b': 'b2', 'c': 'c2'})]


def test_an_incomplete_group_is_released_only_when_its_last_missing_topic_passes_it():
    sync = StampSynchronizer(TOPICS)
    sync.add('a', 5, 'a5')
    sync.add('b', 7, 'b7')
    # c delivers stamp 5 itself: group 5 now has a and c, and b (at 7) is past it
    assert sync.add('c', 5, 'c5') == [(5, {'a': 'a5', 'c': 'c5'})]
    # group 7 lacks a and c, whose last stamps (5) are before it
    assert sync.add('c', 8, 'c8') == []
    assert sync.add('a', 8, 'a8') == [(7, {'b': 'b7'})]


def test_duplicate_and_out_of_order_messages_are_refused_and_counted():
    sync = StampSynchronizer(TOPICS)
    sync.add('a', 3, 'first')
    assert sync.add('a', 3, 'again') == []
    assert sync.add('a', 2, 'older') == []
    assert sync.add('a', 1, 'oldest') == []
    assert sync.rejected['duplicate'] == 1
    assert sync.rejected['out_of_order'] == 2
    assert sync.rejected['stale'] == 0
    sync.add('b', 3, 'b3')
    # the refused messages neither replaced the first nor opened groups of their own
    assert sync.add('c', 3, 'c3') == [(3, {'a': 'first', 'b': 'b3', 'c': 'c3'})]
    assert sync.flush() == []


def test_a_message_for_a_stamp_already_released_is_refused_as_stale():
    sync = StampSynchronizer(TOPICS, max_pending=2)
    for stamp in (1, 2, 3):
        released = sync.add('a', stamp, f'a{stamp}')
    # three groups wait for b and c: the oldest is pushed out incomplete
    assert released == [(1, {'a': 'a1'})]
    assert sync.add('b', 1, 'b1') == []
    assert sync.rejected['stale'] == 1
    # a later stamp of b is accepted as usual
    assert sync.add('b', 2, 'b2') == []
    assert sync.rejected['stale'] == 1
    assert sum(sync.rejected.values()) == 1


def test_a_message_older_than_a_flushed_group_is_stale():
    sync = StampSynchronizer(TOPICS)
    sync.add('a', 4, 'a4')
    sync.add('b', 4, 'b4')
    assert sync.flush() == [(4, {'a': 'a4', 'b': 'b4'})]
    assert sync.add('c', 4, 'c4') == []
    assert sync.add('c', 3, 'c3') == []
    assert sync.rejected['stale'] == 2
    assert sync.add('c', 5, 'c5') == []
    assert sync.flush() == [(5, {'c': 'c5'})]


@pytest.mark.parametrize('max_pending', [1, 10, 64])
def test_at_most_max_pending_groups_wait_under_a_flood_one_topic_never_completes(max_pending):
    sync = StampSynchronizer(TOPICS, max_pending=max_pending)
    released = []
    for k, stamp in enumerate(range(100, 2100), start=1):
        released += sync.add('a', stamp, stamp)
        waiting = k - len(released)
        assert waiting == min(k, max_pending)
    rest = sync.flush()
    assert len(rest) == max_pending
    everything = released + rest
    assert _stamps(everything) == list(range(100, 2100))
    assert all(group == {'a': stamp} for stamp, group in everything)


def test_flush_releases_every_waiting_group_in_stamp_order_then_nothing():
    sync = StampSynchronizer(TOPICS)
    # c never delivers, so nothing is released before the flush
    for topic, stamp in (('a', 1), ('a', 3), ('b', 2), ('b', 6), ('a', 4)):
        assert sync.add(topic, stamp, f'{topic}{stamp}') == []
    assert sync.flush() == [(1, {'a': 'a1'}), (2, {'b': 'b2'}), (3, {'a': 'a3'}),
                            (4, {'a': 'a4'}), (6, {'b': 'b6'})]
    assert sync.flush() == []


def test_reset_forgets_waiting_groups_last_stamps_and_the_released_stamp():
    sync = StampSynchronizer(TOPICS)
    for topic in TOPICS:
        sync.add(topic, 10, topic)
    sync.add('a', 20, 'a20')
    sync.reset()
    assert sync.flush() == []
    # the same stamps are new again: neither duplicate nor stale
    assert sync.add('a', 10, 'x') == []
    assert sync.add('b', 10, 'y') == []
    assert sync.add('c', 10, 'z') == [(10, {'a': 'x', 'b': 'y', 'c': 'z'})]
    assert sync.rejected['duplicate'] == 0
    assert sync.rejected['stale'] == 0
