"""The result tables of docs/, made from the `--json` output of the commands that measure them.

    python docs/tables.py                 # re-render every table from docs/results/*.json
    python docs/tables.py --run targets   # run one measurement again, then re-render
    python docs/tables.py --run all       # run them all (about half an hour on 2 cores)

Each measurement is one command of the project's own CLI; its JSON output is kept in
docs/results/<name>.json with the command line that made it. A table sits in a Markdown
file between `<!-- table:NAME -->` and `<!-- /table:NAME -->` and is rewritten in place, so
no figure in docs/ is typed by hand.
"""

import argparse
import importlib.util
import json
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

DOCS = Path(__file__).resolve().parent
RESULTS = DOCS / 'results'
SPACE_ID = [sys.executable, '-m', 'space_id_bringup.cli']
CONTACT_RUNS = [(s, n) for s in ('paper_cube', 'target_b', 'target_c') for n in ('none',
                                                                                 'nominal')]

# name -> command (argv)
MEASUREMENTS: dict[str, list[str]] = {
    **{f'run_{s}_{n}': [*SPACE_ID, 'run', s, '--noise', n, '--json'] for s, n in CONTACT_RUNS},
    'two_ball': [*SPACE_ID, 'experiment', 'two-ball', '--json'],
    'stiffness': [*SPACE_ID, 'experiment', 'stiffness', '--duration', '30', '--json'],
    'targets': [*SPACE_ID, 'experiment', 'targets', '--json'],
    'targets_contact_only': [*SPACE_ID, 'experiment', 'targets', '--rows', 'contact_only',
                             '--json'],
    'calibration': [*SPACE_ID, 'experiment', 'calibration', '--json'],
    'calibration_harsh': [*SPACE_ID, 'experiment', 'calibration', '--noise', 'harsh',
                          '--json'],
    'calibration_realistic': [*SPACE_ID, 'experiment', 'calibration', '--sensors',
                              'realistic', '--seeds', '10', '--json'],
    'calibration_realistic_30': [*SPACE_ID, 'experiment', 'calibration', '--sensors',
                                 'realistic', '--seeds', '30', '--targets', 'target_a',
                                 'target_c', '--json'],
    'calibration_pose_only': [*SPACE_ID, 'experiment', 'calibration', '--sensors',
                              'pose_only', '--sets', 'fused', '--json'],
    'calibration_realistic_motion': [*SPACE_ID, 'experiment', 'calibration', '--sensors',
                                     'realistic', '--model', 'motion', '--sets', 'fused',
                                     '--targets', 'target_a', '--json'],
    'calibration_realistic_motion_40': [*SPACE_ID, 'experiment', 'calibration', '--sensors',
                                        'realistic', '--model', 'motion', '--sets', 'fused',
                                        '--targets', 'target_a', '--seeds', '40', '--json'],
    'calibration_harsh_motion': [*SPACE_ID, 'experiment', 'calibration', '--noise', 'harsh',
                                 '--model', 'motion', '--sets', 'fused', '--json'],
    'envelope': [*SPACE_ID, 'experiment', 'envelope', '--n', '30', '--json'],
    'envelope_200': [*SPACE_ID, 'experiment', 'envelope', '--n', '200', '--json'],
    'envelope_motion': [*SPACE_ID, 'experiment', 'envelope', '--n', '30', '--model', 'motion',
                        '--json'],
    'excitation': [*SPACE_ID, 'experiment', 'excitation', '--seeds', '10', '--json'],
    'navigation': [*SPACE_ID, 'experiment', 'navigation', '--json'],
    'accuracy': [sys.executable, 'benchmarks/accuracy.py', '--json'],
    'profile': [sys.executable, 'benchmarks/profile_loop.py', '--json'],
    'step_size': [sys.executable, 'benchmarks/step_size.py', '--json', '--plot',
                  'docs/step_size.png'],
    'bench': [sys.executable, 'benchmarks/run_all.py', '--json'],
    'realtime_soak': [sys.executable, 'benchmarks/bench_realtime.py', '--soak', '--json'],
}


