"""The physics step size: each physics check (space_id_sim.verification) and the closed-loop
contact figures as functions of physics_dt and the integrator, with the cost of each step,
so the largest step that keeps every check within its test bound can be chosen.

    python benchmarks/step_size.py [--json] [--plot docs/step_size.png]
    python benchmarks/step_size.py --from docs/results/step_size.json --markdown

Costs are counted (physics evaluations per simulated second) or, for wall time, ratios to the
default step measured in the same run; no absolute time is reported (the machine is shared).
"""

import argparse
import functools
import json
import re
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import space_id_bringup.closed_loop as closed_loop
import space_id_sim.world as world_module
from space_id_bringup.closed_loop import run_closed_loop
from space_id_common.paths import config_dir
from space_id_common.scenario import Scenario, load_scenario
from space_id_sim.simulator import DivergenceError, Simulator
from space_id_sim.verification import elastic_energy_change, head_on_rebound, momentum_drift
from space_id_sim.world import INTEGRATORS

ROOT = Path(__file__).resolve().parent.parent
STEPS_MS = (0.25, 0.5, 1.0, 1.25, 2.5, 5.0)  # candidates; only divisors of control_dt run
DEFAULT_DT, DEFAULT_INTEGRATOR = 0.0005, 'midpoint'
DRIFT_SECONDS = 20.0
LOOP_SCENARIOS = ('paper_cube', 'target_a', 'target_b', 'target_c')
LOOP_NOISE = ('none', 'nominal')
LOOP_SECONDS, LOOP_SEED = 20.0, 1
LOOP_COUNTS = ('impacts', 'separations', 'separations_after_settle',
               'separations_after_last_impact', 'in_contact_at_end')
LOOP_DISTANCES = ('min_distance', 'max_distance_after_contact')
# the physics checks: (figure, key in its result, the assert in test/test_physics.py)
PHYSICS_TEST = 'test/test_physics.py'
PHYSICS_BOUNDS = (
    ('momentum_drift_linear', 'momentum_drift', 'linear', "drift['linear'] <="),
    ('momentum_drift_angular', 'momentum_drift', 'angular', "drift['angular'] <="),
    ('elastic_energy_change', 'elastic_impact', 'relative_change',
     "energy['relative_change'] <="),
    ('head_on_robot_error', 'head_on_rebound', 'robot_error', "rebound['robot_error'] <="),
    ('head_on_target_error', 'head_on_rebound', 'target_error', "rebound['target_error'] <="),
)
# the closed-loop acceptance test (run there for the scenario's 60 s; here for 20 s)
LOOP_TEST = 'test/test_contact_control.py'
LOOP_CHECKS: tuple[tuple[str, str, Callable], ...] = (
    ('impacts_1_to_5', "1 <= contact['impacts'] <= 5",
     lambda r: 1 <= r.contact['impacts'] <= 5),
    ('no_separation_after_last_impact', "contact['separations_after_last_impact'] == 0",
     lambda r: r.contact['separations_after_last_impact'] == 0),
    ('in_contact_at_end', "assert contact['in_contact_at_end']",
     lambda r: bool(r.contact['in_contact_at_end'])),
    ('base_position_error', "ctrl['max_base_position_error'] <= 0.05",
     lambda r: r.controller['max_base_position_error'] <= 0.05),
    ('base_attitude_error', "ctrl['max_base_attitude_error_deg'] <= 1.0",
     lambda r: r.controller['max_base_attitude_error_deg'] <= 1.0),
    ('no_saturations', "ctrl['saturations'] == 0",
     lambda r: r.controller['saturations'] == 0),
    ('maintain_phase', "ctrl['phase'] == 'maintain'",
     lambda r: r.controller['phase'] == 'maintain'),
    ('approach_speed_taken_out', 'v[-1, 0] > 0.5 * v[0, 0]',
     lambda r: (r.history['target_com_velocity'][0, 0] < -0.05
                and r.history['target_com_velocity'][-1, 0]
                > 0.5 * r.history['target_com_velocity'][0, 0])),
)


def progress(message: str) -> None:
    """A progress line on stderr (stdout is kept for the JSON)."""
    print(f'[step_size] {message}', file=sys.stderr, flush=True)


