"""The garbage collector kept off the objects a long loop starts with.

A full collection walks every object the process holds (the imported modules of pinocchio,
scipy and numba among them): about 70 ms here, once every few seconds of a loop that makes a
few small objects per step, so about a tenth of a 10 s closed loop's time. The objects made
before the loop live through it, so the loop freezes them (`gc.freeze`) and the collector
walks only what the loop makes.
"""

import gc
from collections.abc import Iterator
from contextlib import contextmanager

_depth = 0  # nested loops: the outermost freezes and unfreezes
_froze = False  # whether it did (a process that froze its heap for good keeps it so)


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Within the block, the collector skips every object that existed at its start; after
    it, they are collectable again (garbage among them is collected later, not lost). A heap
    frozen before (a node at realtime priority freezes its own) is left as it is."""
    global _depth, _froze
    if _depth == 0:
        _froze = gc.get_freeze_count() == 0
        if _froze:
            gc.freeze()
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0 and _froze:
            gc.unfreeze()
