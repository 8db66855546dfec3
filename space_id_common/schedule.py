"""When each sensor samples and when its messages are published (no ROS).

Sensor `s` samples at the multiples of its period and publishes each sample at the first
control step at or after `stamp + latency` (the sim publishes between control periods).
Everyone on the graph knows the scenario, so everyone can tell from a stamp alone what has
been published by a step: the controller knows when it has all it will get for a step, and
when the estimator's report of a stamp can exist. All in integer nanoseconds.
"""

from dataclasses import dataclass

from space_id_common.scenario import Scenario
from space_id_common.timebase import to_ns


@dataclass(frozen=True)
class Stream:
    """One sensor's sampling period and latency, ns."""

    period_ns: int
    latency_ns: int


class SensorSchedule:
    """The sampling and publishing times of every sensor of a scenario (its streams: the
    robot's and its one navigation sensor)."""

    def __init__(self, scenario: Scenario) -> None:
        self.control_ns = to_ns(scenario.control_dt)
        self.physics_ns = to_ns(scenario.physics_dt)
        self.navigation = scenario.navigation  # target_odom, or target_pose (pose only)
        self.sensors = scenario.streams
        self.streams = {name: Stream(to_ns(1.0 / scenario.sensor(name).rate),
                                     to_ns(scenario.sensor(name).latency))
                        for name in self.sensors}
        # every sensor samples at every control step (the default streams): the simulator
        # asks at every step which do, and the answer is then always the same
        self._every_step = all(s.period_ns == self.control_ns for s in self.streams.values())

    @property
    def is_lockstep_default(self) -> bool:
        """Every sensor samples at every control step and publishes at once (every topic
        then shares every stamp)."""
        return self._every_step and all(s.latency_ns == 0 for s in self.streams.values())

    def samples_between(self, sensor: str, start_ns: int, end_ns: int) -> range:
        """The sample stamps of `sensor` in (start_ns, end_ns]."""
        period = self.streams[sensor].period_ns
        first = (start_ns // period + 1) * period
        return range(first, end_ns + 1, period)

    def samples_at(self, stamp_ns: int) -> tuple[str, ...]:
        """The sensors that sample at `stamp_ns` (in SENSORS order)."""
        if self._every_step and stamp_ns % self.control_ns == 0:
            return self.sensors
        return tuple(name for name, s in self.streams.items() if stamp_ns % s.period_ns == 0)

    def instants_between(self, start_ns: int, end_ns: int) -> list[int]:
        """The stamps in (start_ns, end_ns] at which some sensor samples, in order."""
        if self._every_step and end_ns - start_ns == self.control_ns and \
                end_ns % self.control_ns == 0:
            return [end_ns]
        return sorted({stamp for name in self.streams
                       for stamp in self.samples_between(name, start_ns, end_ns)})

    def publish_ns(self, sensor: str, stamp_ns: int) -> int:
        """The control step at which the sample stamped `stamp_ns` is published."""
        due = stamp_ns + self.streams[sensor].latency_ns
        return -(-due // self.control_ns) * self.control_ns

    def first_sample_from(self, sensor: str, stamp_ns: int) -> int:
        """The first sample stamp of `sensor` at or after `stamp_ns`."""
        period = self.streams[sensor].period_ns
        return -(-stamp_ns // period) * period

    def complete_until(self, sensor: str, last_ns: int | None) -> int:
        """The last control step whose messages of `sensor` have all been received when the
        latest received is stamped `last_ns` (None: none yet): the step before the next
        sample's publication."""
        following = 0 if last_ns is None else last_ns + self.streams[sensor].period_ns
        return self.publish_ns(sensor, following) - self.control_ns

    def available_ns(self, stamp_ns: int, sensors=None) -> int:
        """The control step from which every one of `sensors` (None: every stream) has
        published a sample stamped at or after `stamp_ns`: when a stamp-ordered merge of
        them (merge.py) can release it, and so when the estimator's report of that stamp can
        exist."""
        return max(self.publish_ns(s, self.first_sample_from(s, stamp_ns))
                   for s in (self.sensors if sensors is None else sensors))

    def report_ns(self, stamp_ns: int) -> int:
        """The control step at which the estimator, fed in merge order, solves its estimate
        of `stamp_ns`: it does so at its first navigation sample from that stamp on."""
        return self.available_ns(self.first_sample_from(self.navigation, stamp_ns))


__all__ = ['SensorSchedule', 'Stream']