def _source_line(path: str, text: str) -> tuple[int, str]:
    """Line number and text of the first line of `path` (from the repository) containing
    `text`: the bounds are read from the tests, so they cannot drift from them."""
    for number, line in enumerate((ROOT / path).read_text().splitlines(), start=1):
        if text in line:
            return number, line.strip()
    raise LookupError(f'{path}: no line contains {text!r}')


def test_bounds() -> dict:
    """Each physics check's bound as the test asserts it, with its file:line."""
    out = {}
    for name, figure, key, text in PHYSICS_BOUNDS:
        number, line = _source_line(PHYSICS_TEST, text)
        bound = float(re.search(r'<=\s*([0-9.eE+-]+)', line).group(1))
        out[name] = {'figure': f'{figure}.{key}', 'bound': bound,
                     'source': f'{PHYSICS_TEST}:{number}'}
    return out


def loop_test_checks() -> dict:
    """The closed-loop acceptance checks applied to every run, with their file:line."""
    return {name: {'assert': text, 'source': f'{LOOP_TEST}:{_source_line(LOOP_TEST, text)[0]}'}
            for name, text, _ in LOOP_CHECKS}


def physics_steps(control_dt: float) -> list[float]:
    """The candidate steps (s) that divide the control period."""
    steps = []
    for ms in STEPS_MS:
        ratio = control_dt / (ms * 1e-3)
        if abs(ratio - round(ratio)) < 1e-9:
            steps.append(ms * 1e-3)
    return steps


def with_step(scenario: Scenario, physics_dt: float) -> Scenario:
    """The scenario at another physics step (`substeps` is a property: it follows)."""
    stepped = replace(scenario, physics_dt=physics_dt)
    if abs(stepped.substeps * physics_dt - stepped.control_dt) > 1e-12:
        raise ValueError(f'physics_dt {physics_dt} does not divide {stepped.control_dt}')
    return stepped


class _CountingPinocchio:
    """pinocchio as space_id_sim.world sees it, counting the aba calls per model."""

    def __init__(self, module, robot_model) -> None:
        self._module, self._robot_model = module, robot_model
        self.robot_aba = self.target_aba = 0

    def __getattr__(self, name):
        return getattr(self._module, name)

    def aba(self, model, *args):
        if model is self._robot_model:
            self.robot_aba += 1
        else:
            self.target_aba += 1
        return self._module.aba(model, *args)


def count_evaluations(scenario: Scenario, integrator: str, periods: int = 10) -> dict:
    """Count what one physics step evaluates (aba of each body, contact evaluations) over a
    few control periods, to check the per-step figures read from world.py."""
    sim = Simulator(replace(scenario, noise='none'), integrator=integrator)
    world = sim.world
    counter = _CountingPinocchio(world_module.pin, world.model)
    contact = world._contact
    calls = {'contact': 0, 'broadphase': 0}

    def counted_contact(*args):
        calls['contact'] += 1
        return contact(*args)

    broadphase = world._broadphase

    def counted_broadphase():
        calls['broadphase'] += 1
        return broadphase()

    world._contact, world._broadphase = counted_contact, counted_broadphase
    world_module.pin = counter
    try:
        for _ in range(periods):
            sim.advance()
    finally:
        world_module.pin = counter._module
        del world._contact, world._broadphase
    steps = periods * scenario.substeps
    return {'robot_aba_per_step': counter.robot_aba / steps,
            'target_aba_per_step': counter.target_aba / steps,
            'contact_per_step': calls['contact'] / steps,
            'broadphase_per_control_period': calls['broadphase'] / periods}


def cost(physics_dt: float, control_dt: float, counted: dict) -> dict:
    """Physics evaluations per simulated second at a step, from the counted per-step figures
    (one aba is one articulated-body pass of one body; the broadphase is per control period).
    """
    steps = 1.0 / physics_dt
    aba = steps * (counted['robot_aba_per_step'] + counted['target_aba_per_step'])
    return {'steps_per_s': steps, 'aba_per_s': aba,
            'contact_per_s': steps * counted['contact_per_step'],
            'broadphase_per_s': counted['broadphase_per_control_period'] / control_dt}


def _timed(function: Callable, *args) -> tuple:
    wall, cpu = time.perf_counter(), time.process_time()
    result = function(*args)
    return result, time.perf_counter() - wall, time.process_time() - cpu


