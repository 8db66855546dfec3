"""estimator_node: the momentum-conservation estimator on the graph.

Ingests every sensor message (the four measurement topics, keep-all reliable, each at its
own rate and latency) in merge order, so live, replayed and in-process runs see the same
sequence; at the first navigation sample of every `publish_period` s of simulated time it
publishes the estimate on target/inertia
(mass, CoM in `target`, inertia about the CoM), the 10 x 10 covariance of those same
quantities (labelled rows and columns), markers and diagnostics. ~/solve answers with the
current estimate as JSON in the Trigger message and publishes it too; ~/reset forgets
every row.
"""

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Reading
from space_id_common.noise import PRESETS
from space_id_common.parameters import PHYSICAL
from space_id_common.robot import load_robot_model
from space_id_common.scenario import AccuracySpec
from space_id_common.timebase import to_ns
from space_id_estimator.estimator import (
    Estimate,
    EstimatorConfig,
    MomentumEstimator,
    identification,
    preset_config,
)
from space_id_ros import contract
from space_id_ros.conversions import fill_covariance, fill_inertia
from space_id_ros.diagnostics import OK, WARN, diagnostic_array
from space_id_ros.markers import estimate_markers
from space_id_ros.measurement_stream import MeasurementStream
from space_id_ros.node_tools import (
    ManagedNode,
    Param,
    StartupError,
    publish_latest,
    publish_reliably,
    run,
)
from space_id_ros.qos import profile

# the rows (and columns) of target/inertia/covariance, with their units (parameters.py)
COVARIANCE_LABELS = tuple(f'{p.key} [{p.unit}]' for p in PHYSICAL)

PARAMS = (
    Param('rows', 'all', 'row selection: all (free flight + contact); contact_only needs the '
          "controller's phase, which the graph does not carry (docs/graph.md)", choices=('all',)),
    Param('noise', 'nominal', 'noise preset whose sensor sigmas the estimator assumes (a '
          'WrenchStamped and a JointState carry no covariance)', choices=tuple(PRESETS)),
    Param('sources', ['base_wrench'], 'row sources: base_wrench (robot + target, the base '
          'control wrench), joint_effort (the arm alone, its joint efforts), or both'),
    Param('wrench_sigma', [-1.0], 'per-sample noise of the measured base wrench [force N, '
          "torque N m] (a WrenchStamped has no covariance); [-1]: the noise preset's"),
    Param('effort_sigma', [-1.0], 'per-sample noise of the measured joint efforts, N m, one '
          "per joint (a JointState has no covariance); [-1]: the noise preset's"),
    Param('control_dt', 0.005, 'nominal joint_states period, s (the input-overload check)',
          low=1e-6),
    Param('block', EstimatorConfig.block, 's of rows averaged into one block (held at one '
          'momentum; shorter where an impact changes it fast)', low=1e-6),
    Param('publish_period', 1.0, 'simulated seconds between published estimates', low=1e-3),
    Param('accuracy', [0.0], '3-sigma accuracy asked for [mass relative, CoM m, inertia '
          'relative], reported on target/identification with each estimate; [0.0]: none'),
    Param('state_file', '', 'snapshot of the estimator: loaded at start if it exists, written '
          'at shutdown (a restart continues where it stopped); empty: none'),
)


def estimate_json(estimate: Estimate | None, samples: int, last_stamp_ns: int | None) -> str:
    """The estimate as the JSON answer of ~/solve (and for tests and the demo)."""
    out = {'samples': samples, 'last_stamp_ns': last_stamp_ns}
    if estimate is not None:
        out.update({'mass': estimate.mass, 'com': estimate.com.tolist(),
                    'inertia': estimate.inertia_about_com.tolist(),
                    'theta': estimate.theta.tolist(), 'std': estimate.std.tolist(),
                    'condition': estimate.condition, 'converged': estimate.converged,
                    'physical': estimate.physical, 'chi2_dof': estimate.chi2_dof,
                    # the floor of the rows' information at this estimate, and the sensor
                    # scales (measured = acting / scale) when they are estimated
                    'bound': {k: v for k, v in estimate.bound.items() if k != 'std'},
                    'scale': estimate.scale.tolist(), 'scale_std': estimate.scale_std.tolist()})
    return json.dumps(out)