def shown(command: list[str]) -> str:
    """The command as a user types it: `space-id ...` or `python benchmarks/...`."""
    if command[1:3] == ['-m', 'space_id_bringup.cli']:
        return ' '.join(['space-id', *command[3:]])
    return ' '.join(['python', *command[1:]])


def run(name: str) -> None:
    command = MEASUREMENTS[name]
    print(f'running {name}: {" ".join(command[1:])}', file=sys.stderr)
    out = subprocess.run(command, capture_output=True, text=True, check=True,
                         cwd=DOCS.parent).stdout
    RESULTS.mkdir(exist_ok=True)
    record = {'command': shown(command), 'output': json.loads(out)}
    (RESULTS / f'{name}.json').write_text(json.dumps(record, indent=1) + '\n')


def load(name: str) -> dict | None:
    path = RESULTS / f'{name}.json'
    return json.loads(path.read_text())['output'] if path.is_file() else None


def command_of(name: str) -> str:
    return json.loads((RESULTS / f'{name}.json').read_text())['command']


# ---------------------------------------------------------------------- formatting
def _table(header: list[str], rows: list[list], source: str) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines) + f'\n\nMade by `{source}`.'


def _pct(x: float, digits: int = 2) -> str:
    return f'{100 * x:.{digits}f} %'


def _mm(x: float | None, digits: int = 2) -> str:
    return '–' if x is None else f'{1e3 * x:.{digits}f}'


def contact_table() -> str | None:
    rows = []
    for s, n in CONTACT_RUNS:
        r = load(f'run_{s}_{n}')
        if r is None:
            return None
        c, k = r['contact'], r['controller']
        rows.append([s, n, r['ending']['ending'], c['impacts'],
                     c['separations_after_last_impact'],
                     _mm(c['max_distance_after_contact'], 3),
                     f"{_mm(k['max_base_position_error'])} mm / "
                     f"{k['max_base_attitude_error_deg']:.3f}°",
                     f"{k['max_base_displacement']:.2f} m",
                     f"{k['max_base_force']:.0f} N / {k['max_base_torque']:.0f} N m",
                     f"{k['min_manipulability']:.2f}", k['saturations']])
    header = ['scenario', 'noise', 'ending', 'impacts', 'separations after the last impact',
              'max distance after contact [mm]', 'base tracking error (position / attitude)',
              'base moved', 'peak base force / torque', 'min manipulability', 'saturations']
    sources = 'space-id run SCENARIO --noise NOISE --json'
    return _table(header, rows, sources)


def two_ball_table() -> str | None:
    r = load('two_ball')
    if r is None:
        return None
    rows = [[f"{c['spring']:g}", f"{c['damping']:g}", c['impacts'],
             'yes' if c['separated'] else 'no',
             '–' if c['relative_speed_settle_time'] is None
             else f"{c['relative_speed_settle_time']:.2f}"]
            for c in r['cases']]
    return _table(['spring', 'damping', 'impacts', 'separated', 'settle time [s]'], rows,
                  command_of('two_ball'))


def stiffness_table() -> str | None:
    r = load('stiffness')
    if r is None:
        return None
    d, s = r['laws'].values()  # damping (K_e = 0), stiffness (K_e = 1e5)

    def contact(m):
        return f"{m['separations']} / {'yes' if m['in_contact_at_end'] else 'no'}"

    rows = [
        ['separations / in contact at the end', contact(d), contact(s)],
        ['peak base force / torque', f"{d['peak_base_force']:.0f} N / "
         f"{d['peak_base_torque']:.0f} N m", f"{s['peak_base_force']:.0f} N / "
         f"{s['peak_base_torque']:.0f} N m"],
        ['saturated periods', d['saturations'], s['saturations']],
        ['change of target velocity, first 5 s after contact',
         f"{d['target_velocity_change_early']:.3f} m/s",
         f"{s['target_velocity_change_early']:.3f} m/s"],
        ['change of target angular velocity, first 5 s',
         f"{d['target_angular_velocity_change_early']:.3f} rad/s",
         f"{s['target_angular_velocity_change_early']:.3f} rad/s"],
        ['rms rate of change of the base force', f"{d['rms_base_force_rate'] / 1e3:.1f} kN/s",
         f"{s['rms_base_force_rate'] / 1e3:.1f} kN/s"],
    ]
    return _table(['metric', 'damping (K_e = 0)', 'stiffness (K_e = 1e5)'], rows,
                  command_of('stiffness'))


