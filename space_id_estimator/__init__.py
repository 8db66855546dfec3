"""space_id_estimator: the target's inertia from momentum conservation (docs/estimator.md).

The public API: the estimator and its configuration, the session every consumer drives,
the two-pass offline estimate and the bound. The other modules (rows, information,
regressor, consistency) are its internals.
"""

from space_id_estimator.bound import InformationBound
from space_id_estimator.estimator import (
    Estimate,
    EstimatorConfig,
    MomentumEstimator,
    RowSetup,
    error_bounds,
    preset_config,
)
from space_id_estimator.passes import TwoPassEstimator
from space_id_estimator.session import (
    EstimateReport,
    EstimationSession,
    config_from,
    parameters_for,
    session_from,
)

__all__ = ['Estimate', 'EstimateReport', 'EstimationSession', 'EstimatorConfig',
           'InformationBound', 'MomentumEstimator', 'RowSetup', 'TwoPassEstimator',
           'config_from', 'error_bounds', 'parameters_for', 'preset_config', 'session_from']
