"""Reading a bag back: its topics, then its messages in log-time order, in one pass.

A closed bag is streamed with rosbags' AnyReader (public API; definitions embedded in the
bag, the Jazzy typestore as fallback). One without `metadata.yaml` (the recorder was
killed), or whose file was cut, is recovered into memory (recovery.py) and said so in
`note`. The player publishes the raw bytes; the offline estimate deserialises them.
"""

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.highlevel import AnyReader

from space_id_bringup.bags.recovery import RawRow, recover
from space_id_bringup.bags.typestore import jazzy_typestore


class BagReadError(Exception):
    """A path that is not a readable bag; the message says why."""


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    log_ns: int
    data: bytes  # CDR as recorded


class BagReader:
    """One bag, complete or recovered: `topics` (name -> type), `counts`, `complete`,
    `note`, and `messages()`. Use as a context manager (a closed bag stays open)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagReadError(f'{self.path}: no such bag')
        self.storage = 'mcap' if (self.path.suffix == '.mcap'
                                  or any(self.path.glob('*.mcap'))) else 'sqlite3'
        self.typestore = jazzy_typestore()
        self._reader: AnyReader | None = None
        self._rows: list[RawRow] | None = None
        self.note = ''
        if (self.path / 'metadata.yaml').is_file():
            try:
                self._reader = AnyReader([self.path], default_typestore=self.typestore)
                self._reader.open()
            except Exception as exc:  # noqa: BLE001 - rosbags raises many types for a cut file
                self._reader = None
                self.note = f'unreadable as a closed bag ({type(exc).__name__}: {exc}); '
        else:
            self.note = 'not closed (no metadata.yaml: the recorder was killed); '
        if self._reader is not None:
            self.topics, self.counts = {}, {}
            for c in self._reader.connections:
                self.topics[c.topic] = c.msgtype
                self.counts[c.topic] = self.counts.get(c.topic, 0) + c.msgcount
        else:
            self._recover()

    def _recover(self) -> None:
        try:
            self._rows = recover(self.path, self.storage)
        except Exception as exc:  # noqa: BLE001 - anything a broken file can raise
            raise BagReadError(f'{self.path}: not a readable bag ({self.note}{exc})') from None
        self.topics, self.counts = {}, {}
        for row in self._rows:
            self.topics.setdefault(row.topic, row.msgtype)
            self.counts[row.topic] = self.counts.get(row.topic, 0) + 1
        last = f' up to log time {self._rows[-1].log_ns / 1e9:.3f} s' if self._rows else ''
        self.note += (f'recovered {len(self._rows)} messages{last} from the {self.storage} '
                      'data written')

    @property
    def complete(self) -> bool:
        return self._reader is not None

    def messages(self, topics: set[str] | None = None, start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[BagMessage]:
        """The messages of `topics` (all if None) with start <= log time < stop."""
        if self._reader is not None:
            connections = [c for c in self._reader.connections
                           if topics is None or c.topic in topics]
            if not connections:  # (an empty list would mean every connection)
                return
            for c, log_ns, raw in self._reader.messages(connections=connections,
                                                        start=start_ns, stop=stop_ns):
                yield BagMessage(c.topic, c.msgtype, log_ns, bytes(raw))
            return
        for row in self._rows:
            if topics is not None and row.topic not in topics:
                continue
            if (start_ns is not None and row.log_ns < start_ns) or \
                    (stop_ns is not None and row.log_ns >= stop_ns):
                continue
            yield BagMessage(row.topic, row.msgtype, row.log_ns, row.data)

    def deserialize(self, message: BagMessage) -> object | None:
        """The message object (attribute access like rclpy's); None for one that does not
        deserialise (a message cut in the middle of a recovered file)."""
        if self._reader is not None:
            return self._reader.deserialize(message.data, message.msgtype)
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except Exception:  # noqa: BLE001 - a message cut in the middle: skip it
            return None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
