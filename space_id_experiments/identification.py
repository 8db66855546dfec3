"""Paper Sec. 5.2 and the accuracy study: identification runs of targets A, B and C.

Every run feeds the same closed-loop measurements to one estimator per row-source set
(base wrench, joint effort, both fused) and computes, from the noise-free measurements of
the same run, the Cramér-Rao bound of each set at the truth (bound.py): every error is
shown beside the floor the data allow, and its ratio to it, the *efficiency*.

`targets`: every target under every noise preset, the table of true against estimated
values, and each parameter's estimate over time with its 3-sigma band and the bound.
`calibration`: many seeds per target under `nominal` noise: how often the truth lies inside
the reported 3 sigma, and the RMS error over seeds against the RMS bound per group.
Cases are independent closed-loop runs, the tasks of a campaign (campaign.py).
"""

from dataclasses import asdict, replace

import numpy as np

from space_id_bringup.reports import ERRORS, efficiency
from space_id_common.parameters import KEYS, LABELS
from space_id_common.paths import scenario_path
from space_id_common.scenario import ManoeuvreSpec, load_scenario, with_overrides
from space_id_experiments.campaign import Campaign, Run, failure_lines, failures, plain

TARGETS = ('target_a', 'target_b', 'target_c')
NOISES = ('none', 'nominal', 'harsh')
SOURCE_SETS = {'base_wrench': ('base_wrench',), 'joint_effort': ('joint_effort',),
               'fused': ('base_wrench', 'joint_effort')}
# the fused rows estimated offline in two passes (passes.py): the set it shares rows with
TWO_PASS = {'fused_two_pass': 'fused'}
ESTIMATES = (*SOURCE_SETS, *TWO_PASS)


class Fanout:
    """Several estimators (or bounds) fed the same samples; `solve` answers with the first
    one's estimate and keeps whether every estimate of each was physical."""

    def __init__(self, members: dict) -> None:
        self.members = members
        self.all_physical = dict.fromkeys(members, True)

    def ingest_reading(self, reading, in_contact: bool = True) -> None:
        for member in self.members.values():
            member.ingest_reading(reading, in_contact)

    def commit(self) -> None:
        for member in self.members.values():
            getattr(member, 'commit', lambda: None)()

    def solve(self):
        estimates = {name: member.solve() for name, member in self.members.items()}
        for name, estimate in estimates.items():
            if estimate is not None and not estimate.physical:
                self.all_physical[name] = False
        return next(iter(estimates.values()))


def _summary(estimate, truth, bound: dict | None) -> dict:
    """One estimator's outcome: errors, the bound, efficiency, z-scores and flags."""
    from space_id_bringup.reports import estimate_report

    report = estimate_report(estimate, truth)
    if estimate is None:
        return {'estimate': None}
    true = truth.parameters
    values, std = estimate.parameters, estimate.parameters_std
    out = {'errors': report['errors'], 'bound': bound,
           'true': true.tolist(), 'estimated': values.tolist(), 'std': std.tolist(),
           'z': ((values - true) / std).tolist(), 'converged': estimate.converged,
           'physical': estimate.physical, 'condition': estimate.condition,
           'chi2_dof': estimate.chi2_dof, 'scale': estimate.scale.tolist()}
    out['efficiency'] = efficiency(report['errors'], bound)
    return out