def _with_bound(error: float, bound: float | None, unit: str) -> str:
    """'error (bound)' in % or mm."""
    fmt = (lambda x: f'{100 * x:.2f}') if unit == '%' else (lambda x: f'{1e3 * x:.1f}')
    return fmt(error) if bound is None else f'{fmt(error)} ({fmt(bound)})'


def _targets_table(name: str) -> str | None:
    r = load(name)
    if r is None:
        return None
    rows = []
    for c in r['cases']:
        if c['failed']:
            rows.append([c['target'], c['noise'], 'stopped', '', '', '', ''])
            continue
        for source, s in c['sources'].items():
            if not s.get('errors'):
                rows.append([c['target'], c['noise'], source, 'no estimate', '', '', ''])
                continue
            e, b = s['errors'], s.get('bound') or {}
            rows.append([c['target'], c['noise'], source,
                         _with_bound(e['mass_rel'], b.get('mass_rel'), '%'),
                         _with_bound(e['com_m'], b.get('com_m'), 'mm'),
                         _with_bound(e['inertia_rel_fro'], b.get('inertia_rel_fro'), '%'),
                         'yes' if s['converged'] else 'no'])
    return _table(['target', 'noise', 'rows', 'mass [%] (bound)', 'CoM [mm] (bound)',
                   'inertia about the CoM [%] (bound)', 'converged'], rows, command_of(name))


def _calibration_table(name: str) -> str | None:
    r = load(name)
    if r is None:
        return None
    rows, keys = [], None
    for t, s in r['summary'].items():
        for source, c in s.items():
            if not isinstance(c, dict):
                continue
            keys = keys or list(c['within_3sigma'])
            rows.append([t, source] + [_pct(c['within_3sigma'][k], 0) for k in keys])
    return _table(['target', 'rows', *keys], rows, command_of(name))


def _summary_rows(r: dict):
    """(target, row sources, the target's summary, the sources' statistics) of a
    calibration report."""
    for t, s in r['summary'].items():
        for source, c in s.items():
            if isinstance(c, dict):
                yield t, source, s, c


def _group_cells(c: dict, intervals: dict | None = None) -> list[str]:
    """Each group's RMS error over the seeds with the RMS bound, and their ratio (with its
    90 % bootstrap interval over the seeds, when given)."""
    cells = []
    for key, unit in (('mass_rel', '%'), ('com_m', 'mm'), ('inertia_rel_fro', '%')):
        g = c['groups'][key]
        eff = '' if g['efficiency'] is None else f" → {g['efficiency']:.2f}"
        interval = (intervals or {}).get(key)
        if eff and interval is not None:
            eff += f' [{interval[0]:.2f}–{interval[1]:.2f}]'
        cells.append(_with_bound(g['rms'], g['rms_bound'], unit) + eff)
    return cells


def _intervals(r: dict, target: str, source: str) -> dict:
    """The efficiency's bootstrap interval per group, from the report's runs (the same
    computation as the experiment's summary)."""
    from space_id_experiments.identification import efficiency_interval

    runs = [c['sources'][source] for c in r['cases'] if c['target'] == target
            and c['failed'] is None and c['sources'].get(source, {}).get('errors')]
    return {key: efficiency_interval([x['errors'][key] for x in runs],
                                     [x['bound'][key] for x in runs if x.get('bound')])
            for key in ('mass_rel', 'com_m', 'inertia_rel_fro')}


