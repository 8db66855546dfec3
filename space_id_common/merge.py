"""Several sensor streams, each in stamp order, merged into one stamp-ordered sequence.

A reading is released once every other stream has delivered one stamped at or after it
(each stream arrives in order, so nothing earlier can still come), equal stamps in the
sensor order of measurements.py. Whatever order the streams interleave in on arrival
(separate DDS readers, a bag replayed), the released sequence is the same: the estimator
fed by it gives the same numbers live, replayed and in-process. A stream silent for more
than `max_wait_ns` of the others' stamps stops holding them back (a dead sensor delays, it
does not stop, the estimate); a reading older than one already released is refused as
stale, and one not after the last of its own stream as duplicate or out of order. The two
navigation sensors are alternatives (a run has target_odom or target_pose): a merge given
both waits for the one that has spoken, never for the other.
"""

import heapq
from collections import Counter

from space_id_common.measurements import ODOMETRY_STREAMS, Reading
from space_id_common.scenario import NAVIGATION_SENSORS

MAX_WAIT_NS = 30_000_000_000  # stamps a silent (or far behind) stream may hold the others back
MAX_PENDING = 50_000  # readings waiting, whatever the input


class ReadingMerger:
    """Collects readings of `sensors` (by default an odometry run's four; a pose-only run's
    are Scenario.streams); `add` returns those it releases, in merge order."""

    def __init__(self, sensors=ODOMETRY_STREAMS, max_wait_ns: int = MAX_WAIT_NS,
                 max_pending: int = MAX_PENDING) -> None:
        self.sensors = tuple(sensors)
        # the streams that each hold the merge back, and the navigation alternatives of
        # which the furthest does (given both: a stand-in that takes every sensor)
        navigation = tuple(s for s in self.sensors if s in NAVIGATION_SENSORS)
        self._alternatives = navigation if len(navigation) > 1 else ()
        self._streams = tuple(s for s in self.sensors if s not in self._alternatives)
        self.max_wait_ns = max_wait_ns
        self.max_pending = max_pending
        self.rejected: Counter = Counter()
        self.reset()

    def reset(self) -> None:
        self._heap: list[tuple[tuple[int, int], Reading]] = []
        self._last: dict[str, int] = {}
        self._released: tuple[int, int] | None = None
        self._newest = -1

    @property
    def pending(self) -> int:
        return len(self._heap)

    def refusal(self, reading: Reading) -> str | None:
        """Why `reading` would be refused (duplicate, out_of_order, stale), or None."""
        last = self._last.get(reading.sensor)
        if last is not None and reading.stamp_ns <= last:
            return 'duplicate' if reading.stamp_ns == last else 'out_of_order'
        if self._released is not None and reading.key <= self._released:
            return 'stale'
        return None

    def add(self, reading: Reading) -> list[Reading]:
        """Add one reading (a refused one is counted and changes nothing); returns the
        readings released by it."""
        reason = self.refusal(reading)
        if reason is not None:
            self.rejected[reason] += 1
            return []
        self._last[reading.sensor] = reading.stamp_ns
        self._newest = max(self._newest, reading.stamp_ns)
        heapq.heappush(self._heap, (reading.key, reading))
        # every stream has delivered up to `floor` (each reading's own stream reaches its
        # stamp): a reading at or before it can be released
        last = self._last
        floor = min(last.get(s, -1) for s in self._streams) if self._streams else \
            reading.stamp_ns
        if self._alternatives:
            floor = min(floor, max(last.get(s, -1) for s in self._alternatives))
        late = self._newest - self.max_wait_ns
        out = []
        heap = self._heap
        while heap:
            key, head = heap[0]
            if head.stamp_ns > floor and head.stamp_ns >= late and \
                    len(heap) <= self.max_pending:
                break  # a stream may still deliver something before it
            heapq.heappop(heap)
            self._released = key
            out.append(head)
        return out

    def flush(self) -> list[Reading]:
        """Release everything that waits (the end of a bag)."""
        out = [heapq.heappop(self._heap)[1] for _ in range(len(self._heap))]
        if out:
            self._released = out[-1].key
        return out


__all__ = ['ReadingMerger']