class EstimatorNode(ManagedNode):
    """Thin ROS wrapper around space_id_estimator.MomentumEstimator, a managed node:
    configure builds (or resumes) the estimator, activate lets it take measurements."""

    def __init__(self) -> None:
        self.exit_code = ExitCode.OK
        self.estimator = None
        super().__init__(contract.ESTIMATOR_NODE, PARAMS)

    def _configure(self) -> None:
        self.robot = load_robot_model()
        self.state_file = Path(self.params['state_file']) if self.params['state_file'] \
            else None
        try:
            stated = {key: tuple(self.params[key]) for key in ('wrench_sigma', 'effort_sigma')
                      if list(self.params[key]) != [-1.0]}
            config = preset_config(self.params['noise'], tuple(self.params['sources']),
                                   self.params['rows'], block=self.params['block'], **stated)
            if self.state_file is not None and self.state_file.is_file():
                self.estimator = MomentumEstimator.load(self.state_file, self.robot)
                if self.estimator.config != config:
                    raise ValueError(f'{self.state_file}: the snapshot was made with '
                                     f'{self.estimator.config}, not {config}')
                self.get_logger().info(
                    f'resumed from {self.state_file}: {self.estimator.samples} samples, '
                    f't = {self.estimator.stamp:.3f} s')
            else:
                self.estimator = MomentumEstimator(self.robot, config)
        except (ValueError, OSError, EOFError) as exc:
            raise StartupError(str(exc)) from None
        self.accuracy = _accuracy(self.params['accuracy'])
        self.stale = 0
        self.numerical_failures = 0
        self.unacknowledged = 0  # estimates a reader did not acknowledge in time
        self.period_ns = to_ns(self.params['control_dt'])
        self.publish_ns = to_ns(self.params['publish_period'])
        self._next_publish_ns: int | None = None
        self._target: Reading | None = None  # the last navigation sample (markers)
        self.inertia_pub = self.create_publisher(InertiaStamped, contract.INERTIA,
                                                 profile(contract.ESTIMATE_QOS))
        self.covariance_pub = self.create_publisher(Float64MultiArray,
                                                    contract.INERTIA_COVARIANCE,
                                                    profile(contract.ESTIMATE_QOS))
        self.marker_pub = self.create_publisher(MarkerArray, contract.ESTIMATE_MARKERS,
                                                profile(contract.ESTIMATE_QOS))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.identification_pub = self.create_publisher(DiagnosticArray,
                                                        contract.IDENTIFICATION,
                                                        profile(contract.MEASUREMENT_QOS))
        self.stream = MeasurementStream(self, self.robot.joint_names, 1e9 / self.period_ns,
                                        self._on_reading)
        self.create_service(Trigger, contract.SOLVE_SERVICE, self._on_solve)
        self.create_service(Trigger, contract.RESET_SERVICE, self._on_reset)
        self.get_logger().info('estimator ready')

    def _on_reading(self, reading: Reading) -> None:
        if not self.take():
            return
        try:
            self.estimator.ingest_reading(reading)
        except ValueError:  # not after the last sample (e.g. replayed after a resume)
            self.stale += 1
            return
        ns = reading.stamp_ns
        if self._next_publish_ns is None:
            self._next_publish_ns = ns + self.publish_ns
        if reading.sensor != 'target_odom':
            return
        self._target = reading  # estimates change at navigation samples (their rows)
        if ns >= self._next_publish_ns:
            self._next_publish_ns += self.publish_ns
            self.publish(ns)

    def close(self) -> None:
        """Write the snapshot at shutdown (SIGINT, SIGTERM), if one is configured."""
        if self.estimator is not None and self.state_file is not None:
            self.estimator.save(self.state_file)
            self.get_logger().info(f'snapshot written to {self.state_file} '
                                   f'({self.estimator.samples} samples)')

    def publish(self, ns: int) -> None:
        """Solve and publish the estimate, its covariance, markers, the progress against the
        accuracy asked for and diagnostics; a numerical failure of one solve is counted,
        never fatal (the rows are kept), and reported as not identified."""
        try:
            estimate = self.estimator.solve()
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            self.numerical_failures += 1
            self.get_logger().error(f'solve at {ns / 1e9:.3f} s failed: {exc}',
                                    throttle_duration_sec=5.0)
            estimate = None
        self._publish_identification(ns, estimate)
        self._publish(ns, estimate)

    def _publish_identification(self, ns: int, estimate: Estimate | None) -> None:
        progress = identification(estimate, self.accuracy)
        values = {'reached': progress['reached'], 'samples': self.estimator.samples,
                  'next_ns': self._next_publish_ns}
        for group, value in (progress['three_sigma'] or {}).items():
            values[f'three_sigma_{group}'] = value
        if self.accuracy is not None:
            values.update({f'asked_{k}': getattr(self.accuracy, k)
                           for k in ('mass', 'com', 'inertia')})
        message = 'identified' if progress['reached'] else 'identifying'
        publish_reliably(self.identification_pub, diagnostic_array(
            ns, self.get_fully_qualified_name(), 'space_id_estimator', OK, message, values))

    def _publish(self, ns: int, estimate: Estimate | None) -> None:
        if estimate is not None:
            inertia = InertiaStamped()
            fill_inertia(inertia, ns, estimate.mass, estimate.com, estimate.inertia_about_com)
            acked = publish_latest(self.inertia_pub, inertia)
            covariance = Float64MultiArray()
            # of what target/inertia publishes: mass, CoM, inertia about the CoM, labelled
            fill_covariance(covariance, estimate.parameters_covariance, MultiArrayDimension,
                            COVARIANCE_LABELS)
            acked &= publish_latest(self.covariance_pub, covariance)
            t = self._target
            pose = pin.XYZQUATToSE3(np.concatenate([t.target_position, t.target_orientation]))
            acked &= publish_latest(self.marker_pub, estimate_markers(
                ns, pose, estimate.mass, estimate.com, estimate.inertia_about_com))
            self.unacknowledged += not acked
        self._publish_diagnostics(ns, estimate)

    def _publish_diagnostics(self, ns: int, estimate: Estimate | None) -> None:
        e = self.estimator
        values = {'samples': e.samples, 'rows': e.rows, 'blocks': e.blocks, 'gaps': e.gaps,
                  'waiting_in_merge': self.stream.merger.pending, 'rejected_stale': self.stale,
                  'samples_in_gaps': e.builder.dropped,
                  'numerical_failures': self.numerical_failures,
                  'unacknowledged_estimates': self.unacknowledged,
                  'active': self.active, 'inactive_measurements': self.inactive_inputs,
                  **self.stream.counters()}
        if estimate is not None:
            bound = estimate.bound
            values.update({'condition': estimate.condition, 'converged': estimate.converged,
                           'physical': estimate.physical, 'chi2_dof': estimate.chi2_dof,
                           'mass': estimate.mass, 'mass_std': float(estimate.std[0]),
                           'bound_mass_rel': bound['mass_rel'], 'bound_com_m': bound['com_m'],
                           'bound_inertia_rel': bound['inertia_rel_fro']})
            for source, scale in zip(e.config.sources, estimate.scale, strict=False):
                values[f'scale_{source}'] = float(scale)
        converged = estimate is not None and estimate.converged
        level = OK if converged and not self.stream.input.overloaded else WARN
        message = 'converged' if converged else 'not converged'
        if self.stream.input.overloaded:
            message += f', input overload ({self.stream.input.rate:.0f} Hz)'
        self.diag_pub.publish(diagnostic_array(ns, self.get_fully_qualified_name(),
                                               'space_id_estimator', level, message, values))

    def _on_solve(self, request, response):
        try:
            estimate = self.estimator.solve()
        except (np.linalg.LinAlgError, ValueError) as exc:
            response.success, response.message = False, json.dumps({'error': str(exc)})
            return response
        if estimate is not None and self._target is not None:  # asked for, and published
            self._publish(self.stream.last_stamp_ns, estimate)
        response.success = estimate is not None
        response.message = estimate_json(estimate, self.estimator.samples,
                                         self.stream.last_stamp_ns)
        return response

    def _on_reset(self, request, response):
        self.estimator.reset()
        self.stream.reset()
        self._next_publish_ns = None
        response.success = True
        response.message = 'estimator reset'
        return response


def _accuracy(values: list[float]) -> AccuracySpec | None:
    """The `accuracy` parameter: [0.0] for none, else three positive numbers."""
    values = [float(v) for v in values]
    if values == [0.0]:
        return None
    if len(values) != 3 or not all(np.isfinite(v) and v > 0 for v in values):
        raise StartupError(f'accuracy: must be [0.0] or three numbers > 0 [mass relative, '
                           f'CoM m, inertia relative] (got {values})')
    return AccuracySpec(*values)


def main(args: list[str] | None = None) -> int:
    return run(EstimatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