def _calibration_errors_table(name: str) -> str | None:
    r = load(name)
    if r is None:
        return None
    rows = [[t, source, s['runs'], *_group_cells(c), c['converged']]
            for t, source, s, c in _summary_rows(r)]
    return _table(['target', 'rows', 'runs', 'mass RMS [%] (bound) → efficiency',
                   'CoM RMS [mm] (bound) → efficiency',
                   'inertia RMS [%] (bound) → efficiency', 'converged'], rows,
                  command_of(name))


def streams_table() -> str | None:
    """A, B, C with the sensors at their own rates: contact, and each group's RMS error
    against the RMS bound over the seeds (the efficiency; the target is <= 1.5)."""
    return _streams('calibration_realistic')


def streams_more_seeds_table() -> str | None:
    """The same on A and C with more seeds: the efficiency known more closely."""
    return _streams('calibration_realistic_30')


def _streams(name: str) -> str | None:
    r = load(name)
    if r is None:
        return None
    rows = [[t, source, s['runs'], s['impacts_max'], s['separations'],
             *_group_cells(c, _intervals(r, t, source))]
            for t, source, s, c in _summary_rows(r)]
    return _table(['target', 'rows', 'runs', 'impacts (max)', 'separations',
                   'mass RMS [%] (bound) → efficiency [90 % interval]',
                   'CoM RMS [mm] (bound) → efficiency [90 % interval]',
                   'inertia RMS [%] (bound) → efficiency [90 % interval]'], rows,
                  command_of(name))


def envelope_table() -> str | None:
    r = load('envelope')
    if r is None:
        return None
    rows = []
    for c in r['cases']:
        e, b, k = c['errors'] or {}, c['bound'] or {}, c['contact']
        size = ' × '.join(f'{x:.2f}' for x in c['size'])
        rows.append([c['name'], f"{c['mass']:.0f}", size, f"{c['speed']:.3f}",
                     f"{c['spin']:.3f}", c['ending']['ending'], f"{c['sim_s']:.1f}",
                     k['impacts'], k['separations_after_settle'], f"{c['time_in_contact']:.1f}",
                     f"{c['controller']['min_manipulability']:.2f}",
                     _with_bound(e['mass_rel'], b.get('mass_rel'), '%') if e else '–',
                     _with_bound(e['com_m'], b.get('com_m'), 'mm') if e else '–',
                     _with_bound(e['inertia_rel_fro'], b.get('inertia_rel_fro'), '%')
                     if e else '–'])
    s = r['summary']
    endings = ', '.join(f'{v} {k}' for k, v in s['endings'].items())
    return (f"{s['runs']} targets: {endings}; at most {s['max_impacts']} impacts; "
            f"{s['separations_after_settle']} separations after settling.\n\n"
            + _table(['target', 'kg', 'box [m]', 'drift [m/s]', 'spin [rad/s]', 'ending',
                      'ended at [s]', 'impacts', 'separations after settling',
                      'in contact [s]', 'min manipulability', 'mass [%] (bound)',
                      'CoM [mm] (bound)', 'inertia [%] (bound)'], rows,
                     command_of('envelope')))


# the generated targets' spin bands of the envelope's summary, rad/s
SPIN_BANDS = ((0.0, 0.05), (0.05, 0.1), (0.1, 0.2))


def _campaign_took(r: dict) -> str:
    """A campaign's wall time, where it ran, its rate and its runs' wall times."""
    t = r['timing']
    walls = np.array(list(t['runs_wall_s'].values()))
    return (f"the campaign took {t['wall_s'] / 3600:.2f} h on {t['where']} "
            f"({t['ran'] / (t['wall_s'] / 3600):.0f} runs per hour; a run "
            f"{walls.mean():.0f} s on average, {walls.min():.0f}–{walls.max():.0f} s)")