def measure_physics(cube: Scenario, steps: list[float],
                    bounds: dict) -> tuple[list[dict], dict, dict]:
    """Every physics check at every step and integrator, its bounds, its counted cost and the
    wall (and CPU) time of the momentum drift run relative to the default step."""
    counted = {name: count_evaluations(cube, name) for name in INTEGRATORS}
    default = cost(DEFAULT_DT, cube.control_dt, counted[DEFAULT_INTEGRATOR])
    rows, times = [], {}
    for integrator in INTEGRATORS:
        for dt in steps:
            progress(f'physics checks: {dt * 1e3:g} ms, {integrator}')
            scenario = with_step(cube, dt)
            drift, wall, cpu = _timed(momentum_drift, scenario, DRIFT_SECONDS, integrator)
            times[(dt, integrator)] = (wall, cpu)
            figures = {'momentum_drift': drift,
                       'elastic_impact': elastic_energy_change(scenario, integrator),
                       'head_on_rebound': head_on_rebound(dt, integrator)}
            within = {name: figures[b['figure'].split('.')[0]][b['figure'].split('.')[1]]
                      <= b['bound'] for name, b in bounds.items()}
            # what the tests assert besides the bounds: the checks must not be trivial
            valid = {'momentum_drift': drift['impacts'] >= 1 and drift['robot_share'] > 0.1,
                     'elastic_impact': figures['elastic_impact']['impacts'] >= 1
                     and figures['elastic_impact']['separations'] >= 1
                     and figures['elastic_impact']['robot_share'] > 1e-3,
                     'head_on_rebound': figures['head_on_rebound']['impacts'] == 1
                     and figures['head_on_rebound']['separations'] == 1}
            c = cost(dt, cube.control_dt, counted[integrator])
            c['aba_relative_to_default'] = c['aba_per_s'] / default['aba_per_s']
            c['contact_relative_to_default'] = c['contact_per_s'] / default['contact_per_s']
            rows.append({'physics_dt': dt, 'integrator': integrator,
                         'substeps': scenario.substeps, **figures, 'within': within,
                         'valid': valid,
                         'all_within': all(within.values()) and all(valid.values()),
                         'cost': c})
    progress('physics checks: the default step again (wall-time reference)')
    _, wall, cpu = _timed(momentum_drift, with_step(cube, DEFAULT_DT), DRIFT_SECONDS,
                          DEFAULT_INTEGRATOR)
    first_wall, first_cpu = times[(DEFAULT_DT, DEFAULT_INTEGRATOR)]
    reference_wall, reference_cpu = (first_wall + wall) / 2, (first_cpu + cpu) / 2
    for row in rows:
        w, c = times[(row['physics_dt'], row['integrator'])]
        row['cost']['drift_wall_relative_to_default'] = w / reference_wall
        row['cost']['drift_cpu_relative_to_default'] = c / reference_cpu
    return rows, counted, {'default_repeat_wall_ratio': wall / first_wall,
                           'default_repeat_cpu_ratio': cpu / first_cpu}


def _loop_figures(result) -> dict:
    contact = result.contact
    return {**{key: contact[key] for key in LOOP_COUNTS + LOOP_DISTANCES},
            'first_contact_time': contact['first_contact_time'],
            'phase': result.controller['phase'],
            'max_base_position_error': result.controller['max_base_position_error'],
            'max_base_attitude_error_deg': result.controller['max_base_attitude_error_deg'],
            'saturations': result.controller['saturations']}


def _closed_loop(scenario: Scenario, integrator: str):
    """run_closed_loop with the simulator's integrator chosen: it builds its Simulator with
    the default one, so for another the name it uses is bound to one with `integrator` set,
    for this call only."""
    if integrator == DEFAULT_INTEGRATOR:
        return run_closed_loop(scenario, progress=False)
    original = closed_loop.Simulator
    closed_loop.Simulator = functools.partial(original, integrator=integrator)
    try:
        return run_closed_loop(scenario, progress=False)
    finally:
        closed_loop.Simulator = original


