"""Paper Sec. 5.2 and the uncertainty check: identification runs of targets A, B and C.

`targets`: every target under every noise preset, with the table of true against estimated
values and each parameter's estimate over time with its 3-sigma band. `calibration`: many
seeds per target under `nominal` noise, counting how often the truth lies inside the
reported 3 sigma. Cases are independent closed-loop runs, spread over worker processes.
"""

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

import numpy as np

from space_id_bringup.progress import Progress
from space_id_common.parameters import KEYS, LABELS
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario, with_overrides

TARGETS = ('target_a', 'target_b', 'target_c')
NOISES = ('none', 'nominal', 'harsh')


def run_case(target: str, noise: str, seed: int, duration: float | None,
             rows: str | None = None) -> dict:
    """One closed-loop identification run; the estimate, the truth and the z-scores."""
    from space_id_bringup.closed_loop import estimator_config, run_closed_loop
    from space_id_common.robot import load_robot_model
    from space_id_control.kinematics import ArmLimitError
    from space_id_estimator.estimator import MomentumEstimator

    scenario = with_overrides(load_scenario(scenario_path(target)), noise=noise, seed=seed,
                              duration=duration)
    if rows is not None:
        scenario = replace(scenario, estimator=replace(scenario.estimator, rows=rows))
    robot = load_robot_model()
    estimator = MomentumEstimator(robot, estimator_config(scenario))
    case = {'target': target, 'noise': noise, 'seed': seed, 'rows': scenario.estimator.rows}
    try:
        result = run_closed_loop(scenario, robot, estimator=estimator, progress=False)
    except ArmLimitError as exc:
        return {**case, 'failed': str(exc)}
    estimate = estimator.solve()
    true = result.truth.parameters
    values, std = estimate.parameters, estimate.parameters_std
    return {**case, 'failed': None, 'errors': result.estimate['errors'],
            'true': true.tolist(), 'estimated': values.tolist(), 'std': std.tolist(),
            'z': ((values - true) / std).tolist(), 'converged': estimate.converged,
            'physical': estimate.physical, 'condition': estimate.condition,
            'chi2_dof': estimate.chi2_dof,
            'all_physical': bool(np.all(result.estimates['physical'])),
            'history': result.estimates, 'truth': result.truth,
            'wall_s': result.timing['wall_s']}


def _run_all(cases: list[tuple], jobs: int | None, label: str) -> list[dict]:
    """Run the cases in worker processes, with one progress line on a terminal."""
    jobs = jobs or os.cpu_count() or 1
    results = []
    with ProcessPoolExecutor(max_workers=min(jobs, len(cases))) as pool, \
            Progress(len(cases), label, unit='runs') as bar:
        futures = [pool.submit(run_case, *case) for case in cases]
        for done, future in enumerate(as_completed(futures), 1):
            results.append(future.result())
            bar.update(done, force=True)
    return sorted(results, key=lambda r: (r['target'], NOISES.index(r['noise']), r['seed']))


def _public(result: dict) -> dict:
    """A case without its arrays (for JSON)."""
    return {k: v for k, v in result.items() if k not in ('history', 'truth')}


def run_targets(out: Path | None, duration: float | None = None, jobs: int | None = None,
                rows: str = 'all', seed: int = 1) -> dict:
    """Targets A, B, C under none / nominal / harsh noise; plots in `out`."""
    from space_id_bringup.plots import plot_estimates

    cases = [(t, n, seed, duration, rows) for t in TARGETS for n in NOISES]
    results = _run_all(cases, jobs, 'targets')
    plots = []
    if out is not None:
        for r in results:
            if r['failed'] is None:
                name = f"{r['target']}_{r['noise']}"
                plots.append(str(plot_estimates(out / f'estimate_{name}.png', r['history'],
                                                r['truth'], name)))
    return {'rows': rows, 'cases': [_public(r) for r in results], 'plots': plots}


