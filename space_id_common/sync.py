"""Exact-stamp synchronisation of several topics (message_filters is not available here).

Messages are grouped by stamp and released strictly in increasing stamp order: the oldest
waiting group as soon as every topic has delivered for it, or, incomplete, once it has
waited `lag` seconds of wall time with newer groups behind it, or when more than
`max_pending` groups wait. The topics are separate readers, so one may run well behind the
others (a bag replayed at full speed): waiting for it costs nothing but delay, and a
message really lost on one topic must not hide the others of its stamp (the estimator
still needs that step's base wrench). A message older than or
equal to the last one of its topic is refused (duplicate or out of order), one for a
stamp already released is refused as stale, and at most `max_pending` groups wait:
memory stays bounded under any input.
"""

import time
from collections import Counter

DEFAULT_LAG = 1.0  # s of wall time an incomplete group may hold the ones behind it


class StampSynchronizer:
    """Collects messages per (stamp, topic); returns the groups it releases."""

    def __init__(self, topics: tuple[str, ...], max_pending: int = 1000,
                 lag: float = DEFAULT_LAG, clock=time.monotonic) -> None:
        self.topics = tuple(topics)
        self.max_pending = max_pending
        self.lag = lag
        self._clock = clock
        self._pending: dict[int, dict] = {}
        self._seen: dict[int, float] = {}  # wall time each waiting group was started
        self._last: dict[str, int] = {}
        self._released = -1
        self.rejected: Counter = Counter()

    def add(self, topic: str, stamp_ns: int, msg) -> list[tuple[int, dict]]:
        """Add one message; returns the (stamp, {topic: msg}) groups released by it, in
        stamp order; a group may lack topics (check its keys)."""
        last = self._last.get(topic)
        if last is not None and stamp_ns <= last:
            self.rejected['duplicate' if stamp_ns == last else 'out_of_order'] += 1
            return []
        if stamp_ns <= self._released:
            self.rejected['stale'] += 1
            return []
        self._last[topic] = stamp_ns
        if stamp_ns not in self._pending:
            self._pending[stamp_ns] = {}
            self._seen[stamp_ns] = self._clock()
        self._pending[stamp_ns][topic] = msg
        out = []
        now = None
        while self._pending:
            oldest = min(self._pending)
            group = self._pending[oldest]
            if len(group) < len(self.topics) and len(self._pending) <= self.max_pending:
                now = self._clock() if now is None else now
                if len(self._pending) == 1 or now - self._seen[oldest] < self.lag:
                    break
            out.append((oldest, self._pending.pop(oldest)))
            del self._seen[oldest]
            self._released = oldest
        return out

    def flush(self) -> list[tuple[int, dict]]:
        """Release every waiting group (end of a bag)."""
        out = [(stamp, self._pending.pop(stamp)) for stamp in sorted(self._pending)]
        self._seen.clear()
        if out:
            self._released = out[-1][0]
        return out

    def reset(self) -> None:
        self._pending.clear()
        self._last.clear()
        self._released = -1
        self._seen.clear()