def run_case(target: str, noise: str, seed: int, duration: float | None,
             rows: str | None = None, source_sets: tuple[str, ...] = tuple(SOURCE_SETS),
             with_bound: bool = True, manoeuvre: ManoeuvreSpec | None = None,
             sensors: str | None = None, model: str | None = None,
             window: float | None = None) -> dict:
    """One closed-loop identification run, estimated with each row-source set; with
    `manoeuvre`, the controller runs that identification manoeuvre; `sensors`, a set of
    sensor streams (scenario.SENSOR_PRESETS) instead of the scenario's."""
    from space_id_bringup.closed_loop import run_closed_loop
    from space_id_common.measurements import TargetTruth
    from space_id_common.robot import load_robot_model
    from space_id_estimator.passes import TwoPassEstimator
    from space_id_estimator.session import (
        bound_of,
        estimator_config,
        estimator_of,
        with_model,
    )

    scenario = with_overrides(load_scenario(scenario_path(target)), noise=noise, seed=seed,
                              duration=duration, sensors=sensors)
    if rows is not None:
        scenario = replace(scenario, estimator=replace(scenario.estimator, rows=rows))
    if manoeuvre is not None:
        scenario = replace(scenario, controller=replace(scenario.controller,
                                                        manoeuvre=manoeuvre))
    truth = TargetTruth.of(scenario.target)
    robot = load_robot_model()
    configs = {name: estimator_config(replace(scenario, estimator=replace(
        scenario.estimator, sources=SOURCE_SETS[name]))) for name in source_sets}
    # (the CLI checked that the navigation takes the model)
    configs = {name: with_model(c, model) for name, c in configs.items()}
    if window is not None:
        configs = {name: replace(c, window=window) for name, c in configs.items()}
    members = {name: estimator_of(robot, c) for name, c in configs.items()}
    for name, rows_of in TWO_PASS.items():
        if rows_of in configs and configs[rows_of].model == 'momentum':
            members[name] = TwoPassEstimator(robot, configs[rows_of])
    estimators = Fanout(members)
    bounds = (Fanout({name: bound_of(robot, c, truth.theta)
                      for name, c in configs.items()}) if with_bound else None)
    case = {'target': target, 'noise': noise, 'seed': seed, 'rows': scenario.estimator.rows,
            'manoeuvre': asdict(manoeuvre) if manoeuvre else None, 'sensors': sensors}
    result = run_closed_loop(scenario, robot, estimator=estimators, bound=bounds,
                             progress=False)
    if result.ending['ending'] == 'stopped':
        return {**case, 'failed': result.ending['reason']}
    sources = {}
    for name, estimator in estimators.members.items():
        rows_of = TWO_PASS.get(name, name)
        bound = bounds.members[rows_of].bounds() if bounds is not None else None
        # the end of the stream's estimate, as the node publishes it (session.final): the
        # momentum rows' of every row, the motion model's fit to convergence
        estimate = estimator.final() if name in TWO_PASS else \
            getattr(estimator, 'final_fit', estimator.solve)()
        sources[name] = {**_summary(estimate, truth, bound),
                         'all_physical': estimators.all_physical[name]}
    return {**case, 'failed': None, 'contact': result.contact, 'ending': result.ending,
            'sources': sources,
            'history': result.estimates, 'history_source': next(iter(source_sets)),
            'truth': truth}


def case_run(target: str, noise: str, seed: int, duration: float | None = None,
             rows: str | None = None, source_sets: tuple[str, ...] = tuple(SOURCE_SETS),
             manoeuvre: dict | None = None, sensors: str | None = None,
             model: str | None = None, window: float | None = None,
             history: bool = False) -> dict:
    """run_case as plain data (a campaign's task: its arguments and its answer are JSON);
    `history`: the estimates over time too."""
    result = run_case(target, noise, seed, duration, rows, tuple(source_sets),
                      manoeuvre=ManoeuvreSpec(**manoeuvre) if manoeuvre else None,
                      sensors=sensors, model=model, window=window)
    out = _public(result)
    if history and 'history' in result:
        out['history'] = result['history']
    return plain(out)


def _run_all(campaign: Campaign, cases: list[dict]) -> tuple[list[dict], list[dict]]:
    """(results of the runs that ended, failures of the ones that raised) of the cases
    (case_run's keyword arguments) as a campaign's runs."""
    runs = [Run({'experiment': campaign.label, 'target': c['target'], 'noise': c['noise'],
                 'sensors': c.get('sensors'), 'seed': f"seed{c['seed']:03d}",
                 'sets': c.get('source_sets'), 'model': c.get('model'),
                 'manoeuvre': 'manoeuvre' if c.get('manoeuvre') else None},
                'space_id_experiments.identification:case_run', plain(c)) for c in cases]
    records = campaign.run(runs)
    results = [r['result'] for r in records if r['error'] is None]
    results.sort(key=lambda r: (r['target'], NOISES.index(r['noise']), r['seed'],
                                r.get('manoeuvre') is not None))
    return results, failures(records)