def run_calibration(out: Path | None, seeds: int = 20, duration: float | None = None,
                    jobs: int | None = None, targets: tuple[str, ...] = TARGETS) -> dict:
    """`seeds` runs per target under nominal noise: how often the truth lies within 3 sigma
    of each parameter, and the error statistics."""
    cases = [(t, 'nominal', s, duration) for t in targets for s in range(1, seeds + 1)]
    results = _run_all(cases, jobs, 'calibration')
    summary = {}
    for target in targets:
        runs = [r for r in results if r['target'] == target and r['failed'] is None]
        z = np.array([r['z'] for r in runs]).reshape(-1, len(KEYS))
        errors = {key: np.array([r['errors'][key] for r in runs])
                  for key in ('mass_rel', 'com_m', 'inertia_rel_fro')}
        summary[target] = {
            'runs': len(runs),
            'failed': sum(1 for r in results if r['target'] == target and r['failed']),
            'within_3sigma': dict(zip(KEYS, np.mean(np.abs(z) <= 3.0, axis=0).tolist(),
                                      strict=True)) if len(runs) else {},
            'errors': {key: {'mean': float(v.mean()), 'std': float(v.std()),
                             'max': float(v.max())} for key, v in errors.items()}
            if len(runs) else {},
            'converged': sum(1 for r in runs if r['converged']),
            'all_physical': all(r['all_physical'] for r in runs),
        }
    if out is not None:
        from space_id_bringup.plots import plot_zscores

        summary_plot = plot_zscores(out / 'calibration_z.png', {
            t: np.array([r['z'] for r in results if r['target'] == t and r['failed'] is None])
            for t in targets}, LABELS)
    else:
        summary_plot = None
    return {'seeds': seeds, 'summary': summary, 'cases': [_public(r) for r in results],
            'plot': str(summary_plot) if summary_plot else None}


def format_targets(report: dict) -> str:
    """The Sec. 5.2 table: per target and noise, true / estimated / error / 3 sigma."""
    lines = [f"rows: {report['rows']}"]
    for r in report['cases']:
        head = f"\n{r['target']} noise={r['noise']} seed={r['seed']}"
        if r['failed']:
            lines.append(f'{head}: run stopped: {r["failed"]}')
            continue
        e = r['errors']
        lines.append(f"{head}: mass {100 * e['mass_rel']:.3f} %, CoM {1e3 * e['com_m']:.2f} mm,"
                     f" inertia {100 * e['inertia_rel_fro']:.2f} % (Frobenius); converged "
                     f"{r['converged']}, physical throughout {r['all_physical']}")
        lines.append(f"  {'parameter':10s} {'true':>11s} {'estimated':>11s} {'error':>11s} "
                     f"{'3 sigma':>11s} {'|z|':>6s}")
        for k, name in enumerate(LABELS):
            lines.append(f"  {name:10s} {r['true'][k]:11.4f} {r['estimated'][k]:11.4f} "
                         f"{r['estimated'][k] - r['true'][k]:11.4f} {3 * r['std'][k]:11.4f} "
                         f"{abs(r['z'][k]):6.2f}")
    return '\n'.join(lines)


def format_calibration(report: dict) -> str:
    lines = [f"calibration: {report['seeds']} seeds per target, nominal noise"]
    for target, s in report['summary'].items():
        lines.append(f"\n{target}: {s['runs']} runs ({s['failed']} stopped), converged "
                     f"{s['converged']}, physical throughout: {s['all_physical']}")
        if not s['runs']:
            continue
        lines.append('  truth within 3 sigma: ' + ', '.join(
            f'{k} {100 * v:.0f} %' for k, v in s['within_3sigma'].items()))
        for key, stat in s['errors'].items():
            lines.append(f"  {key:16s} mean {stat['mean']:.4g}  std {stat['std']:.4g}  "
                         f"max {stat['max']:.4g}")
    return '\n'.join(lines)