def _loop_run(scenario: Scenario, physics_dt: float, integrator: str) -> tuple[dict, tuple]:
    """One closed-loop run: its figures and acceptance checks (or how it failed), and its
    wall and CPU time."""
    progress(f'closed loop: {scenario.name}, noise {scenario.noise}, '
             f'{physics_dt * 1e3:g} ms, {integrator}')
    row = {'scenario': scenario.name, 'noise': scenario.noise, 'physics_dt': physics_dt,
           'integrator': integrator, 'diverged': False, 'error': None}
    try:
        result, wall, cpu = _timed(_closed_loop, with_step(scenario, physics_dt), integrator)
    except DivergenceError as exc:
        row.update(diverged=True, error=str(exc))
        progress(f'  diverged: {exc}')
        return row, (None, None)
    except Exception as exc:  # recorded, so the sweep goes on
        row.update(error=f'{type(exc).__name__}: {exc}')
        progress(f'  failed: {row["error"]}')
        return row, (None, None)
    row['figures'] = _loop_figures(result)
    row['test_checks'] = {check: bool(test(result)) for check, _, test in LOOP_CHECKS}
    return row, (wall, cpu)


def _compare(row: dict, times: tuple, reference: dict, reference_times: tuple) -> dict:
    """The run against the default step's run of the same scenario and noise: the same
    counts, the change of the distances, the time ratios."""
    if 'figures' not in row or 'figures' not in reference:
        row['counts_unchanged'] = False
        return row
    ours, theirs = row['figures'], reference['figures']
    row['counts_unchanged'] = all(ours[k] == theirs[k] for k in LOOP_COUNTS)
    row['distance_change_mm'] = {k: None if ours[k] is None or theirs[k] is None
                                 else (ours[k] - theirs[k]) * 1e3 for k in LOOP_DISTANCES}
    row['wall_relative_to_default'] = times[0] / reference_times[0]
    row['cpu_relative_to_default'] = times[1] / reference_times[1]
    return row


def measure_closed_loop(steps: list[float], extra: list[tuple[float, str]]) -> list[dict]:
    """The closed-loop contact figures of every scenario and noise preset at every step with
    the midpoint integrator (the simulator's default), and at the `extra` (step, integrator)
    pairs, each compared with the default step's run."""
    rows = []
    for name in LOOP_SCENARIOS:
        base = load_scenario(config_dir() / 'scenarios' / f'{name}.yaml')
        for noise in LOOP_NOISE:
            scenario = replace(base, noise=noise, duration=LOOP_SECONDS, seed=LOOP_SEED)
            runs = {(dt, DEFAULT_INTEGRATOR): _loop_run(scenario, dt, DEFAULT_INTEGRATOR)
                    for dt in steps}
            runs.update({(dt, integrator): _loop_run(scenario, dt, integrator)
                         for dt, integrator in extra})
            reference, reference_times = runs[(DEFAULT_DT, DEFAULT_INTEGRATOR)]
            rows += [_compare(row, times, reference, reference_times)
                     for row, times in runs.values()]
    return rows


def recommend(physics: list[dict], loop: list[dict]) -> dict:
    """For each integrator, the steps whose every physics check is within its bound, and the
    largest of them whose closed-loop runs (where measured) all keep the default step's
    counts, pass the acceptance checks and do not diverge."""
    out = {}
    for integrator in INTEGRATORS:
        within, passing = [], []
        for row in (r for r in physics if r['integrator'] == integrator):
            dt = row['physics_dt']
            if not row['all_within']:
                continue
            within.append(dt)
            runs = [r for r in loop if r['physics_dt'] == dt and r['integrator'] == integrator]
            if runs and all('figures' in r and r['counts_unchanged']
                            and all(r['test_checks'].values()) for r in runs):
                passing.append(dt)
        measured = sorted({r['physics_dt'] for r in loop if r['integrator'] == integrator})
        out[integrator] = {'physics_within_dts': within, 'closed_loop_dts': measured,
                           'passing_dts': passing,
                           'largest_passing_dt': max(passing) if passing else None}
    return out


