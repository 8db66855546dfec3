"""Exact-stamp synchronisation of several topics (message_filters is not available here).

Messages are grouped by stamp and released in increasing stamp order: a group when every
topic has delivered for its stamp, and every older group with it, complete or not (a
message lost on one topic must not hide the others of its stamp: the estimator still
needs that step's base wrench). A message older than or equal to the last one of its topic
is refused (duplicate or out of order), and at most `max_pending` groups wait (the oldest
is released incomplete beyond that): memory stays bounded under any input.
"""

from collections import Counter


class StampSynchronizer:
    """Collects messages per (stamp, topic); returns the groups it releases."""

    def __init__(self, topics: tuple[str, ...], max_pending: int = 1000) -> None:
        self.topics = tuple(topics)
        self.max_pending = max_pending
        self._pending: dict[int, dict] = {}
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
        group = self._pending.setdefault(stamp_ns, {})
        group[topic] = msg
        out = []
        if len(group) == len(self.topics):
            for stamp in sorted(s for s in self._pending if s <= stamp_ns):
                out.append((stamp, self._pending.pop(stamp)))
            self._released = stamp_ns
        while len(self._pending) > self.max_pending:
            oldest = min(self._pending)
            out.append((oldest, self._pending.pop(oldest)))
            self._released = oldest
        return out

    def flush(self) -> list[tuple[int, dict]]:
        """Release every waiting group (end of a bag)."""
        out = [(stamp, self._pending.pop(stamp)) for stamp in sorted(self._pending)]
        if out:
            self._released = out[-1][0]
        return out

    def reset(self) -> None:
        self._pending.clear()
        self._last.clear()
        self._released = -1
