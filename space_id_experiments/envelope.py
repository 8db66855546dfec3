"""The operating envelope: generated targets unlike the paper's, run to their ending.

Each target is drawn from a seeded generator (mass 300-2000 kg, box edges 0.8-1.5 m, CoM up
to 0.15 m off the box centre, spin up to 0.2 rad/s about any axis, drift up to 0.12 m/s
with a lateral part), run in closed loop with the estimator and its bound, and reported by
its ending, contact figures, smallest manipulability, errors and bound.
"""

from functools import partial

import numpy as np

from space_id_common.paths import scenario_path
from space_id_common.scenario import Scenario, load_scenario, parse_scenario
from space_id_experiments.campaign import Campaign, Run, failure_lines, failures, plain

MASS = (300.0, 2000.0)  # kg
EDGE = (0.8, 1.5)  # m
COM_OFFSET = 0.15  # m, largest distance of the CoM from the box centre
SPIN = 0.2  # rad/s, largest
DRIFT = 0.12  # m/s, largest
LATERAL = 0.5  # largest lateral share of the drift


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def generate_target(rng: np.random.Generator) -> dict:
    """One target section (the design's schema): a box whose mass is not spread evenly."""
    mass = float(rng.uniform(*MASS))
    size = rng.uniform(*EDGE, size=3)
    offset = _unit(rng) * rng.uniform(0.0, COM_OFFSET)
    com = np.clip(size / 2 + offset, 0.05 * size, 0.95 * size)
    a, b, c = size
    box = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    # an uneven mass distribution: moments scaled by up to 20 %, principal axes turned
    moments = box * rng.uniform(0.8, 1.2, size=3)
    moments = np.minimum(moments, 0.98 * (moments.sum() - moments))  # triangle inequality
    axis, angle = _unit(rng), rng.uniform(0.0, 0.3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    inertia = rotation @ np.diag(moments) @ rotation.T
    speed = rng.uniform(0.03, DRIFT)
    lateral = rng.uniform(0.0, LATERAL)
    side = rng.uniform(0.0, 2 * np.pi)
    drift = speed * np.array([-np.sqrt(1 - lateral**2), lateral * np.cos(side),
                              lateral * np.sin(side)])
    spin = _unit(rng) * rng.uniform(0.0, SPIN)
    return {'mass': round(mass, 3), 'size': size.round(4).tolist(),
            'com': com.round(4).tolist(), 'inertia': inertia.round(4).tolist(),
            'linear_velocity': drift.round(5).tolist(),
            'angular_velocity': spin.round(5).tolist()}


def generate_scenarios(n: int, seed: int, duration: float | None = None,
                       noise: str = 'nominal') -> list[Scenario]:
    """`n` validated scenarios of generated targets (the same for the same seed)."""
    rng = np.random.default_rng(seed)
    base = load_scenario(scenario_path('paper_cube'))
    out = []
    for i in range(n):
        target = generate_target(rng)
        scenario = parse_scenario({'name': f'envelope_{seed}_{i:02d}', 'target': target,
                                   'noise': noise, 'seed': seed * 1000 + i,
                                   'duration': duration or base.duration})
        out.append(scenario)
    return out


def _time_in_contact(result) -> float:
    """Simulated seconds with the fingertips touching the target."""
    t, distance = result.history['t'], result.history['distance']
    if len(t) < 2:
        return 0.0
    return float(np.sum(distance <= 0.0) * (t[1] - t[0]))


def run_one(scenario: Scenario, model: str | None = None) -> dict:
    """One generated target run to its ending, with the estimate and its bound; `model`
    the estimator's (default: the scenario's, auto)."""
    from space_id_bringup.closed_loop import run_closed_loop
    from space_id_bringup.reports import efficiency
    from space_id_common.measurements import TargetTruth
    from space_id_common.robot import load_robot_model
    from space_id_estimator.session import bound_of, estimator_config, estimator_of, with_model

    robot = load_robot_model()
    config = with_model(estimator_config(scenario), model)
    truth = TargetTruth.of(scenario.target)
    estimator = estimator_of(robot, config)
    bound = bound_of(robot, config, truth.theta)
    result = run_closed_loop(scenario, robot, estimator=estimator, bound=bound,
                             progress=False)
    floor = bound.bounds()
    errors = (result.estimate or {}).get('errors')
    return {'name': scenario.name, 'mass': scenario.target.mass,
            'size': scenario.target.size.tolist(),
            'speed': float(np.linalg.norm(scenario.target.linear_velocity)),
            'spin': float(np.linalg.norm(scenario.target.angular_velocity)),
            'ending': result.ending, 'contact': result.contact,
            'time_in_contact': _time_in_contact(result),
            'controller': result.controller, 'errors': errors, 'bound': floor,
            'efficiency': efficiency(errors, floor) if errors else None,
            'sim_s': result.timing['sim_s']}


def generated_run(seed: int, index: int, duration: float | None = None,
                  model: str | None = None) -> dict:
    """run_one of the generator's `index`-th target of `seed` (a campaign's task: it is
    drawn again on the worker, from the same seed)."""
    return plain(run_one(generate_scenarios(index + 1, seed, duration)[index], model))


def run_envelope(campaign: Campaign, n: int = 30, seed: int = 1,
                 duration: float | None = None, model: str | None = None) -> dict:
    """`n` generated targets as a campaign's runs; a PNG summary in its folder."""
    records = campaign.run([
        Run({'experiment': campaign.label, 'generator': f'seed{seed}', 'target': f'{i:03d}',
             'model': model}, 'space_id_experiments.envelope:generated_run',
            {'seed': seed, 'index': i, 'duration': duration, 'model': model})
        for i in range(n)])
    results = [r['result'] for r in records if r['error'] is None]  # in the generator's order
    endings = {e: sum(1 for r in results if r['ending']['ending'] == e)
               for e in ('released', 'duration', 'stopped')}
    summary = {'runs': n, 'endings': endings, 'failed': n - len(results),
               'max_impacts': max((r['contact']['impacts'] for r in results), default=0),
               'separations_after_settle': sum(r['contact']['separations_after_settle']
                                               for r in results)}
    report = {'n': n, 'seed': seed, 'model': model or 'auto', 'summary': summary,
              'cases': results, 'failures': failures(records), 'plot': None,
              'timing': campaign.timing}
    if results:
        from space_id_experiments.plots import plot_envelope

        report['plot'] = plot_envelope(campaign.out / 'envelope.png', results).name
    return report


def _error_and_bound(errors: dict, bound: dict, key: str, scale: float) -> str:
    if key not in errors:
        return f"{'-':>13s}"
    return f'{scale * errors[key]:6.2f} ({scale * bound[key]:4.2f})'


def format_envelope(report: dict) -> str:
    """One line per target: what it was, how it ended, contact, margins, errors and bound."""
    s = report['summary']
    lines = [f"envelope: {report['n']} targets (seed {report['seed']}); endings "
             + ', '.join(f'{k} {v}' for k, v in s['endings'].items())
             + f"; most impacts {s['max_impacts']}; separations after settling "
             f"{s['separations_after_settle']}",
             f"{'target':15s} {'kg':>6s} {'m/s':>6s} {'rad/s':>6s} {'ending':>9s} {'t end':>6s} "
             f"{'imp':>3s} {'sep':>3s} {'contact s':>9s} {'manip':>5s} {'mass %':>13s} "
             f"{'CoM mm':>13s} {'inertia %':>13s}  reason"]
    for r in report['cases']:
        e, b, c = r['errors'] or {}, r['bound'] or {}, r['contact']
        pair = partial(_error_and_bound, e, b)
        lines.append(
            f"{r['name']:15s} {r['mass']:6.0f} {r['speed']:6.3f} {r['spin']:6.3f} "
            f"{r['ending']['ending']:>9s} {r['sim_s']:6.1f} {c['impacts']:3d} "
            f"{c['separations_after_settle']:3d} {r['time_in_contact']:9.1f} "
            f"{r['controller']['min_manipulability']:5.2f} {pair('mass_rel', 100)} "
            f"{pair('com_m', 1e3)} {pair('inertia_rel_fro', 100)}  {r['ending']['reason']}")
    lines += failure_lines(report)
    return '\n'.join(lines)


__all__ = ['format_envelope', 'generate_scenarios', 'generate_target', 'run_envelope',
           'run_one']
