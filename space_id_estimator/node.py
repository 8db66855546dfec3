"""estimator_node: the momentum-conservation estimator on the graph.

Ingests every sensor message (the four measurement topics, keep-all reliable, each at its
own rate and latency) into one estimation session (session.py: the merge, the stale and
duplicate rules and the schedule of estimates that the in-process loop and the offline
estimate use too). At each estimate of the schedule, and once more when the stream ends (no
message for `final_after` wall seconds, or a deactivation), it publishes target/inertia
(mass, CoM in `target`, inertia about the CoM), the 10 x 10 covariance of those same
quantities (in InertiaStamped's field order, each axis labelled, paired with its estimate by
the stamp in its layout), markers, the progress on target/identification and
diagnostics. ~/solve answers with the current estimate as JSON in the Trigger message and
publishes it too; ~/reset forgets every row. The measurement subscriptions live on a reader
node of their own (`estimator_measurements`, reader_thread.py) spun on its own thread, so
the services, the parameters and the lifecycle transitions answer while measurements
queue.
"""

import json
import threading
from pathlib import Path

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from space_id_common.exit_codes import ExitCode
from space_id_common.measurements import Reading
from space_id_common.noise import PRESETS
from space_id_common.parameters import INERTIA_FIELD_INDEX, INERTIA_FIELDS
from space_id_common.paths import check_writable
from space_id_common.robot import robot_from_urdf
from space_id_common.scenario import NAVIGATION_SENSORS
from space_id_common.status import IdentificationReport
from space_id_estimator.estimator import MODELS, Estimate, MomentumEstimator
from space_id_estimator.motion import MotionEstimator
from space_id_estimator.session import (
    DEFAULTS,
    EstimateReport,
    config_from,
    session_from,
    stated_joints,
)
from space_id_ros import contract
from space_id_ros.conversions import fill_covariance, fill_inertia
from space_id_ros.diagnostics import OK, WARN, diagnostic_array
from space_id_ros.markers import estimate_markers
from space_id_ros.measurement_stream import MeasurementStream
from space_id_ros.node_tools import (
    FRAME_PARAMS,
    STEADY,
    ManagedNode,
    Param,
    StartupError,
    frames_from,
    run,
)
from space_id_ros.qos import profile
from space_id_ros.reader_thread import ReaderThread

# what the services and diagnostics say before the robot came (configured, no robot yet)
WAITING = f'waiting for the robot on {contract.ROBOT_DESCRIPTION}'
# the rows (and columns) of target/inertia/covariance: target/inertia's fields, in their order
COVARIANCE_LABELS = INERTIA_FIELDS

PARAMS = (
    Param('rows', DEFAULTS['rows'], 'row selection: all (free flight + contact); contact_only '
          "needs the controller's phase, which the graph does not carry (docs/graph.md)",
          choices=('all',)),
    Param('noise', DEFAULTS['noise'], 'noise preset whose sensor sigmas the estimator assumes '
          '(a WrenchStamped and a JointState carry no covariance)', choices=tuple(PRESETS)),
    Param('sources', DEFAULTS['sources'], 'row sources: base_wrench (robot + target, the '
          'base control wrench), joint_effort (the arm alone, its joint efforts), or both'),
    Param('wrench_sigma', DEFAULTS['wrench_sigma'], 'per-sample noise of the measured base '
          "wrench [force N, torque N m] (a WrenchStamped has no covariance); [-1]: the noise "
          "preset's"),
    Param('effort_sigma', DEFAULTS['effort_sigma'], 'per-sample noise of the measured joint '
          "efforts, N m, one per joint (a JointState has no covariance); [-1]: the noise "
          "preset's"),
    Param('state_sigma', DEFAULTS['state_sigma'], "per-sample noise of the robot's own "
          'state: base position (3, m), base linear (3, m/s) and angular (3, rad/s) velocity, '
          "then one joint rate (rad/s) per joint; [-1]: the noise preset's"),
    Param('navigation', DEFAULTS['navigation'], "the target's relative navigation: "
          'target_odom (nav_msgs/Odometry on target/odom, pose and twist) or target_pose '
          '(geometry_msgs/PoseWithCovarianceStamped on target/pose, pose only)',
          choices=NAVIGATION_SENSORS),
    Param('model', DEFAULTS['model'], 'momentum (rows of the measured twist), motion (the '
          "target's motion fitted to the poses jointly with the inertia; the twist, if any, "
          'one more measurement), or auto: motion for target_pose, momentum otherwise',
          choices=('auto', *MODELS)),
    Param('window', DEFAULTS['window'], 's of the latest samples re-weighted (momentum) or '
          'refitted before they are marginalised (motion)', low=1e-3),
    Param('control_dt', 0.005, 'nominal joint_states period, s (the input-overload check)',
          low=1e-6),
    Param('block', DEFAULTS['block'], 's of rows averaged into one block (held at one '
          'momentum; shorter where an impact changes it fast)', low=1e-6),
    Param('publish_period', DEFAULTS['publish_period'], 'simulated seconds between '
          'published estimates', low=1e-3),
    Param('final_after', 1.0, 'wall seconds without a measurement that end a stream: the '
          'estimate of everything taken is published then (end of a bag, of a run)',
          low=0.01),
    Param('accuracy', DEFAULTS['accuracy'], '3-sigma accuracy asked for [mass relative, CoM '
          'm, inertia relative], reported on target/identification with each estimate; '
          '[0.0]: none'),
    Param('diagnostics_period', 1.0, 'wall seconds between diagnostics (with each estimate '
          'too)', low=0.01),
    *FRAME_PARAMS,
    Param('robot_description', '', "the robot's URDF (XML); empty: the latched "
          'robot_description topic, as robot_state_publisher publishes it'),
    Param('contact_link', contract.TOOL_FRAME, 'the link of the robot that touches the '
          'target (its Jacobian resolves the contact wrench for joint-effort rows)'),
    Param('state_file', '', 'snapshot of the estimator: loaded at start if it exists, written '
          'at shutdown (a restart continues where it stopped); empty: none'),
)


