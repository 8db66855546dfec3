"""Two passes over a recorded run: the offline estimate.

Live, the rows of the first seconds are weighted with estimates that are still poor and
leave the re-weighted window with those weights. Offline the whole run is at hand: the
second pass weighs every row, from the first, at the first pass's final estimate
(`MomentumEstimator.hold_weights`). Memory grows with the run (every sample is kept), so
this is for bags and experiments, not for the node.
"""

from space_id_common.measurements import Measurement, Reading, readings_of
from space_id_common.robot import RobotModel
from space_id_estimator.estimator import Estimate, EstimatorConfig, MomentumEstimator


class TwoPassEstimator:
    """The live estimator, and every sample kept for a second pass (`final`)."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig) -> None:
        self.robot = robot
        self.config = config
        self.live = MomentumEstimator(robot, config)
        self._calls: list[tuple] = []

    @property
    def samples(self) -> int:
        return self.live.samples

    @property
    def noise_from(self):
        """Whose noise the navigation samples were weighed by (the first pass's count)."""
        return self.live.noise_from

    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        for reading in readings_of(m):
            self.ingest_reading(reading, in_contact)

    def ingest_reading(self, reading: Reading, in_contact: bool = True) -> None:
        self.live.ingest_reading(reading, in_contact)  # raises (keeps nothing) if refused
        self._calls.append((reading, in_contact))

    def solve(self) -> Estimate | None:
        """The live (first-pass) estimate."""
        return self.live.solve()

    def final(self) -> Estimate | None:
        """The second pass's estimate (the first's when it has none to weigh with)."""
        first = self.live.solve()
        if first is None or not first.physical:
            return first
        second = MomentumEstimator(self.robot, self.config)
        second.hold_weights(first.theta)
        for reading, in_contact in self._calls:
            second.ingest_reading(reading, in_contact)
        return second.solve()
