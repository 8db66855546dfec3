"""`space-id`: the command line of docs/design.md (run, demo, estimate, experiment, validate)."""

import argparse
import json
import sys
from pathlib import Path

from space_id_bringup.reports import efficiency, estimate_report, results_table
from space_id_common.exit_codes import ExitCode, describe
from space_id_common.paths import scenario_path
from space_id_common.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    with_overrides,
)
from space_id_control.kinematics import ArmLimitError
from space_id_experiments.campaign import CampaignError
from space_id_experiments.cli import MODEL_CHOICES, add_experiments
from space_id_sim.simulator import DivergenceError


class CliError(Exception):
    """A user-facing failure: one line on stderr and a non-zero exit, no traceback."""


def _sources(text: str | None) -> list[str] | None:
    """A comma-separated list of row sources (checked where it is used)."""
    return None if text is None else [s.strip() for s in text.split(',') if s.strip()]


def _load(path: str) -> Scenario:
    return load_scenario(scenario_path(path))


def _start(path: str, scenario: Scenario, robot) -> tuple:
    """Initial target state; a start inside the robot is reported against the file."""
    from space_id_common.placement import initial_target_state

    try:
        return initial_target_state(scenario, robot, robot.start_configuration())
    except ScenarioError as exc:
        raise ScenarioError(f'{scenario_path(path)}: {exc}') from None


def _cmd_validate(args: argparse.Namespace) -> int:
    from space_id_common.robot import load_robot_model

    scenario = _load(args.scenario)
    q_target, twist = _start(args.scenario, scenario, load_robot_model())
    summary = {
        'name': scenario.name,
        'duration': scenario.duration,
        'steps': scenario.steps,
        'substeps': scenario.substeps,
        'noise': scenario.noise,
        'target_mass': scenario.target.mass,
        'target_position': q_target[:3].round(6).tolist(),
        'target_body_twist': twist.round(6).tolist(),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f'{key:18s} {value}')
    return ExitCode.OK


def with_model(config, model: str | None):
    """The estimator configuration with the model asked for (None, auto: as it is);
    CliError where the navigation cannot take it."""
    from space_id_estimator.session import with_model as model_of

    try:
        return model_of(config, model)
    except ValueError as exc:
        raise CliError(f'--model: {exc}') from None


