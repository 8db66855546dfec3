"""Exact-stamp synchronisation of several topics (message_filters is not available here).

Messages are grouped by stamp; a group is released when every topic has delivered for that
stamp, in increasing stamp order. A message older than or equal to the last one of its
topic is refused (duplicate or out of order), incomplete groups older than a released one
are dropped, and at most `max_pending` groups wait: memory stays bounded under any input.
"""

from collections import Counter


class StampSynchronizer:
    """Collects messages per (stamp, topic); returns complete groups."""

    def __init__(self, topics: tuple[str, ...], max_pending: int = 200) -> None:
        self.topics = tuple(topics)
        self.max_pending = max_pending
        self._pending: dict[int, dict] = {}
        self._last: dict[str, int] = {}
        self._released = -1
        self.rejected: Counter = Counter()

    def add(self, topic: str, stamp_ns: int, msg) -> list[tuple[int, dict]]:
        """Add one message; returns the groups it completes (usually none or one)."""
        last = self._last.get(topic)
        if last is not None and stamp_ns <= last:
            self.rejected['duplicate' if stamp_ns == last else 'out_of_order'] += 1
            return []
        if stamp_ns <= self._released:
            self.rejected['stale'] += 1
            return []
        self._last[topic] = stamp_ns
        group = self._pending.setdefault(stamp_ns, {})
        group[topic] = msg
        if len(self._pending) > self.max_pending:
            oldest = min(self._pending)
            del self._pending[oldest]
            self.rejected['incomplete'] += 1
        if len(group) < len(self.topics):
            return []
        out = []
        for stamp in sorted(s for s in self._pending if s <= stamp_ns):
            waiting = self._pending.pop(stamp)
            if stamp == stamp_ns:
                out.append((stamp, waiting))
            else:
                self.rejected['incomplete'] += 1
        self._released = stamp_ns
        return out

    def reset(self) -> None:
        self._pending.clear()
        self._last.clear()
        self._released = -1
