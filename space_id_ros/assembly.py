"""The measurement topics of one stamp, gathered, checked and converted (no ROS).

Messages are grouped by stamp (sync.py) and converted to Measurements (conversions.py);
refused messages are counted by reason and nothing of them reaches a core. The estimator
and controller nodes feed it from their subscriptions (measurement_stream.py); the offline
estimate of a bag feeds it the messages rosbags deserialised.
"""

import time
from collections import Counter
from collections.abc import Callable

from space_id_common.measurements import Measurement
from space_id_ros import contract
from space_id_ros.conversions import (
    MessageError,
    measurement_from_messages,
    stamp_ns,
    wrench_sample_from_messages,
)
from space_id_ros.sync import StampSynchronizer

OVERLOAD_FACTOR = 3.0  # input above this multiple of the nominal rate is reported
BUSY_LIMIT = 0.8  # share of wall time spent in the measurement callbacks

class MeasurementAssembler:
    """Calls `on_measurement(m)` once per complete, valid stamp, in stamp order (no ROS:
    the offline estimate of a bag uses it directly)."""

    def __init__(self, joint_names, period_ns: int,
                 on_measurement: Callable[[Measurement], None], logger=None,
                 on_wrench: Callable | None = None) -> None:
        self.joint_names = tuple(joint_names)
        self.period_ns = period_ns
        self.on_measurement = on_measurement
        # called as on_wrench(stamp_s, base_position, base_orientation, base_wrench) for a
        # stamp that lost its target (or joint) message but kept the base's
        self.on_wrench = on_wrench
        self.partial = 0
        self.sync = StampSynchronizer(contract.MEASUREMENT_TOPICS)
        self.rejected: Counter = Counter()
        self.accepted = 0
        self.last_stamp_ns: int | None = None
        self._logger = logger

    def add(self, topic: str, msg) -> None:
        """One message of `topic` (also the entry point for tests and bag replay)."""
        self._release(self.sync.add(topic, stamp_ns(msg.header), msg))

    def flush(self) -> None:
        """Release what still waits (the end of a bag)."""
        self._release(self.sync.flush())

    def _release(self, groups) -> None:
        for stamp, group in groups:
            if len(group) < len(contract.MEASUREMENT_TOPICS):
                self._partial(stamp, group)
                continue
            try:
                m = measurement_from_messages(stamp // self.period_ns, group, self.joint_names)
            except MessageError as exc:
                self._refuse(exc)
                continue
            self.accepted += 1
            self.last_stamp_ns = stamp
            self.on_measurement(m)

    def _partial(self, stamp: int, group: dict) -> None:
        missing = [t for t in contract.MEASUREMENT_TOPICS if t not in group]
        self.rejected['incomplete'] += 1
        if self.on_wrench is None or contract.BASE_WRENCH not in group:
            return
        try:
            sample = wrench_sample_from_messages(group)
        except MessageError as exc:
            self._refuse(exc)
            return
        self.partial += 1
        self.last_stamp_ns = stamp
        if self._logger is not None:
            self._logger.warn(f'stamp {stamp} ns without {missing}: impulse only',
                              throttle_duration_sec=2.0)
        self.on_wrench(*sample)

    def _refuse(self, exc: MessageError) -> None:
        self.rejected[exc.reason] += 1
        if self._logger is not None:
            self._logger.warn(f'measurement rejected: {exc}', throttle_duration_sec=2.0)

    def counters(self) -> dict[str, int]:
        """Rejections by reason (conversion and synchronisation)."""
        out = Counter(self.rejected)
        out.update(self.sync.rejected)
        return {f'rejected_{k}': v for k, v in sorted(out.items())}


class InputRate:
    """Measurements per wall second and the share of that second spent taking them, over
    whole seconds. Input faster than `limit` times the nominal rate, or a node busy more
    than `busy_limit` of the time (its queues are filling), is an overload."""

    def __init__(self, nominal_hz: float, limit: float = OVERLOAD_FACTOR,
                 busy_limit: float = BUSY_LIMIT) -> None:
        self.nominal_hz, self.limit, self.busy_limit = nominal_hz, limit, busy_limit
        self.rate = 0.0
        self.busy = 0.0
        self.overloaded_seconds = 0
        self._start = time.monotonic()
        self._count = 0
        self._spent = 0.0

    def tick(self) -> None:
        self._count += 1

    def spent(self, seconds: float) -> None:
        self._spent += seconds
        now = time.monotonic()
        if now - self._start >= 1.0:
            elapsed = now - self._start
            self.rate, self.busy = self._count / elapsed, self._spent / elapsed
            self.overloaded_seconds += int(self.overloaded)
            self._start, self._count, self._spent = now, 0, 0.0

    @property
    def overloaded(self) -> bool:
        return self.rate > self.limit * self.nominal_hz or self.busy > self.busy_limit

    def values(self) -> dict:
        return {'input_rate_hz': round(self.rate, 1), 'busy': round(self.busy, 3),
                'overloaded': self.overloaded, 'overloaded_seconds': self.overloaded_seconds}