def _public(result: dict) -> dict:
    """A case without its arrays (for JSON)."""
    return {k: v for k, v in result.items() if k not in ('history', 'truth')}


def run_targets(campaign: Campaign, duration: float | None = None, rows: str = 'all',
                seed: int = 1) -> dict:
    """Targets A, B, C under none / nominal / harsh noise; plots in the campaign's folder."""
    from space_id_bringup.plots import plot_estimates
    from space_id_common.measurements import TargetTruth

    cases = [{'target': t, 'noise': n, 'seed': seed, 'duration': duration, 'rows': rows,
              'history': True} for t in TARGETS for n in NOISES]
    results, failed = _run_all(campaign, cases)
    plots = []
    for r in results:
        if r['failed'] is None:
            name = f"{r['target']}_{r['noise']}"
            bound = r['sources'][r['history_source']].get('bound')
            truth = TargetTruth.of(load_scenario(scenario_path(r['target'])).target)
            history = {k: np.asarray(v) for k, v in r['history'].items()}
            plot_estimates(campaign.out / f'estimate_{name}.png', history, truth, name,
                           bound=bound)
            plots.append(f'estimate_{name}.png')
    return {'rows': rows, 'cases': [_public(r) for r in results], 'failures': failed,
            'plots': plots, 'timing': campaign.timing}


# resamples of the seeds for the efficiency's interval (fixed: the same runs, the same
# interval), and its coverage
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_COVERAGE = 0.9


def efficiency_interval(errors, bounds) -> tuple[float, float] | None:
    """The efficiency's (RMS error over RMS bound) 90 % bootstrap interval over the runs,
    resampled in pairs: with ten seeds it is known to about +-30 %, which a comparison with
    a target must allow for."""
    errors, bounds = np.asarray(errors, float), np.asarray(bounds, float)
    if len(errors) < 2 or len(bounds) != len(errors):
        return None
    rng = np.random.default_rng(0)
    pick = rng.integers(0, len(errors), (BOOTSTRAP_RESAMPLES, len(errors)))
    ratios = np.sqrt(np.mean(errors[pick]**2, axis=1) / np.mean(bounds[pick]**2, axis=1))
    tail = 50.0 * (1.0 - BOOTSTRAP_COVERAGE)
    low, high = np.percentile(ratios, [tail, 100.0 - tail])
    return float(low), float(high)


def _group_statistics(runs: list[dict]) -> dict:
    """RMS error, RMS bound and their ratio (efficiency, with its bootstrap interval) per
    parameter group."""
    out = {}
    for key in ERRORS:
        errors = np.array([r['errors'][key] for r in runs])
        bounds = np.array([r['bound'][key] for r in runs if r.get('bound')])
        rms = float(np.sqrt(np.mean(errors**2)))
        rms_bound = float(np.sqrt(np.mean(bounds**2))) if len(bounds) else None
        out[key] = {'rms': rms, 'mean': float(errors.mean()), 'max': float(errors.max()),
                    'rms_bound': rms_bound,
                    'efficiency': rms / rms_bound if rms_bound else None,
                    'efficiency_interval': efficiency_interval(errors, bounds)}
    return out