def _cmd_run(args: argparse.Namespace) -> int:
    from space_id_bringup.closed_loop import estimator_config, run_closed_loop
    from space_id_bringup.plots import plot_estimates, plot_runs
    from space_id_common.measurements import TargetTruth
    from space_id_common.robot import load_robot_model
    from space_id_estimator.session import bound_of, estimator_of

    scenario = with_overrides(_load(args.scenario), noise=args.noise, seed=args.seed,
                              duration=args.duration, sources=_sources(args.sources),
                              sensors=args.sensors)
    robot = load_robot_model()
    _start(args.scenario, scenario, robot)
    config = with_model(estimator_config(scenario), args.model)
    estimator = estimator_of(robot, config)
    truth = TargetTruth.of(scenario.target)
    bound = bound_of(robot, config, truth.theta)
    result = run_closed_loop(scenario, robot, estimator=estimator, progress=not args.json,
                             bound=bound)
    # no navigation sample reached the bound (an estimator that does not take the run's
    # navigation): no floor, rather than the zero of no information
    floor = bound.bounds() if bound.samples else None
    report = {'scenario': scenario.name, 'sources': list(config.sources), **result.estimate,
              'bound': floor, 'efficiency': efficiency(result.estimate['errors'], floor),
              'contact': result.contact, 'controller': result.controller,
              'timing': result.timing, 'ending': result.ending}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        report['plots'] = plot_runs(out, {scenario.name: result.history})
        report['plots'].append(str(plot_estimates(out / 'estimate.png', result.estimates,
                                                  result.truth, scenario.name,
                                                  bound=floor)))
        (out / 'results.json').write_text(json.dumps(report, indent=2) + '\n')
    if args.json:
        print(json.dumps(report))
    else:
        print(results_table(report))
    if result.ending['ending'] == 'stopped':  # the workspace guard: a failure
        print(f"space-id: run stopped: {result.ending['reason']}", file=sys.stderr)
        return ExitCode.WORKSPACE
    return ExitCode.OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from space_id_bringup.demo import run_demo
    from space_id_bringup.graph import GraphError, graph_domain

    _load(args.scenario)  # validated before any process starts
    if args.domain is not None and not 0 <= args.domain <= 232:
        raise CliError(f'--domain: must be a ROS domain id 0-232 (got {args.domain})')
    try:
        domain = graph_domain(args.domain)
    except ValueError as exc:  # a bad $SPACE_ID_DOMAINS
        raise CliError(str(exc)) from None
    try:
        report = run_demo(args.scenario, Path(args.out) if args.out else None, args.storage,
                          args.mode, args.namespace, progress=not args.json, domain=domain)
    except GraphError as exc:
        if exc.code == ExitCode.BAD_INPUT:
            raise CliError(str(exc)) from None
        print(f'space-id: error: {exc}', file=sys.stderr)
        return exc.code
    missing = sum(report['missing'].values())
    if args.json:
        print(json.dumps(report))
    else:
        print(results_table(report))
        print(f"{'bag':38s} {report['bag']}")
        print(f"{'measurements missing live':38s} "
              + (', '.join(f'{t} {n}' for t, n in report['missing'].items()) if missing
                 else 'none'))
        agree = 'agree' if report['live_offline_agree'] else 'DISAGREE'
        difference = report['live_offline_relative_difference']
        detail = (f'max relative difference {difference:.2e}' if difference is not None
                  else 'no estimate: no contact information')
        if missing and not report['live_offline_agree']:
            agree, detail = 'differ', f'{detail}; the live estimator missed {missing} messages'
        print(f"{'live and offline (bag) estimates':38s} {agree} ({detail})")
    if 'stall' in report:
        print(f"space-id: error: {report['stall']}", file=sys.stderr)
        return ExitCode.TIMING
    # the live estimate must equal the bag's unless the live estimator missed samples
    # (realtime: they are counted, not fatal)
    return ExitCode.OK if report['live_offline_agree'] or missing else ExitCode.FAILED


def _cmd_estimate(args: argparse.Namespace) -> int:
    from space_id_bringup.offline import BagError, estimate_bag, load_parameters, parse_remaps

    try:
        params = load_parameters(args.params) if args.params else None
        result = estimate_bag(args.bag, noise=args.noise, sources=_sources(args.sources),
                              passes=args.passes, params=params,
                              remaps=parse_remaps(args.remap), robot=args.robot)
    except BagError as exc:
        raise CliError(str(exc)) from None
    if result.note:
        print(f'space-id: bag {args.bag}: {result.note}', file=sys.stderr)
    report = {'bag': str(args.bag), 'samples': result.samples, 'noise': result.noise,
              'passes': args.passes, 'recovered': result.note or None, 'robot': result.robot,
              'sources': list(result.sources), 'navigation_noise': result.navigation_noise,
              'rejected': result.rejected,
              **estimate_report(result.estimate, result.truth)}
    if args.json:
        print(json.dumps(report))
    else:
        print(results_table({'scenario': str(args.bag), **report}))
    return ExitCode.OK


