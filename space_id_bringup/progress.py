"""A single self-overwriting progress line on a terminal (nothing when not a terminal)."""

import sys
import time


class Progress:
    """`label: <done> / <total> <unit> <extra>`, redrawn at most five times a second."""

    def __init__(self, total: float, label: str, unit: str = 's', stream=None) -> None:
        self.total, self.label, self.unit = total, label, unit
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self._last = 0.0

    def update(self, done: float, extra: str = '', force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self._last < 0.2 and not force):
            return
        self._last = now
        number = f'{done:6.2f} / {self.total:.2f}' if self.unit == 's' else \
            f'{done:g} / {self.total:g}'
        self.stream.write(f'\r{self.label}: {number} {self.unit} {extra}   ')
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write('\n')
            self.stream.flush()

    def __enter__(self) -> 'Progress':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
