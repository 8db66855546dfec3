"""The linearised Cramér-Rao bound of a run's rows: the floor no estimator beats
(docs/estimator.md, Equations, E10).

The rows of every configured source (rows.py), each sample its own, weighted with the
exact inverse covariance of its noise at a given theta (the truth in experiments, the
estimate live): the navigation noise through the regressor (common to the sources, so
their rows are correlated), the robot's own measurement noise, and each source's H walking
from sample to sample with exactly the noise integrated into its impulse. The information
about theta (H marginalised; the scales too, when they are estimated) inverted is the
bound; `error_bounds` turns it into the report's RMS errors.
"""

import numpy as np

from space_id_common.measurements import Reading
from space_id_common.robot import RobotModel
from space_id_estimator.estimator import EstimatorConfig, RowSetup, error_bounds
from space_id_estimator.information import (
    Block,
    NormalEquations,
    block_information,
    row_covariance,
    walk,
    walk_step,
)
from space_id_estimator.rows import carry_left_out

BATCH = 0.5  # s of navigation samples turned into rows at a time


class InformationBound:
    """Accumulates the exact per-sample Fisher information of the rows at `theta`."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig, theta: np.ndarray) -> None:
        setup = RowSetup.of(robot, config)  # the estimator's own
        self.config = config
        self.theta = np.asarray(theta, float)
        self.layout = lay = setup.layout
        self.builder = setup.builder()
        self._floor, self._state_sigma = setup.floor, setup.state_sigma
        self.normal = NormalEquations.zero(lay.n)
        self._pending_walk = np.zeros((lay.s, 6, 6))
        self._pending_broken = np.zeros(lay.s, bool)
        self.samples = 0

    def ingest_reading(self, reading: Reading, in_contact: bool = True) -> None:
        """One sensor's message (the estimator's, without its noise)."""
        self.builder.add_reading(reading, in_contact)
        if reading.sensor != 'target_odom':
            return
        self.samples += 1
        pending = self.builder.pending()
        if len(pending) and pending[-1] - pending[0] >= BATCH and \
                self.builder.ready(pending[-1]):
            self._add_batch(self.builder.rows(pending[-1]))

    def _add_batch(self, rows) -> None:
        if rows is not None:  # None: every sample inside a gap of the robot's streams
            self._add(rows)

    def _add(self, rows) -> None:
        """Every row its own block, weighted exactly at theta, every H walking per row."""
        lay = self.layout
        keep = np.ones(len(rows), bool)
        if self.config.rows == 'contact_only':
            keep = rows.in_contact
            self._pending_walk, self._pending_broken = carry_left_out(
                rows, keep, self._pending_walk, self._pending_broken)
        for i in np.flatnonzero(keep):
            row = rows.part(slice(i, i + 1))
            block = Block(lay, row)
            cov = row_covariance(row.basis[0], row.sigma[0], self.theta, row.state_map[0],
                                 self._state_sigma, self._floor, np.zeros((lay.s, 6, 6)),
                                 self._floor, lay)
            weight = np.linalg.inv(cov)
            self.normal = walk(self.normal, walk_step(row.walk[0], row.broken[0], lay), lay) + \
                block_information(block, 0.5 * (weight + weight.T), lay)

    def _flush(self) -> None:
        pending = self.builder.pending()
        if len(pending) and self.builder.ready(pending[-1]):
            self._add_batch(self.builder.rows(pending[-1]))

    def covariance(self) -> np.ndarray:
        """(10, 10) the bound on the covariance of theta (every row so far; the scales, if
        estimated, marginalised at their nominal value 1)."""
        self._flush()
        lay = self.layout
        static_covariance = np.linalg.pinv(self.normal.a, hermitian=True)[
            :lay.n_static, :lay.n_static]
        x = np.concatenate([self.theta, np.ones(lay.n_scales)])
        return lay.physical(x, static_covariance)[1]

    def bounds(self) -> dict:
        """The RMS errors the bound allows: relative mass, CoM (m), relative Frobenius
        norm of the inertia about the CoM, and the standard deviation of each parameter."""
        covariance = self.covariance()
        return error_bounds(self.theta, covariance)
