"""space_id_estimator: the target's inertia from momentum conservation (docs/estimator.md).

The public API: the estimators (the momentum rows', the motion model's) and their
configuration, the session every consumer drives, the two-pass offline estimate and the
bounds. The other modules (rows, information,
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
from space_id_estimator.motion import MotionBound, MotionEstimator
from space_id_estimator.passes import TwoPassEstimator
from space_id_estimator.session import (
    EstimateReport,
    EstimationSession,
    bound_of,
    config_from,
    estimator_of,
    parameters_for,
    session_from,
)

__all__ = ['Estimate', 'EstimateReport', 'EstimationSession', 'EstimatorConfig',
           'InformationBound', 'MomentumEstimator', 'MotionBound', 'MotionEstimator',
           'RowSetup', 'TwoPassEstimator', 'bound_of', 'config_from', 'error_bounds',
           'estimator_of', 'parameters_for', 'preset_config', 'session_from']
