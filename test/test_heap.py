"""The closed loop's frozen heap: what existed before the loop is out of the collector's
reach within it, collectable again after it (nested loops and a raise included), and the
loop's results do not depend on it."""

import gc
import weakref

import pytest

from space_id_common.heap import frozen_heap


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_the_heap_is_frozen_within_the_loop_only():
    assert gc.get_freeze_count() == 0
    # (a frozen object can still die of its last reference: the count only falls meanwhile)
    with frozen_heap():
        assert gc.get_freeze_count() > 0
        with frozen_heap():  # a loop within a loop: the outer one's freeze holds
            assert gc.get_freeze_count() > 0
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0
    with pytest.raises(RuntimeError), frozen_heap():
        raise RuntimeError('the loop failed')
    assert gc.get_freeze_count() == 0


def test_a_heap_frozen_for_good_stays_frozen():
    gc.freeze()  # as a node at realtime priority does
    try:
        with frozen_heap():
            pass
        assert gc.get_freeze_count() > 0  # not unfrozen by the loop
    finally:
        gc.unfreeze()


def test_garbage_from_before_the_loop_is_collected_after_it():
    gc.collect()
    cycle = weakref.ref(_Cycle())  # unreachable, but a cycle: only the collector frees it
    with frozen_heap():
        gc.collect()
        assert cycle() is not None  # out of reach
    gc.collect()
    assert cycle() is None
