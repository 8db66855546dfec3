"""`space-id experiment <name>`: a sub-command per experiment, each with its own flags; the
campaigns (targets, calibration, excitation, envelope) run as Dask tasks (campaign.py)."""

import argparse
import json
from pathlib import Path

from space_id_common.scenario import SENSOR_PRESETS
from space_id_experiments.campaign import Campaign, CampaignError
from space_id_experiments.identification import SOURCE_SETS, TARGETS

MODEL_CHOICES = ('auto', 'momentum', 'motion')
MODEL_HELP = ("the estimator's model (default auto: the motion model for pose-only "
              'navigation, momentum rows otherwise)')
SENSORS_HELP = ("a set of sensor streams instead of the scenarios' (realistic: navigation at "
                '10 Hz, 100 ms late; pose_only: a pose alone at 5 Hz, 100 ms late)')


def _at_least(name: str, value: int | None, least: int) -> None:
    if value is not None and value < least:
        raise CampaignError(f'{name}: must be >= {least} (got {value})')


def _campaign(args: argparse.Namespace) -> Campaign:
    out = Path(args.out) if args.out else Path('runs') / args.experiment
    return Campaign(args.experiment, out, args.workers, args.scheduler,
                    progress=not args.json)


def _print(args: argparse.Namespace, report: dict, text) -> int:
    print(json.dumps(report) if args.json else text(report))
    return 0


def _two_ball(args: argparse.Namespace) -> int:
    from space_id_experiments import two_ball

    out = Path(args.out) if args.out else None
    return _print(args, two_ball.run_two_ball(out, duration=args.duration or 60.0),
                  two_ball.format_table)


def _stiffness(args: argparse.Namespace) -> int:
    from space_id_experiments import stiffness

    out = Path(args.out) if args.out else None
    report = stiffness.run_stiffness(out, duration=args.duration, progress=not args.json)
    return _print(args, report, stiffness.format_table)


def _navigation(args: argparse.Namespace) -> int:
    from space_id_experiments import navigation

    _at_least('--n', args.n, 2)  # a spread takes two draws
    report = navigation.run_navigation(args.target, args.seed, args.n, args.duration,
                                       args.sensors, progress=not args.json)
    return _print(args, report, navigation.format_navigation)


def _targets(args: argparse.Namespace) -> int:
    from space_id_experiments import identification

    report = identification.run_targets(_campaign(args), args.duration, args.rows, args.seed)
    return _print(args, report, identification.format_targets)


def _calibration(args: argparse.Namespace) -> int:
    from space_id_experiments import identification

    _at_least('--seeds', args.seeds, 1)
    if args.window is not None and not args.window > 0:
        raise CampaignError(f'--window: must be > 0 s (got {args.window})')
    report = identification.run_calibration(
        _campaign(args), args.seeds, args.duration, tuple(args.targets), noise=args.noise,
        sensors=args.sensors, source_sets=tuple(args.sets), model=args.model,
        window=args.window)
    return _print(args, report, identification.format_calibration)


def _excitation(args: argparse.Namespace) -> int:
    from space_id_experiments import identification

    _at_least('--seeds', args.seeds, 1)
    report = identification.run_excitation(_campaign(args), args.seeds, args.duration,
                                           tuple(args.targets))
    return _print(args, report, identification.format_excitation)


def _envelope(args: argparse.Namespace) -> int:
    from space_id_experiments import envelope

    _at_least('--n', args.n, 1)
    report = envelope.run_envelope(_campaign(args), args.n, args.seed, args.duration,
                                   args.model)
    return _print(args, report, envelope.format_envelope)


def _common(parser: argparse.ArgumentParser, out_help: str) -> None:
    parser.add_argument('--out', help=out_help)
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--duration', type=float, help='simulated seconds per run')