def run_calibration(campaign: Campaign, seeds: int = 20, duration: float | None = None,
                    targets: tuple[str, ...] = TARGETS, noise: str = 'nominal',
                    sensors: str | None = None,
                    source_sets: tuple[str, ...] = tuple(SOURCE_SETS),
                    model: str | None = None, window: float | None = None) -> dict:
    """`seeds` runs per target: how often the truth lies within 3 sigma of each parameter,
    and the RMS error over seeds against the RMS bound, for every row-source set; with
    `sensors`, every run with that set of sensor streams."""
    cases = [{'target': t, 'noise': noise, 'seed': s, 'duration': duration,
              'sensors': sensors, 'source_sets': list(source_sets), 'model': model,
              'window': window} for t in targets for s in range(1, seeds + 1)]
    results, failed = _run_all(campaign, cases)
    summary = {}
    for target in targets:
        done = [r for r in results if r['target'] == target and r['failed'] is None]
        summary[target] = {'runs': len(done),
                           'failed': sum(1 for r in results
                                         if r['target'] == target and r['failed']),
                           'impacts_max': max((r['contact']['impacts'] for r in done),
                                              default=None),
                           'separations': sum(r['contact']['separations_after_settle']
                                              for r in done)}
        for name in ESTIMATES:
            runs = [r['sources'][name] for r in done if name in r['sources']
                    and r['sources'][name].get('errors')]
            if not runs:
                continue
            z = np.array([r['z'] for r in runs])
            summary[target][name] = {
                'within_3sigma': dict(zip(KEYS, np.mean(np.abs(z) <= 3.0, axis=0).tolist(),
                                          strict=True)),
                'rms_z': dict(zip(KEYS, np.sqrt(np.mean(z**2, axis=0)).tolist(),
                                  strict=True)),
                'groups': _group_statistics(runs),
                'converged': sum(1 for r in runs if r['converged']),
                'all_physical': all(r['all_physical'] for r in runs),
            }
    plot = None
    if results and 'fused' in source_sets:
        from space_id_experiments.plots import plot_zscores

        plot = plot_zscores(campaign.out / 'calibration_z.png', {
            f'{t} fused': np.array([r['sources']['fused']['z'] for r in results
                                    if r['target'] == t and r['failed'] is None])
            for t in targets}, LABELS).name
    return {'seeds': seeds, 'noise': noise, 'sensors': sensors or 'scenario',
            'model': model or 'auto', 'window': window, 'sets': list(source_sets),
            'summary': summary, 'cases': results, 'failures': failed, 'plot': plot,
            'timing': campaign.timing}


EXCITATION_SETS = ('base_wrench', 'fused')
# what sets the base-wrench rows' bound: each noise channel made negligible in turn (same
# run), the sensor sigmas of the estimator's config or the navigation's covariance
QUIET = 1e-3


class _QuietNavigation:
    """A bound fed measurements whose navigation covariance is scaled (pose, twist)."""

    def __init__(self, bound, pose: float, twist: float) -> None:
        self.bound, self.pose, self.twist = bound, pose, twist

    def ingest_reading(self, reading, in_contact: bool = True) -> None:
        if reading.sensor == 'target_odom':
            values = dict(reading.values)
            values['target_pose_sigma'] = values['target_pose_sigma'] * self.pose
            values['target_twist_sigma'] = values['target_twist_sigma'] * self.twist
            reading = replace(reading, values=values)
        self.bound.ingest_reading(reading, in_contact)

    def bounds(self) -> dict:
        return self.bound.bounds()


def bound_sensitivity(target: str, seed: int = 1, duration: float | None = None) -> dict:
    """The base-wrench rows' bound at the truth with every noise channel, and with each
    channel in turn made negligible (x 1e-3), on one closed-loop run of `target`."""
    from space_id_bringup.closed_loop import run_closed_loop
    from space_id_common.measurements import TargetTruth
    from space_id_common.robot import load_robot_model
    from space_id_estimator.bound import InformationBound
    from space_id_estimator.session import estimator_config

    scenario = with_overrides(load_scenario(scenario_path(target)), noise='nominal',
                              seed=seed, duration=duration)
    robot, truth = load_robot_model(), TargetTruth.of(scenario.target)
    config = estimator_config(scenario)
    configs = {'all': (config, 1.0, 1.0),
               'base_wrench': (replace(config, wrench_sigma=tuple(
                   QUIET * np.asarray(config.wrench_sigma))), 1.0, 1.0),
               'robot_state': (replace(config, state_sigma=tuple(
                   QUIET * np.asarray(config.state_sigma))), 1.0, 1.0),
               'target_pose': (config, QUIET, 1.0), 'target_twist': (config, 1.0, QUIET)}
    members = {name: _QuietNavigation(InformationBound(robot, c, truth.theta), pose, twist)
               for name, (c, pose, twist) in configs.items()}
    run_closed_loop(scenario, robot, bound=Fanout(members), progress=False)
    return plain({'target': target, 'seed': seed,
                   'bounds': {name: {k: v for k, v in m.bounds().items() if k != 'std'}
                              for name, m in members.items()}})