def measure() -> dict:
    """Every figure of the step-size study, as one JSON-ready object."""
    cube = load_scenario(config_dir() / 'scenarios' / 'paper_cube.yaml')
    steps = physics_steps(cube.control_dt)
    bounds = test_bounds()
    physics, counted, noise = measure_physics(cube, steps, bounds)
    # the other integrators in the closed loop too, at their largest step within every
    # bound (when it is larger than the midpoint's): the one that could be cheaper
    midpoint = [r['physics_dt'] for r in physics
                if r['integrator'] == DEFAULT_INTEGRATOR and r['all_within']]
    extra = []
    for integrator in INTEGRATORS:
        within = [r['physics_dt'] for r in physics
                  if r['integrator'] == integrator and r['all_within']]
        if integrator != DEFAULT_INTEGRATOR and within and max(within) > max(midpoint,
                                                                             default=0.0):
            extra.append((max(within), integrator))
    loop = measure_closed_loop(steps, extra)
    return {'control_dt': cube.control_dt, 'physics_dts': steps,
            'integrators': list(INTEGRATORS),
            'default': {'physics_dt': DEFAULT_DT, 'integrator': DEFAULT_INTEGRATOR},
            'drift_seconds': DRIFT_SECONDS,
            'closed_loop_setup': {'scenarios': list(LOOP_SCENARIOS), 'noise': list(LOOP_NOISE),
                                  'duration': LOOP_SECONDS, 'seed': LOOP_SEED,
                                  'midpoint_dts': steps,
                                  'extra': [{'physics_dt': dt, 'integrator': i}
                                            for dt, i in extra]},
            'bounds': bounds, 'closed_loop_checks': loop_test_checks(),
            'counted_per_step': counted, 'timing_noise': noise,
            'physics': physics, 'closed_loop': loop,
            'recommendation': recommend(physics, loop)}