def envelope_200_table() -> str | None:
    """The large envelope as a summary: per spin band, endings, contact, and how far the
    inertia error is from its bound; then the campaign's wall time and rate."""
    r = load('envelope_200')
    if r is None:
        return None
    rows = []
    for low, high in SPIN_BANDS:
        group = [c for c in r['cases'] if low <= c['spin'] < high + 1e-12]
        done = [c for c in group if c['errors']]
        ratio = np.array([c['errors']['inertia_rel_fro'] / c['bound']['inertia_rel_fro']
                          for c in done])
        endings = ', '.join(f"{sum(c['ending']['ending'] == e for c in group)} {e}"
                            for e in ('released', 'duration', 'stopped'))
        rows.append([f'{low:.2f}–{high:.2f}', len(group), endings,
                     max((c['contact']['impacts'] for c in group), default=0),
                     sum(c['contact']['separations_after_settle'] for c in group),
                     f'{np.median(ratio):.2f}' if len(ratio) else '–',
                     f'{np.mean(ratio <= 2.0):.0%}' if len(ratio) else '–',
                     f'{ratio.max():.1f}' if len(ratio) else '–'])
    return (f"{r['n']} targets, {len(r['failures'])} runs failed; {_campaign_took(r)}.\n\n"
            + _table(['spin [rad/s]', 'targets', 'endings', 'most impacts',
                      'separations after settling', 'inertia error / bound (median)',
                      'within 2x the bound', 'worst'], rows, command_of('envelope_200')))


def envelope_motion_table() -> str | None:
    """The 30 generated targets with the motion model beside the momentum model (the first
    30 of `envelope_200`: the same targets, drawn first from the same seed): each error over
    its own model's bound."""
    r, momentum = load('envelope_motion'), load('envelope_200')
    if r is None:
        return None
    other = {c['name']: c for c in (momentum or {'cases': []})['cases']}
    rows, within = [], {'motion': 0, 'momentum': 0}
    for c in r['cases']:
        m = other.get(c['name'])
        cells = [c['name'], f"{c['spin']:.3f}", c['ending']['ending']]
        for case, model in ((c, 'motion'), (m, 'momentum')):
            if case is None or not case['errors']:
                cells += ['–'] * 2
                continue
            e, b = case['errors'], case['bound']
            ratio = e['inertia_rel_fro'] / b['inertia_rel_fro']
            within[model] += ratio <= 2.0
            cells += [_with_bound(e['inertia_rel_fro'], b['inertia_rel_fro'], '%'),
                      f'{ratio:.2f}']
        e, b = c['errors'] or {}, c['bound'] or {}
        cells += [f"{e['mass_rel'] / b['mass_rel']:.2f}" if e else '–',
                  f"{e['com_m'] / b['com_m']:.2f}" if e else '–']
        rows.append(cells)
    return (f"{len(r['cases'])} of {r['n']} targets ran, {len(r['failures'])} failed; inertia "
            f"within 2x its bound: {within['motion']} with the motion model, "
            f"{within['momentum']} with the momentum model; {_campaign_took(r)}.\n\n"
            + _table(['target', 'spin [rad/s]', 'ending', 'motion: inertia [%] (bound)',
                      'motion: error / bound', 'momentum: inertia [%] (bound)',
                      'momentum: error / bound', 'motion: mass error / bound',
                      'motion: CoM error / bound'], rows, command_of('envelope_motion')))


def excitation_table() -> str | None:
    r = load('excitation')
    if r is None:
        return None
    rows = []
    for target, s in r['summary'].items():
        for label in ('without', 'with'):
            e = s[label]
            for name in ('base_wrench', 'fused'):
                g = e[name]
                if g is None:
                    continue
                rows.append([target, label, name, e['max_impacts'],
                             e['separations_after_settle'],
                             _with_bound(g['errors_mass_rel'], g['bound_mass_rel'], '%'),
                             _with_bound(g['errors_com_m'], g['bound_com_m'], 'mm'),
                             _with_bound(g['errors_inertia_rel_fro'],
                                         g['bound_inertia_rel_fro'], '%')])
        for name in ('base_wrench', 'fused'):
            ratio = s.get(f'{name}_bound_ratio')
            if ratio:
                rows.append([target, 'bound without / with', name, '', '',
                             f"{ratio['mass_rel']:.2f}×", f"{ratio['com_m']:.2f}×",
                             f"{ratio['inertia_rel_fro']:.2f}×"])
    return _table(['target', 'manoeuvre', 'rows', 'most impacts',
                   'separations after settling', 'mass [%] (bound)', 'CoM [mm] (bound)',
                   'inertia [%] (bound)'], rows, command_of('excitation'))