def run_excitation(campaign: Campaign, seeds: int = 10, duration: float | None = None,
                   targets: tuple[str, ...] = TARGETS,
                   manoeuvre: ManoeuvreSpec | None = None) -> dict:
    """Targets A, B, C with and without the identification manoeuvre, `seeds` each under
    `nominal` noise: the Cramér-Rao bound of the base-wrench and the fused rows and the
    errors, as means over the seeds, and the contact figures."""
    manoeuvre = manoeuvre or ManoeuvreSpec()
    cases = [{'target': target, 'noise': 'nominal', 'seed': seed, 'duration': duration,
              'source_sets': list(EXCITATION_SETS),
              'manoeuvre': asdict(manoeuvre) if with_it else None}
             for target in targets for seed in range(1, seeds + 1)
             for with_it in (False, True)]
    results, failed = _run_all(campaign, cases)
    summary = {}
    for target in targets:
        summary[target] = {}
        for label, with_it in (('without', False), ('with', True)):
            runs = [r for r in results if r['target'] == target
                    and (r['manoeuvre'] is not None) == with_it and not r['failed']]
            entry = {'runs': len(runs),
                     'stopped': sum(1 for r in results if r['target'] == target and r['failed']
                                    and (r['manoeuvre'] is not None) == with_it),
                     'max_impacts': max((r['contact']['impacts'] for r in runs), default=0),
                     'separations_after_settle': sum(r['contact']['separations_after_settle']
                                                     for r in runs)}
            for name in EXCITATION_SETS:
                done = [r['sources'][name] for r in runs if r['sources'][name].get('errors')]
                entry[name] = {
                    f'{kind}_{key}': float(np.mean([d[kind][key] for d in done]))
                    for kind in ('errors', 'bound') for key in ERRORS} if done else None
            summary[target][label] = entry
        for name in EXCITATION_SETS:
            without, with_ = summary[target]['without'][name], summary[target]['with'][name]
            if without and with_:
                summary[target][f'{name}_bound_ratio'] = {
                    key: without[f'bound_{key}'] / with_[f'bound_{key}'] for key in ERRORS}
    timing = campaign.timing
    records = campaign.run([
        Run({'experiment': campaign.label, 'target': target, 'seed': 'seed001',
             'part': 'sensitivity'}, 'space_id_experiments.identification:bound_sensitivity',
            {'target': target, 'seed': 1, 'duration': duration}) for target in targets])
    sensitivity = [r['result'] for r in records if r['error'] is None]
    failed += failures(records)
    timing = {'runs': timing, 'sensitivity': campaign.timing}
    return {'seeds': seeds, 'manoeuvre': asdict(manoeuvre), 'summary': summary,
            'sensitivity': sensitivity, 'cases': results, 'failures': failed,
            'timing': timing}


def format_excitation(report: dict) -> str:
    """Per target and row-source set: mean error and bound without and with the manoeuvre."""
    m = report['manoeuvre']
    lines = [f"excitation: {report['seeds']} seeds per target, nominal noise; manoeuvre "
             f"{m['kind']} (amplitude {m['amplitude']} m, period {m['period']} s, "
             f"{m['cycles']} cycles)"]
    for target, s in report['summary'].items():
        lines.append(f'\n{target}')
        for label in ('without', 'with'):
            e = s[label]
            lines.append(f"  {label:8s} runs {e['runs']}, stopped {e['stopped']}, most impacts "
                         f"{e['max_impacts']}, separations after settling "
                         f"{e['separations_after_settle']}")
            for name in EXCITATION_SETS:
                g = e[name]
                if g is None:
                    continue
                lines.append(
                    f"    {name:12s} inertia {100 * g['errors_inertia_rel_fro']:.2f} % (bound "
                    f"{100 * g['bound_inertia_rel_fro']:.2f}), CoM "
                    f"{1e3 * g['errors_com_m']:.2f} mm ({1e3 * g['bound_com_m']:.2f}), mass "
                    f"{100 * g['errors_mass_rel']:.3f} % ({100 * g['bound_mass_rel']:.3f})")
        for name in EXCITATION_SETS:
            ratio = s.get(f'{name}_bound_ratio')
            if ratio:
                lines.append(f'  bound without / with, {name}: ' + ', '.join(
                    f'{k} {v:.2f}x' for k, v in ratio.items()))
    lines.append('\nbase-wrench inertia bound with one noise channel made negligible:')
    for item in report.get('sensitivity', []):
        lines.append(f"  {item['target']}: " + ', '.join(
            f"{name} {100 * b['inertia_rel_fro']:.2f} %" for name, b in item['bounds'].items()))
    lines += failure_lines(report)
    return '\n'.join(lines)


