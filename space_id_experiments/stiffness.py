"""Paper Sec. 5.1: the paper cube with the stiffness term (K_e = 1e5) against K_e = 0.

Finding to reproduce: with stiffness the tip-target distance keeps oscillating or the target
leaves (repeated impacts, separations); without it the distance stays <= 0 after a few
impacts, the target's motion changes less, and the base wrench is smaller and smoother.
Only the stiffness differs between the two runs.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np

from space_id_bringup.closed_loop import LoopResult, controller_config, run_closed_loop
from space_id_bringup.plots import plot_runs
from space_id_common.paths import config_dir
from space_id_common.scenario import Scenario, load_scenario

STIFFNESS = 1.0e5
EARLY_WINDOW = 5.0  # s after the first contact, for the soft-contact comparison


def _change(history: dict, key: str, start: float, window: float) -> float:
    """Largest change of a vector history over [start, start + window] from its value at
    `start`: how much the contact disturbed the target."""
    t = history['t']
    values = history[key]
    inside = (t >= start) & (t <= start + window)
    reference = values[np.argmax(t >= start)]
    return float(np.linalg.norm(values[inside] - reference, axis=1).max())


def metrics(result: LoopResult) -> dict:
    """Comparison metrics of one run."""
    h, contact = result.history, result.contact
    first = contact['first_contact_time'] or 0.0
    force = np.linalg.norm(h['base_force'], axis=1)
    torque = np.linalg.norm(h['base_torque'], axis=1)
    dt = result.scenario.control_dt
    return {
        'impacts': contact['impacts'],
        'separations': contact['separations'],
        'separations_after_settle': contact['separations_after_settle'],
        'in_contact_at_end': contact['in_contact_at_end'],
        'min_distance': contact['min_distance'],
        'final_distance': float(h['distance'][-1]),
        'peak_base_force': float(force.max()),
        'peak_base_torque': float(torque.max()),
        'rms_base_force_rate': float(np.sqrt(np.mean(np.diff(force) ** 2)) / dt),
        'target_velocity_change_early': _change(h, 'target_velocity', first, EARLY_WINDOW),
        'target_angular_velocity_change_early': _change(h, 'target_angular_velocity', first,
                                                        EARLY_WINDOW),
        'target_angular_velocity_change': _change(h, 'target_angular_velocity', first,
                                                  float(h['t'][-1])),
        'saturations': result.controller['saturations'],
    }


def run_stiffness(out: Path | None, scenario: Scenario | None = None,
                  duration: float | None = None, progress: bool = True) -> dict:
    """Run both laws on the paper cube; plots go to `out` when given."""
    scenario = scenario or load_scenario(config_dir() / 'scenarios/paper_cube.yaml')
    if duration:
        scenario = replace(scenario, duration=duration)
    laws = {
        'damping (K_e = 0)': controller_config(scenario),
        f'stiffness (K_e = {STIFFNESS:g})': replace(controller_config(scenario),
                                                     stiffness=STIFFNESS),
    }
    results = {label: run_closed_loop(scenario, config=config, progress=progress)
               for label, config in laws.items()}
    report = {'scenario': scenario.name, 'duration': scenario.duration,
              'laws': {label: metrics(r) for label, r in results.items()}}
    if out is not None:
        report['plots'] = plot_runs(Path(out), {k: r.history for k, r in results.items()},
                                    prefix='stiffness_')
    return report


def format_table(report: dict) -> str:
    """The comparison as a text table, one column per law."""
    labels = list(report['laws'])
    keys = list(report['laws'][labels[0]])
    width = max(len(k) for k in keys)
    lines = [f'{"":{width}s}  ' + '  '.join(f'{label:>26s}' for label in labels)]
    for key in keys:
        cells = []
        for label in labels:
            value = report['laws'][label][key]
            cells.append(f'{value:>26.4g}' if isinstance(value, float) else f'{value!s:>26s}')
        lines.append(f'{key:{width}s}  ' + '  '.join(cells))
    return '\n'.join(lines)