def sensitivity_table() -> str | None:
    r = load('excitation')
    if r is None or not r.get('sensitivity'):
        return None
    names = list(r['sensitivity'][0]['bounds'])
    rows = [[item['target'], *(_pct(item['bounds'][n]['inertia_rel_fro']) for n in names)]
            for item in r['sensitivity']]
    header = ['target', *('every channel' if n == 'all' else f'{n} × 1e-3' for n in names)]
    return _table(header, rows, command_of('excitation'))


def accuracy_table() -> str | None:
    r = load('accuracy')
    if r is None:
        return None
    m, e, h = r['momentum_drift_20s'], r['elastic_impact'], r['head_on_rebound']
    rows = [
        ['momentum, zero actuation, paper cube, 20 s with impacts', 'drift ≤ 1e-6',
         f"{m['linear']:.1e} linear, {m['angular']:.1e} angular ({m['impacts']} impacts)"],
        ['kinetic energy, D = 0, μ = 0, across an impact', 'within 1e-3',
         f"{e['relative_change']:.1e}"],
        ['head-on fingertip impact, arm locked, vs scipy `solve_ivp` 1-D (DOP853, rtol '
         '1e-12)', 'within 0.5 %', f"robot {_pct(h['robot_error'], 3)}, target "
         f"{_pct(h['target_error'], 3)}"],
    ]
    return _table(['check', 'requirement (test_physics.py)', 'result'], rows,
                  command_of('accuracy'))


def bench_table() -> str | None:
    r = load('bench')
    if r is None:
        return None
    p, c, g, e = r['physics'], r['closed_loop'], r['graph'], r['estimator']
    rows = [
        ['physics step / bare `aba` + `integrate`', f"{p['ratio']:.1f}×", f"≤ {p['target']:g}×"],
        ['closed loop (sim + controller), real-time factor', f"{c['real_time_factor']:.2f}",
         f"≥ {c['target']:g}"],
        ["lockstep graph (4 processes, the demo's parameters), real-time factor",
         f"{g['real_time_factor']:.2f} at normal scheduling"
         + (f" ({g['real_time_factor_at_priority']:.2f} with the loop at SCHED_FIFO "
            f"{g['priority']})" if 'real_time_factor_at_priority' in g else ''),
         f"≥ {g['target']:g}"],
        ['estimator ingest, both row sources', f"{e['samples_per_s']:,.0f} samples/s",
         '≥ 20,000'],
        ['estimator solve', f"{e['solve_ms']:.1f} ms", '≤ 50 ms'],
    ]
    if 'pose_only_rtf' in e:  # the motion model, live, on a pose-only stream
        rows.append(['motion-model estimator, pose-only stream, both row sources, '
                     'simulated s / wall s', f"{e['pose_only_rtf']:.1f}×",
                     f"≥ {e['pose_only_target']:g}×"])
    if 'realtime' in r:  # realtime mode: the busiest node's CPU share of the wall time
        t = r['realtime']
        rows.append(['realtime graph, busiest node (CPU / wall time)',
                     f"{t['busy_share']:.2f} ({t['deadline_misses']} deadline misses, "
                     f"sim / wall {t['sim_over_wall']:.3f}"
                     + (f", sim {t['scheduling']}" if t.get('scheduling') else '') + ')',
                     f"≤ {t['target']:g}"])
        if t.get('round_trip_ms'):  # measurements out to both command parts in, at the sim
            trip = t['round_trip_ms']
            rows.append(['realtime graph, round trip, median / 90th percentile',
                         f"{trip['p50']:.1f} ms / {trip['p90']:.1f} ms",
                         f"< {t['control_period_ms']:g} ms (the control period)"])
    if 'campaign' in r:  # the same runs on a 2-worker LocalCluster against 1 worker
        rows.append(['campaign, 2 workers against 1 (LocalCluster, the same runs)',
                     f"{r['campaign']['speedup_2_workers']:.2f}×",
                     f"≥ {r['campaign']['target']:g}×"])
    table = _table(['benchmark', 'measured', 'target'], rows, command_of('bench'))
    if 'dds' not in r:
        return table
    d, per = r['dds'], r['dds']['cpu_us_per_message']
    rows = [['one message (Odometry, serialised), writer CPU, no reader / 1 / 3 readers',
             ' / '.join(f'{per[k]:.0f} µs' for k in ('0', '1', '3')), '–'],
            ['floor: realtime sim busy share (its publishes + its in-process work)',
             f"{d['realtime_sim_busy_floor']:.2f}", '≤ 0.5'],
            ['ceiling: lockstep graph real-time factor (step publishes + in-process loop)',
             f"{d['graph_rtf_ceiling']:.2f}", '≥ 3']]
    floors = _table(['the middleware here (`bench_dds`, same run)', 'measured', 'target'],
                    rows, command_of('bench'))
    return f'{table}\n\n{floors}'


