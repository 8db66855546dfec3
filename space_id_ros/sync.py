"""Exact-stamp synchronisation of several topics (message_filters is not available here).

Messages are grouped by stamp and released strictly in increasing stamp order: the oldest
waiting group as soon as every topic has delivered for it, or, incomplete, as soon as
every topic it lacks has delivered a later stamp (each topic arrives in order, so the
missing message will not come), or when more than `max_pending` groups wait. The topics
are separate readers, so one may run well behind the others (a bag replayed at full speed):
waiting for it costs only delay; and a message really lost on one topic does not hide the
others of its stamp (the estimator still needs that step's base wrench). A message older than or
equal to the last one of its topic is refused (duplicate or out of order), one for a
stamp already released is refused as stale, and at most `max_pending` groups wait:
memory stays bounded under any input.
"""

from collections import Counter


class StampSynchronizer:
    """Collects messages per (stamp, topic); returns the groups it releases."""

    def __init__(self, topics: tuple[str, ...], max_pending: int = 5000) -> None:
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
        self._pending.setdefault(stamp_ns, {})[topic] = msg
        out = []
        while self._pending:
            oldest = min(self._pending)
            group = self._pending[oldest]
            if len(group) < len(self.topics) and len(self._pending) <= self.max_pending:
                if any(self._last.get(t, -1) <= oldest for t in self.topics if t not in group):
                    break  # a topic it lacks may still deliver it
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