def _distributed(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, help="a LocalCluster of N worker processes "
                       "(default: this machine's cores; 0: one run after another in this "
                       'process)')
    where.add_argument('--scheduler', metavar='ADDRESS', help='a running Dask scheduler '
                       '(tcp://host:8786: `dask scheduler` and `dask worker`, dask-jobqueue, '
                       'Kubernetes) instead of a LocalCluster')


def _campaign_parser(kinds, name: str, text: str, func, seeds: int | None = None):
    """A campaign's sub-command: its folder, JSON, duration, where it runs; with `seeds`,
    the seeds per target (that default) and the targets."""
    parser = kinds.add_parser(name, help=text)
    _common(parser, CAMPAIGN_OUT)
    _distributed(parser)
    if seeds is not None:
        parser.add_argument('--seeds', type=int, default=seeds, help='seeds per target')
        parser.add_argument('--targets', nargs='+', metavar='TARGET', choices=TARGETS,
                            default=list(TARGETS))
    parser.set_defaults(func=func)
    return parser


CAMPAIGN_OUT = ('folder of the campaign: runs/ (one result file per run; a second start '
                'skips the runs done) and the plots (default runs/<experiment>)')


def add_experiments(sub) -> None:
    """`experiment` and its sub-commands on the `space-id` parser's sub-parsers."""
    experiment = sub.add_parser('experiment', help="the paper's experiments and the "
                                'campaigns (accuracy, excitation, envelope)')
    kinds = experiment.add_subparsers(dest='experiment', required=True, metavar='EXPERIMENT')

    two_ball = kinds.add_parser('two-ball', help="the paper's two-ball momentum check")
    _common(two_ball, 'folder for plots (PNG)')
    two_ball.set_defaults(func=_two_ball)

    stiffness = kinds.add_parser('stiffness', help='damping against stiffness contact law')
    _common(stiffness, 'folder for plots (PNG)')
    stiffness.set_defaults(func=_stiffness)

    navigation = kinds.add_parser('navigation', help="what the navigation's noise does to "
                                  'the bound, channel by channel')
    _common(navigation, 'unused (the study prints its table)')
    navigation.add_argument('--target', choices=TARGETS, default='target_a')
    navigation.add_argument('--seed', type=int, default=1, help='seed of the recorded run')
    navigation.add_argument('--n', type=int, default=16, help='noise draws per channel')
    navigation.add_argument('--sensors', choices=sorted(SENSOR_PRESETS), default='realistic',
                            help=SENSORS_HELP)
    navigation.set_defaults(func=_navigation)

    targets = _campaign_parser(kinds, 'targets', 'targets A, B, C under every noise preset',
                               _targets)
    targets.add_argument('--rows', choices=['all', 'contact_only'], default='all',
                         help='row selection of the estimator')
    targets.add_argument('--seed', type=int, default=1)

    calibration = _campaign_parser(kinds, 'calibration', 'seeds per target: 3-sigma '
                                   'coverage and efficiency (RMS error over RMS bound)',
                                   _calibration, seeds=20)
    calibration.add_argument('--noise', choices=['none', 'nominal', 'harsh'],
                             default='nominal')
    calibration.add_argument('--sensors', choices=sorted(SENSOR_PRESETS), help=SENSORS_HELP)
    calibration.add_argument('--sets', nargs='+', choices=list(SOURCE_SETS),
                             default=list(SOURCE_SETS), help='the row-source sets estimated')
    calibration.add_argument('--window', type=float, help="the estimator's window, s "
                             '(default 10)')
    calibration.add_argument('--model', choices=MODEL_CHOICES, help=MODEL_HELP)

    _campaign_parser(kinds, 'excitation', 'the bound with and without the identification '
                     'manoeuvre', _excitation, seeds=10)

    envelope = _campaign_parser(kinds, 'envelope', 'generated targets run to their ending',
                                _envelope)
    envelope.add_argument('--n', type=int, default=30, help='generated targets')
    envelope.add_argument('--seed', type=int, default=1, help="the generator's seed")
    envelope.add_argument('--model', choices=MODEL_CHOICES, help=MODEL_HELP)