def profile_table() -> str | None:
    r = load('profile')
    if r is None:
        return None
    rows = [[part, _pct(s['share'], 1), f"{s['calls_per_sim_s']:,.0f}"]
            for part, s in r['shares'].items()]
    shares = _table(['part of the closed loop', 'share of its time (profiled)',
                     'calls per simulated s'], rows, command_of('profile'))
    targets = r['targets_us']
    rows = [[part, f"{c['us']:.1f} µs", f"{c['over_aba']:.1f}×",
             f'≤ {targets[part]:g} µs' if part in targets else '–']
            for part, c in r['per_call'].items()]
    costs = _table(['one call', 'measured (no profiler)', 'in bare `aba` of the robot',
                    'target'], rows, command_of('profile'))
    return f'{shares}\n\n{costs}'


def realtime_soak_table() -> str | None:
    """Each scenario's realtime run beside the contact of the lockstep loop."""
    r = load('realtime_soak')
    if r is None:
        return None
    names = {'paper_cube': 'paper cube', 'target_a': 'A', 'target_b': 'B', 'target_c': 'C'}
    rows = []
    for x in r:
        steps = round(x['sim_seconds'] / (x['control_period_ms'] / 1e3))
        trip, lag, host = x['round_trip_ms'], x['lag_ms'], x['host_stalls']
        rows.append([names.get(x['scenario'], x['scenario']),
                     f"{x['deadline_misses']:,} of {steps:,}",
                     f"{host['misses_unexplained']} of {host['misses_timed']}",
                     f"{host['count']} ({host['longest_ms']:.1f} ms)",
                     f"{x['impacts']} / {x['separations']}",
                     f"{x['lockstep']['impacts']} / {x['lockstep']['separations']}",
                     f"{x['sim_over_wall']:.4f}", f"{x['busy_share']:.2f}",
                     f"{trip['p50']:.1f} / {trip['p90']:.1f} / {trip['max']:.1f} ms",
                     f"{lag['p50']:.1f} / {lag['max']:.1f} ms"])
    header = [f"{r[0]['sim_seconds']:g} s realtime", 'deadline misses',
              'of them, with no host stall before', 'host stalls > 0.25 ms (longest)',
              'impacts / separations', 'lockstep', 'simulated / wall', 'busiest node',
              'round trip median / 90th pct. / max (latest 2,000 steps)',
              'sim lag median / max (latest 2,000 steps)']
    return _table(header, rows, command_of('realtime_soak'))