def build_parser() -> argparse.ArgumentParser:
    epilog = 'exit status:\n' + '\n'.join(f'  {code:<4d}{meaning}'
                                           for code, _, meaning in describe())
    parser = argparse.ArgumentParser(
        prog='space-id', epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Inertia identification of a tumbling target by a space robot.')
    sub = parser.add_subparsers(dest='command', required=True)

    validate = sub.add_parser('validate', help='check a scenario file and show the start')
    validate.add_argument('scenario', help='scenario YAML (path, or name under config/)')
    validate.add_argument('--json', action='store_true', help='print one JSON object')
    validate.set_defaults(func=_cmd_validate)

    run = sub.add_parser('run', help='in-process closed loop of a scenario')
    run.add_argument('scenario', help='scenario YAML (path, or name under config/)')
    run.add_argument('--out', help='folder for results.json and plots (PNG)')
    run.add_argument('--json', action='store_true', help='print one JSON object')
    run.add_argument('--noise', help="override the scenario's noise preset")
    run.add_argument('--seed', type=int, help="override the scenario's seed")
    run.add_argument('--duration', type=float, help="override the scenario's duration, s")
    run.add_argument('--sources', help="override the estimator's row sources, "
                     'comma-separated: base_wrench, joint_effort')
    run.add_argument('--model', choices=MODEL_CHOICES,
                     help="the estimator's model: momentum rows (a twist needed) or the "
                     "target's motion fitted to the poses (default auto: motion for "
                     'pose-only navigation)')
    run.add_argument('--sensors', help="override the scenario's sensor streams with a set: "
                     'ideal (every sensor at every control step), realistic (navigation '
                     'at 10 Hz, 100 ms late; joints 500 Hz; base 100 Hz; wrench 200 Hz), '
                     'pose_only (as realistic, the navigation a pose alone at 5 Hz, 100 ms '
                     'late, on target/pose)')
    run.set_defaults(func=_cmd_run)

    demo = sub.add_parser('demo', help='the node graph as separate processes over DDS, '
                          'recorded to a bag, replayed offline')
    demo.add_argument('scenario', nargs='?', default='paper_cube',
                      help='scenario YAML (default: paper_cube)')
    demo.add_argument('--out', help='folder for the bag, results.json, plots and logs '
                      '(default: runs/<timestamp>)')
    demo.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    demo.add_argument('--mode', choices=['lockstep', 'realtime'], default='lockstep')
    demo.add_argument('--namespace', default='', help='run the whole graph under it')
    demo.add_argument('--domain', type=int, help='ROS domain of the graph (default: '
                      '$ROS_DOMAIN_ID, else a random one); printed first')
    demo.add_argument('--json', action='store_true', help='print one JSON object')
    demo.set_defaults(func=_cmd_demo)

    estimate = sub.add_parser('estimate', help='offline estimate from a recorded bag')
    estimate.add_argument('bag', help='bag folder')
    estimate.add_argument('--noise', help='noise preset of the base wrench (default: the '
                          'one the sim recorded in its diagnostics)')
    estimate.add_argument('--sources', help='row sources, comma-separated: base_wrench, '
                          'joint_effort (default: every one whose inputs the bag carries)')
    estimate.add_argument('--passes', type=int, choices=(1, 2), default=1,
                          help="2: a second pass weighs every row at the first pass's "
                          'estimate; the motion model: the whole run fitted to convergence, '
                          'no window (both keep every sample in memory)')
    estimate.add_argument('--params', help="the estimator node's ros__parameters YAML "
                          '(frames, sources, noise, ...), as given to the live node')
    estimate.add_argument('--robot', metavar='URDF', help="the robot's URDF file (default: "
                          "the bag's robot_description, else the packaged space robot)")
    estimate.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                          help="the estimator's topic := the bag's (repeatable), as -r "
                          'remaps the live node')
    estimate.add_argument('--json', action='store_true', help='print one JSON object')
    estimate.set_defaults(func=_cmd_estimate)

    add_experiments(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; user errors become one line on stderr and exit status 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, CliError, CampaignError) as exc:
        print(f'space-id: error: {exc}', file=sys.stderr)
        return ExitCode.BAD_INPUT
    except ArmLimitError as exc:
        print(f'space-id: run stopped: {exc}', file=sys.stderr)
        return ExitCode.WORKSPACE
    except DivergenceError as exc:
        print(f'space-id: simulation stopped: {exc}', file=sys.stderr)
        return ExitCode.DIVERGED
    except KeyboardInterrupt:
        print('space-id: interrupted', file=sys.stderr)
        return ExitCode.INTERRUPTED


if __name__ == '__main__':
    sys.exit(main())