# ------------------------------------------------------------------------ output
def plot(result: dict, path: Path) -> Path:
    """Head-on rebound error and momentum drift against the step, log-log, one line per
    integrator (the worse of the two components each bound applies to), bounds dashed."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    bounds = result['bounds']
    panels = (
        ('head-on rebound error (worse of robot, target)', 'head_on_rebound',
         ('robot_error', 'target_error'), ('head_on_robot_error', 'head_on_target_error')),
        (f'momentum drift over {result["drift_seconds"]:g} s (worse of linear, angular)',
         'momentum_drift', ('linear', 'angular'),
         ('momentum_drift_linear', 'momentum_drift_angular')),
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (title, figure, keys, bound_names) in zip(axes, panels, strict=True):
        for integrator, marker in zip(result['integrators'], ('o', 's'), strict=False):
            rows = [r for r in result['physics'] if r['integrator'] == integrator]
            dt = [r['physics_dt'] * 1e3 for r in rows]
            worst = [max(r[figure][k] for k in keys) for r in rows]
            ax.loglog(dt, worst, marker + '-', lw=1.4, label=integrator)
        for value in sorted({bounds[name]['bound'] for name in bound_names}):
            sources = ', '.join(bounds[n]['source'] for n in bound_names
                                if bounds[n]['bound'] == value)
            ax.axhline(value, color='k', ls='--', lw=1.0, label=f'test bound {value:g}'
                       f' ({sources})')
        ax.axvline(result['default']['physics_dt'] * 1e3, color='0.6', ls=':', lw=1.0,
                   label='default step')
        ticks = [dt * 1e3 for dt in result['physics_dts']]
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xticks(ticks, [f'{t:g}' for t in ticks])
        ax.set_xlabel('physics step [ms]')
        ax.set_ylabel('relative error')
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which='both')
        ax.legend(loc='best', fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _e(x: float) -> str:
    return f'{x:.2e}'


def _range(values: list[float], digits: int) -> str:
    low, high = min(values), max(values)
    return f'{low:+.{digits}f}' if low == high else f'{low:+.{digits}f} to {high:+.{digits}f}'


def loop_summary(result: dict) -> str:
    """One row per step and integrator over all the closed-loop runs (scenarios x noise)."""
    lines = ['| step [ms] | integrator | runs | diverged | counts as default '
             '| acceptance checks | impacts | separations after settle '
             '| min distance change [mm] | max after contact change [mm] '
             '| CPU × (median, range) |', '|' + '---|' * 11]
    keys = sorted({(r['physics_dt'], r['integrator']) for r in result['closed_loop']},
                  key=lambda k: (k[1] != DEFAULT_INTEGRATOR, k[0]))
    for dt, integrator in keys:
        runs = [r for r in result['closed_loop']
                if r['physics_dt'] == dt and r['integrator'] == integrator]
        done = [r for r in runs if 'figures' in r]
        counts = sum(r['counts_unchanged'] for r in runs)
        checks = sum(all(r['test_checks'].values()) for r in done)
        cpu = sorted(r['cpu_relative_to_default'] for r in done)
        change = {k: [r['distance_change_mm'][k] for r in done
                      if r['distance_change_mm'][k] is not None] for k in LOOP_DISTANCES}
        impacts, after = ({r['figures'][k] for r in done}
                          for k in ('impacts', 'separations_after_settle'))
        lines.append(
            f'| {dt * 1e3:g} | {integrator} | {len(runs)} '
            f'| {sum(r["diverged"] for r in runs)} | {counts}/{len(runs)} '
            f'| {checks}/{len(runs)} | {", ".join(map(str, sorted(impacts)))} '
            f'| {", ".join(map(str, sorted(after)))} '
            f'| {_range(change["min_distance"], 4)} '
            f'| {_range(change["max_distance_after_contact"], 4)} '
            f'| {statistics.median(cpu):.2f} ({cpu[0]:.2f}–{cpu[-1]:.2f}) |')
    return '\n'.join(lines)


def markdown(result: dict, runs: bool = False) -> str:
    """The tables of docs/step_size.md, rendered from a recorded result: the physics checks
    and the closed-loop summary (and every closed-loop run, if `runs`)."""
    mark = {True: '', False: ' ✗'}
    lines = ['| step [ms] | integrator | drift linear | drift angular | elastic ΔE/E '
             '| head-on robot | head-on target | all within | aba/s | contact/s '
             '| drift wall × | drift CPU × |', '|' + '---|' * 12]
    for r in result['physics']:
        within = r['within']
        lines.append(
            f'| {r["physics_dt"] * 1e3:g} | {r["integrator"]} '
            f'| {_e(r["momentum_drift"]["linear"])}{mark[within["momentum_drift_linear"]]} '
            f'| {_e(r["momentum_drift"]["angular"])}{mark[within["momentum_drift_angular"]]} '
            f'| {_e(r["elastic_impact"]["relative_change"])}'
            f'{mark[within["elastic_energy_change"]]} '
            f'| {_e(r["head_on_rebound"]["robot_error"])}{mark[within["head_on_robot_error"]]} '
            f'| {_e(r["head_on_rebound"]["target_error"])}'
            f'{mark[within["head_on_target_error"]]} '
            f'| {"yes" if r["all_within"] else "no"} '
            f'| {r["cost"]["aba_per_s"]:.0f} | {r["cost"]["contact_per_s"]:.0f} '
            f'| {r["cost"]["drift_wall_relative_to_default"]:.2f} '
            f'| {r["cost"]["drift_cpu_relative_to_default"]:.2f} |')
    lines += ['', loop_summary(result)]
    if not runs:
        return '\n'.join(lines)
    lines += ['', '| scenario | noise | step [ms] | integrator | impacts | separations '
              '| after settle | min distance [mm] | max after contact [mm] '
              '| counts as default | acceptance checks | CPU × |', '|' + '---|' * 12]
    for r in result['closed_loop']:
        head = (f'| {r["scenario"]} | {r["noise"]} | {r["physics_dt"] * 1e3:g} '
                f'| {r["integrator"]} ')
        if 'figures' not in r:
            what = 'diverged' if r['diverged'] else 'failed'
            lines.append(head + f'| {what}: {r["error"]} | | | | | | | |')
            continue
        f = r['figures']
        after = f['max_distance_after_contact']
        failed = [k for k, ok in r['test_checks'].items() if not ok]
        lines.append(
            head + f'| {f["impacts"]} | {f["separations"]} | {f["separations_after_settle"]} '
            f'| {f["min_distance"] * 1e3:.3f} '
            f'| {"—" if after is None else f"{after * 1e3:.4f}"} '
            f'| {"yes" if r["counts_unchanged"] else "no"} '
            f'| {"pass" if not failed else "fail: " + ", ".join(failed)} '
            f'| {r["cpu_relative_to_default"]:.2f} |')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', type=Path, metavar='PNG', help='write the plot here')
    parser.add_argument('--from', dest='recorded', type=Path, metavar='JSON',
                        help='use a recorded result (docs/results/step_size.json) instead of '
                             'measuring')
    parser.add_argument('--markdown', action='store_true', help='print the Markdown tables')
    parser.add_argument('--runs', action='store_true',
                        help='with --markdown: also every closed-loop run')
    args = parser.parse_args(argv)
    if args.recorded:
        data = json.loads(args.recorded.read_text())
        result = data.get('output', data)
    else:
        result = measure()
    if args.plot:
        progress(f'plot: {plot(result, args.plot)}')
    if args.markdown:
        print(markdown(result, args.runs))
    elif args.json:
        print(json.dumps(result))
    elif not args.recorded:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