def step_size_table() -> str | None:
    """The physics checks and the closed-loop summary per physics step, rendered by the
    study's own `markdown` (benchmarks/step_size.py) from its recorded JSON."""
    r = load('step_size')
    if r is None:
        return None
    spec = importlib.util.spec_from_file_location('step_size',
                                                  DOCS.parent / 'benchmarks' / 'step_size.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return f"{module.markdown(r)}\n\nMade by `{command_of('step_size')}`."


def navigation_table() -> str | None:
    """Per navigation noise channel, the spread of the estimates over the draws against
    the reported sigma, and the mean z (a bias in reported sigmas)."""
    r = load('navigation')
    if r is None:
        return None
    rows = []
    for channel, stats in r['channels'].items():
        rows.append([channel.replace('_', ' '), 'spread / σ',
                     *(f'{x:.2f}' for x in stats['spread_over_sigma'])])
        rows.append(['', 'mean z', *(f'{x:+.2f}' for x in stats['mean_z'])])
    header = ['navigation noise', '', *r['labels']]
    return _table(header, rows, command_of('navigation'))


TABLES: dict[str, Callable[[], str | None]] = {
    'contact': contact_table,
    'two_ball': two_ball_table,
    'stiffness': stiffness_table,
    'targets': lambda: _targets_table('targets'),
    'targets_contact_only': lambda: _targets_table('targets_contact_only'),
    'calibration': lambda: _calibration_table('calibration'),
    'calibration_errors': lambda: _calibration_errors_table('calibration'),
    'calibration_harsh': lambda: _calibration_table('calibration_harsh'),
    'calibration_harsh_errors': lambda: _calibration_errors_table('calibration_harsh'),
    'calibration_pose_only': lambda: _calibration_table('calibration_pose_only'),
    'calibration_pose_only_errors': lambda: _calibration_errors_table('calibration_pose_only'),
    'calibration_realistic_motion': lambda: _calibration_table('calibration_realistic_motion'),
    'calibration_realistic_motion_errors':
        lambda: _calibration_errors_table('calibration_realistic_motion'),
    'calibration_realistic_motion_40_errors':
        lambda: _calibration_errors_table('calibration_realistic_motion_40'),
    'calibration_harsh_motion': lambda: _calibration_table('calibration_harsh_motion'),
    'calibration_harsh_motion_errors':
        lambda: _calibration_errors_table('calibration_harsh_motion'),
    'streams': streams_table,
    'streams_more_seeds': streams_more_seeds_table,
    'envelope': envelope_table,
    'envelope_200': envelope_200_table,
    'envelope_motion': envelope_motion_table,
    'excitation': excitation_table,
    'sensitivity': sensitivity_table,
    'navigation': navigation_table,
    'accuracy': accuracy_table,
    'bench': bench_table,
    'realtime_soak': realtime_soak_table,
    'step_size': step_size_table,
    'profile': profile_table,
}
_BLOCK = re.compile(r'(<!-- table:(\w+) -->\n)(.*?)(<!-- /table:\2 -->)', re.DOTALL)


def render(write: bool = True) -> tuple[list[str], dict[Path, str]]:
    """Rewrite every table block of docs/*.md (only compute them unless `write`); returns
    the tables that have no results, and the pages whose text the tables change."""
    missing, changed = [], {}
    for path in sorted(DOCS.glob('*.md')):
        text = path.read_text()

        def fill(match: re.Match) -> str:
            name = match.group(2)
            table = TABLES[name]()
            if table is None:
                missing.append(name)
                return match.group(0)
            return f'{match.group(1)}{table}\n{match.group(4)}'

        new = _BLOCK.sub(fill, text)
        if new != text:
            changed[path] = new
            if write:
                path.write_text(new)
    return missing, changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--run', nargs='+', default=[], metavar='NAME',
                        help=f'measure again: all, or of {", ".join(MEASUREMENTS)}')
    args = parser.parse_args(argv)
    names = list(MEASUREMENTS) if 'all' in args.run else args.run
    unknown = [n for n in names if n not in MEASUREMENTS]
    if unknown:
        parser.error(f'unknown measurement {unknown[0]!r}')
    for name in names:
        run(name)
    missing, _ = render()
    if missing:
        print(f'no results yet for: {", ".join(missing)}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