def format_targets(report: dict) -> str:
    """The Sec. 5.2 table: per target, noise and source set, errors against the bound;
    then true / estimated / error / 3 sigma for the fused estimate."""
    lines = [f"rows: {report['rows']}"]
    for r in report['cases']:
        head = f"\n{r['target']} noise={r['noise']} seed={r['seed']}"
        if r['failed']:
            lines.append(f'{head}: run stopped: {r["failed"]}')
            continue
        lines.append(head)
        for name, s in r['sources'].items():
            if not s.get('errors'):
                lines.append(f'  {name:13s} no estimate')
                continue
            e, b = s['errors'], s.get('bound') or {}
            lines.append(
                f"  {name:13s} mass {100 * e['mass_rel']:.3f} % (bound "
                f"{100 * b.get('mass_rel', np.nan):.3f}), CoM {1e3 * e['com_m']:.2f} mm "
                f"({1e3 * b.get('com_m', np.nan):.2f}), inertia "
                f"{100 * e['inertia_rel_fro']:.2f} % ({100 * b.get('inertia_rel_fro', np.nan):.2f}"
                f"); converged {s['converged']}, physical throughout {s['all_physical']}")
        s = r['sources'].get('fused') or next(iter(r['sources'].values()))
        if not s.get('errors'):
            continue
        lines.append(f"  {'parameter':10s} {'true':>11s} {'estimated':>11s} {'error':>11s} "
                     f"{'3 sigma':>11s} {'|z|':>6s}")
        for k, name in enumerate(LABELS):
            lines.append(f"  {name:10s} {s['true'][k]:11.4f} {s['estimated'][k]:11.4f} "
                         f"{s['estimated'][k] - s['true'][k]:11.4f} {3 * s['std'][k]:11.4f} "
                         f"{abs(s['z'][k]):6.2f}")
    lines += failure_lines(report)
    return '\n'.join(lines)


def format_calibration(report: dict) -> str:
    lines = [f"calibration: {report['seeds']} seeds per target, {report['noise']} noise, "
             f"sensors {report.get('sensors', 'scenario')}, model "
             f"{report.get('model', 'auto')}"]
    for target, s in report['summary'].items():
        lines.append(f"\n{target}: {s['runs']} runs ({s['failed']} stopped), at most "
                     f"{s.get('impacts_max')} impacts, {s.get('separations')} separations "
                     'after settling')
        for name in ESTIMATES:
            if name not in s:
                continue
            c = s[name]
            lines.append(f"  {name}: converged {c['converged']}, physical throughout "
                         f"{c['all_physical']}; truth within 3 sigma: " + ', '.join(
                             f'{k} {100 * v:.0f} %' for k, v in c['within_3sigma'].items()))
            for key, g in c['groups'].items():
                eff = '-' if g['efficiency'] is None else f"{g['efficiency']:.2f}"
                interval = g.get('efficiency_interval')
                if interval is not None:
                    eff += f' [{interval[0]:.2f}-{interval[1]:.2f}]'
                bound = '-' if g['rms_bound'] is None else f"{g['rms_bound']:.4g}"
                lines.append(f"    {key:16s} rms {g['rms']:.4g}  bound {bound}  "
                             f"efficiency {eff}  max {g['max']:.4g}")
    lines += failure_lines(report)
    return '\n'.join(lines)
