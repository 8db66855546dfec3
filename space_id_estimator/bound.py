"""The linearised Cramér-Rao bound of a run's rows: the floor no estimator beats.

The rows of every configured source (rows.py), each sample its own, weighted with the
exact inverse covariance of its noise at a given theta (the truth in experiments, the
estimate live): the navigation noise through the regressor (common to the sources, so
their rows are correlated), the robot's own measurement noise, and each source's H walking
from sample to sample with exactly the noise integrated into its impulse. The information
about theta (H marginalised; the scales too, when they are estimated) inverted is the
bound; `error_bounds` turns it into the report's RMS errors.
"""

import numpy as np

from space_id_common.measurements import Measurement
from space_id_common.robot import RobotModel
from space_id_estimator.estimator import EstimatorConfig, error_bounds
from space_id_estimator.information import (
    N_THETA,
    Block,
    Layout,
    block_information,
    features,
    row_covariance,
    walk,
)
from space_id_estimator.rows import RowBuilder


class InformationBound:
    """Accumulates the exact per-sample Fisher information of the rows at `theta`."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig, theta: np.ndarray) -> None:
        config.check()
        self.config = config
        self.theta = np.asarray(theta, float)
        self.layout = lay = Layout(len(config.sources))
        force, torque = config.wrench_sigma
        self.builder = RowBuilder(robot, config.sources, np.repeat([force, torque], 3),
                                  np.asarray(config.effort_sigma, float), config.max_gap)
        lin, ang = config.row_floor
        self._floor = np.diag([lin**2] * 3 + [ang**2] * 3)
        self._state_sigma = np.asarray(config.state_sigma, float)
        self.a = np.zeros((lay.n, lay.n))
        self.g = np.zeros(lay.n)
        self.yy = 0.0
        self._pending_walk = np.zeros((lay.s, 6, 6))
        self._pending_broken = np.zeros(lay.s, bool)
        self.samples = 0

    def ingest(self, m: Measurement, in_contact: bool = True) -> None:
        lay = self.layout
        sample = self.builder.add(m, in_contact)
        self.samples += 1
        walk_cov = sample.walk + self._pending_walk
        broken = sample.broken | self._pending_broken
        if self.config.rows == 'contact_only' and not in_contact:
            self._pending_walk, self._pending_broken = walk_cov, broken
            return
        self._pending_walk = np.zeros_like(self._pending_walk)
        self._pending_broken = np.zeros_like(self._pending_broken)
        block = Block(lay, sample)
        block.add(features(sample, lay), sample)
        cov = row_covariance(sample.basis, sample.sigma, self.theta, sample.state_map,
                             self._state_sigma, self._floor, np.zeros((lay.s, 6, 6)),
                             self._floor, lay)
        weight = np.linalg.inv(cov)
        self.a, self.g, self.yy = walk(self.a, self.g, self.yy, walk_cov, broken, lay)
        a, g, yy = block_information(block, 0.5 * (weight + weight.T), lay)
        self.a, self.g, self.yy = self.a + a, self.g + g, self.yy + yy

    def ingest_wrench(self, *sample) -> None:
        self.builder.add_wrench(*sample)
        self.samples += 1

    def covariance(self) -> np.ndarray:
        """(10, 10) the bound on the covariance of theta."""
        lay = self.layout
        keep = (np.arange(lay.n) if self.config.estimate_scale
                else np.setdiff1d(np.arange(lay.n), [lay.scale(i) for i in range(lay.s)]))
        a = self.a[np.ix_(keep, keep)]
        covariance = np.linalg.pinv(a, hermitian=True)
        return covariance[:N_THETA, :N_THETA]

    def bounds(self) -> dict:
        """The RMS errors the bound allows: relative mass, CoM (m), relative Frobenius
        norm of the inertia about the CoM, and the standard deviation of each parameter."""
        covariance = self.covariance()
        return error_bounds(self.theta, covariance)