def estimate_json(estimate: Estimate | None, samples: int, last_stamp_ns: int | None,
                  received: dict | None = None, navigation_noise: dict | None = None) -> str:
    """The estimate as the JSON answer of ~/solve (and for tests and the demo), with the
    valid messages received by topic and whose noise the navigation was weighed by."""
    out = {'samples': samples, 'last_stamp_ns': last_stamp_ns, 'received': received or {},
           'navigation_noise': navigation_noise or {}}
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
    """Thin ROS wrapper around space_id_estimator's EstimationSession, a managed node:
    configure builds (or resumes) the estimator, activate lets it take measurements."""

    NODE_NAME = contract.ESTIMATOR_NODE

    def __init__(self, **kwargs) -> None:
        """`kwargs`: rclpy Node's (node_name, namespace, parameter_overrides, context, ...),
        so the node composes into a process of the user's."""
        self.exit_code = ExitCode.OK
        self.session = None
        self.waiting = False
        # the measurement callbacks run on their reader's thread, the services, parameters
        # and the end-of-stream timer on the node's own: the session is touched under this
        # lock only
        self._lock = threading.Lock()
        self._reader: ReaderThread | None = None
        super().__init__(self.NODE_NAME, PARAMS, **kwargs)

    def _configure(self) -> None:
        self.robot = self.session = self.stream = None
        self.description_rejected = 0
        self.waiting = True  # for the robot
        self.state_file = Path(self.params['state_file']) if self.params['state_file'] \
            else None
        try:
            if self.state_file is not None:
                check_writable('state_file', self.state_file, exists_ok=True)
            # checked now for the joints they state (against the robot once it is known)
            config_from(self.params, stated_joints(self.params) or 6)
        except (ValueError, OSError) as exc:
            raise StartupError(str(exc)) from None
        self.unpublished = False  # readings taken since the last estimate published
        self._quiet_since: float | None = None
        self.period_ns = round(self.params['control_dt'] * 1e9)
        estimates = profile(contract.ESTIMATE_QOS)
        self.inertia_pub = self.create_publisher(InertiaStamped, contract.INERTIA, estimates)
        self.covariance_pub = self.create_publisher(Float64MultiArray,
                                                    contract.INERTIA_COVARIANCE, estimates)
        self.marker_pub = self.create_publisher(MarkerArray, contract.ESTIMATE_MARKERS,
                                                estimates)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              profile(contract.DIAGNOSTICS_QOS))
        self.identification_pub = self.create_publisher(DiagnosticArray,
                                                        contract.IDENTIFICATION, estimates)
        self.create_service(Trigger, contract.SOLVE_SERVICE, self._on_solve)
        self.create_service(Trigger, contract.RESET_SERVICE, self._on_reset)
        self.create_timer(0.1, self._on_quiet, clock=STEADY)
        # diagnostics from the start, not only with estimates: a refused stream (or a robot
        # still awaited) shows before any estimate could
        self._estimate: Estimate | None = None  # the last one published
        self.create_timer(self.params['diagnostics_period'], self._on_diagnostics,
                          clock=STEADY)
        if self.params['robot_description']:
            try:
                self._build(self.params['robot_description'], 'robot_description parameter')
            except (ValueError, OSError, EOFError) as exc:
                raise StartupError(str(exc)) from None
        else:
            topic = self.create_subscription(String, contract.ROBOT_DESCRIPTION,
                                             self._on_description,
                                             profile(contract.LATCHED_QOS))
            self.get_logger().info(f'waiting for the robot on {topic.topic_name}')

    def _on_description(self, msg: String) -> None:
        """The robot from the latched topic: the estimator is built on the first usable one
        (a later one is ignored, a bad one counted and logged, the node keeps waiting)."""
        with self._lock:
            if self.session is not None:
                if msg.data != self._description:
                    self.get_logger().warn('a new robot_description while estimating: '
                                           'ignored (reconfigure the node to take it)')
                return
            try:
                self._build(msg.data, f'{contract.ROBOT_DESCRIPTION} topic')
            except (ValueError, OSError, EOFError) as exc:
                self.description_rejected += 1
                self.get_logger().error(str(exc))

    def _build(self, description: str, source: str) -> None:
        """The robot, the session and the measurement readers (ValueError naming what is
        wrong with the robot or a parameter)."""
        params = self.params
        self.robot = robot_from_urdf(
            description, params['contact_link'] if 'joint_effort' in params['sources'] else None,
            source)
        config = config_from(params, len(self.robot.joint_names))
        estimator = None
        if self.state_file is not None and self.state_file.is_file():
            kind = MotionEstimator if config.model == 'motion' else MomentumEstimator
            estimator = kind.load(self.state_file, self.robot)
            if estimator.config != config:
                raise ValueError(f'{self.state_file}: the snapshot was made with '
                                 f'{estimator.config}, not {config}')
            self.get_logger().info(f'resumed from {self.state_file}: {estimator.samples} '
                                   f'samples, t = {estimator.stamp:.3f} s')
        session = session_from(self.robot, params, estimator)
        # the measurements on a reader node of their own, spun on its own thread: the
        # services and parameters answer while they queue (reader_thread.py)
        reader = ReaderThread(self)
        self.stream = MeasurementStream(reader.node, self.robot.joint_names,
                                        1e9 / self.period_ns, self._on_reading,
                                        session.refusal,
                                        require_effort='joint_effort' in config.sources,
                                        topics=[contract.SENSOR_TOPICS[s]
                                                for s in session.sensors],
                                        frames=frames_from(params))
        self._reader, self.session, self._description = reader, session, description
        self.waiting = False
        reader.start()
        self.get_logger().info(f'estimator ready: sources {", ".join(config.sources)}; '
                               f'robot from the {source}, joints '
                               f'{list(self.robot.joint_names)}')

    def _on_reading(self, reading: Reading) -> None:
        if not self.take():
            return
        with self._lock:
            if self.session is None:  # cleaned up while this one waited
                return
            self._quiet_since = None
            self.unpublished = True
            for report in self.session.add(reading):
                self._publish(report)

    def _on_quiet(self) -> None:
        """The end of a stream: no measurement for `final_after` wall seconds after some
        came. The estimate of everything taken is published (once)."""
        with self._lock:
            if not self.unpublished or self.session is None:
                return
            now = STEADY.now().nanoseconds / 1e9
            if self._quiet_since is None:
                self._quiet_since = now
            elif now - self._quiet_since >= self.params['final_after']:
                self._publish_final()

    def _on_diagnostics(self) -> None:
        with self._lock:
            if self.session is not None:
                self._publish_diagnostics(self.session.last_stamp_ns or 0, self._estimate)
            else:
                self.diag_pub.publish(diagnostic_array(
                    0, self.get_fully_qualified_name(), 'space_id_estimator', WARN, WAITING,
                    {'active': self.active, 'inactive_measurements': self.inactive_inputs,
                     'rejected_robot_description': self.description_rejected}))

    def _publish_final(self) -> None:
        report = self.session.final()
        if report is not None:
            self._publish(report)
        self.unpublished = False

    def on_deactivate(self, state):
        """The stream ends here: its final estimate is published, then nothing more."""
        with self._lock:
            if self.session is not None and self.unpublished:
                self._publish_final()
        return super().on_deactivate(state)

    def _teardown(self) -> None:
        """Stop taking measurements (the reader node and its thread go), write the
        snapshot if one is configured, and forget the session (cleanup, shutdown, exit)."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None
        self.waiting = False
        if self.session is not None and self.state_file is not None:
            self.session.estimator.save(self.state_file)
            self.get_logger().info(f'snapshot written to {self.state_file} '
                                   f'({self.session.samples} samples)')
        self.session = None

    def close(self) -> None:
        """At the process's end (SIGINT, SIGTERM): as a cleanup."""
        self._teardown()

    def _publish(self, report: EstimateReport) -> None:
        """Publish a report: the estimate, its covariance, markers, the progress against the
        accuracy asked for and diagnostics (a failed solve is logged and reported as not
        identified)."""
        if report.failure:
            self.get_logger().error(f'solve at {report.stamp_ns / 1e9:.3f} s failed: '
                                    f'{report.failure}', throttle_duration_sec=5.0)
        self.unpublished = False
        self._publish_identification(report)
        self._publish_estimate(report.stamp_ns, report.estimate)
        self._publish_diagnostics(report.stamp_ns, report.estimate)

    def _publish_identification(self, report: EstimateReport) -> None:
        accuracy = self.session.accuracy
        record = IdentificationReport(
            report.reached, self.session.samples, report.next_ns,
            dict(report.three_sigma or {}),
            {k: getattr(accuracy, k) for k in ('mass', 'com', 'inertia')} if accuracy else {})
        message = 'identified' if report.reached else 'identifying'
        self.identification_pub.publish(diagnostic_array(
            report.stamp_ns, self.get_fully_qualified_name(), 'space_id_estimator', OK,
            message, record.to_values()))

    def _publish_estimate(self, ns: int, estimate: Estimate | None) -> None:
        if estimate is None:
            return
        inertia = InertiaStamped()
        fill_inertia(inertia, ns, estimate.mass, estimate.com, estimate.inertia_about_com,
                     self.params['target_frame'])
        self.inertia_pub.publish(inertia)
        covariance = Float64MultiArray()
        # of what target/inertia publishes, in its fields' order, with its stamp
        order = INERTIA_FIELD_INDEX
        fill_covariance(covariance, estimate.parameters_covariance[np.ix_(order, order)],
                        MultiArrayDimension, COVARIANCE_LABELS, ns)
        self.covariance_pub.publish(covariance)
        t = self.session.last_navigation
        if t is not None:
            pose = pin.XYZQUATToSE3(np.concatenate([t.target_position, t.target_orientation]))
            self.marker_pub.publish(estimate_markers(
                ns, pose, estimate.mass, estimate.com, estimate.inertia_about_com,
                self.params['world_frame']))

    def _publish_diagnostics(self, ns: int, estimate: Estimate | None) -> None:
        self._estimate = estimate if estimate is not None else self._estimate
        estimate = self._estimate
        e = self.session.estimator
        rejected = dict(self.stream.rejected)
        for reason, count in self.session.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + count
        values = {'samples': e.samples, 'rows': e.rows, 'blocks': e.blocks, 'gaps': e.gaps,
                  'waiting_in_merge': self.session.pending,
                  'samples_in_gaps': e.builder.dropped,
                  'numerical_failures': self.session.numerical_failures,
                  'active': self.active, 'inactive_measurements': self.inactive_inputs,
                  **{f'received_{k}': v for k, v in sorted(self.stream.received.items())},
                  # whose noise the navigation samples were weighed by: their message's
                  # covariance, or the stated figures (an empty one)
                  **{f'navigation_noise_{k}': v for k, v in sorted(e.noise_from.items())},
                  **{f'rejected_{k}': v for k, v in sorted(rejected.items())},
                  **self.stream.input.values()}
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
        with self._lock:
            session = self.session
            if session is None:
                response.success = False
                response.message = json.dumps({'error': WAITING if self.waiting
                                               else 'not configured'})
                return response
            report = session.report(session.last_stamp_ns or 0)
            if report.failure:
                response.success = False
                response.message = json.dumps({'error': report.failure})
                return response
            # asked for, and published (an inactive node publishes nothing)
            if report.estimate is not None and session.last_stamp_ns is not None and \
                    self.active:
                self._publish_estimate(report.stamp_ns, report.estimate)
                self._publish_diagnostics(report.stamp_ns, report.estimate)
            response.success = report.estimate is not None
            response.message = estimate_json(report.estimate, session.samples,
                                             session.last_stamp_ns,
                                             dict(self.stream.received),
                                             dict(session.estimator.noise_from))
        return response

    def _on_reset(self, request, response):
        with self._lock:
            if self.session is None:
                response.success = False
                response.message = WAITING if self.waiting else 'not configured'
                return response
            had_rows = self.session.samples > 0
            self.session.reset()
            self.stream.reset()
            self.unpublished = False
        if had_rows:
            self.get_logger().warn('reset: every row forgotten; after a reset in contact the '
                                   "impact's momentum exchange is lost to the rows that follow")
        response.success = True
        response.message = 'estimator reset'
        return response


def main(args: list[str] | None = None) -> int:
    return run(EstimatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
