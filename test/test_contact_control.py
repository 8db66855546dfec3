"""Acceptance of the damping contact controller in the in-process closed loop."""

import json
import subprocess
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest

from space_id_bringup.closed_loop import controller_config, run_closed_loop
from space_id_common.scenario import load_scenario, with_overrides
from space_id_experiments.stiffness import STIFFNESS, metrics

pytestmark = pytest.mark.slow
# target_a is the paper cube under another name (held by the test below): its runs are the
# paper cube's, step for step, so they are not run twice
TARGETS = ('paper_cube', 'target_b', 'target_c')


def _scenario(repo_root: Path, name: str, **changes):
    return replace(load_scenario(repo_root / f'config/scenarios/{name}.yaml'), **changes)


@pytest.mark.parametrize('noise', ['none', 'nominal'])
@pytest.mark.parametrize('name', TARGETS)
def test_damping_law_makes_soft_contact_and_keeps_it(repo_root, name, noise):
    result = run_closed_loop(_scenario(repo_root, name, noise=noise), progress=False)
    contact, ctrl = result.contact, result.controller
    assert 1 <= contact['impacts'] <= 5
    assert contact['separations_after_last_impact'] == 0, contact
    assert contact['in_contact_at_end']
    assert ctrl['max_base_position_error'] <= 0.05
    assert ctrl['max_base_attitude_error_deg'] <= 1.0
    assert ctrl['saturations'] == 0
    assert ctrl['phase'] == 'maintain'
    # the run really exchanged momentum: the CoM's approach speed (along -x) was taken out
    v = result.history['target_com_velocity']
    assert v[0, 0] < -0.05
    assert v[-1, 0] > 0.5 * v[0, 0]


def test_poses_alone_keep_the_contact_while_the_face_is_chased(repo_root):
    """Poses alone (5 Hz, 100 ms late, `nominal`): target B's face recedes faster than the
    preload's terminal speed and is chased on the fitted twist. With none of the preload
    kept while chasing, the tip only kisses the face: each of the 46 runs of A, B and C
    measured lost it (1-3 mm gaps); with `pose_chase_force` it stays on. Seed 16 lost it at
    32.5 s when the gap was read on the fitted pose brought forward."""
    scenario = with_overrides(_scenario(repo_root, 'target_b'), seed=16, duration=36.0,
                              sensors='pose_only')
    kept = run_closed_loop(scenario, progress=False).contact
    assert kept['impacts'] == 1 and kept['separations_after_settle'] == 0, kept
    config = replace(controller_config(scenario), pose_chase_force=0.0)
    kissed = run_closed_loop(scenario, config=config, progress=False).contact
    assert kissed['separations_after_settle'] > 0, kissed


def test_target_a_is_the_paper_cube_under_another_name(repo_root):
    """Every field of the two scenarios but the name is equal: a run of one is a run of the
    other (the acceptance above covers both)."""
    cube = _scenario(repo_root, 'paper_cube')
    target_a = _scenario(repo_root, 'target_a')
    assert target_a.name == 'target_a'
    assert _same(asdict(replace(target_a, name=cube.name)), asdict(cube))
    assert not _same(asdict(replace(_scenario(repo_root, 'target_b'), name=cube.name)),
                     asdict(cube))


def _same(a, b) -> bool:
    """Equal nests of dicts, sequences, arrays and plain values (arrays element by
    element, exactly)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k])
                                                                    for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(
            _same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


@pytest.fixture(scope='module')
def laws(repo_root):
    scenario = _scenario(repo_root, 'paper_cube', noise='nominal', duration=30.0)
    damping = run_closed_loop(scenario, progress=False)
    stiff = run_closed_loop(scenario, config=replace(controller_config(scenario),
                                                     stiffness=STIFFNESS), progress=False)
    return metrics(damping), metrics(stiff), stiff


def test_stiffness_law_separates_and_hits_harder(laws):
    damping, stiff, stiff_run = laws
    target_left = stiff['final_distance'] > 0.1 and not stiff['in_contact_at_end']
    assert stiff['separations'] >= 3 or target_left
    assert stiff['separations'] > damping['separations']
    assert stiff['peak_base_force'] > damping['peak_base_force']
    assert (stiff['target_angular_velocity_change']
            > damping['target_angular_velocity_change'])
    assert stiff_run.contact['first_contact_time'] is not None


def test_damping_law_is_soft_contact(laws):
    damping, stiff, _ = laws
    assert damping['target_velocity_change_early'] < stiff['target_velocity_change_early']
    assert (damping['target_angular_velocity_change_early']
            < stiff['target_angular_velocity_change_early'])


def test_target_beyond_the_workspace_ends_the_run_clearly(tmp_path):
    path = tmp_path / 'heavy.yaml'
    path.write_text('name: heavy_fast\nduration: 10.0\nnoise: none\ntarget:\n'
                    '  mass: 5000.0\n  com: [0.5, 0.5, 0.5]\n'
                    '  inertia: [[833, 0, 0], [0, 833, 0], [0, 0, 833]]\n'
                    '  linear_velocity: [-0.6, 0, 0]\n  angular_velocity: [0, 0, 0]\n')
    run = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'run', str(path),
                          '--json'], capture_output=True, text=True, timeout=300)
    assert run.returncode == 3, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('space-id: run stopped:')
    assert 'workspace' in lines[0] and 'Traceback' not in run.stderr
    # the report is still written: a stop is an ending, the failing one
    report = json.loads(run.stdout)
    assert report['ending']['ending'] == 'stopped'
    assert report['ending']['reason'] in lines[0]
    assert report['timing']['sim_s'] < 10.0


def test_run_json_follows_the_command_line_contract(repo_root, tmp_path):
    scenario = repo_root / 'config/scenarios/paper_cube.yaml'
    short = tmp_path / 'short.yaml'
    short.write_text(scenario.read_text().replace('duration: 60.0', 'duration: 2.0'))
    run = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'run', str(short),
                          '--json', '--out', str(tmp_path / 'out')], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert {'impacts', 'separations_after_settle', 'min_distance'} <= set(report['contact'])
    assert {'sim_s', 'wall_s'} <= set(report['timing'])
    assert report['timing']['sim_s'] == pytest.approx(2.0)
    assert report['contact']['impacts'] >= 1
    assert report['ending'] == {'ending': 'duration', 'reason': 'ran the 2.0 s of the scenario'}
    assert {'min_manipulability', 'min_joint_margin', 'min_travel_left',
            'release_time'} <= set(report['controller'])
    written = json.loads((tmp_path / 'out/results.json').read_text())
    assert written['contact'] == report['contact']
    for png in report['plots']:
        assert Path(png).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert np.isfinite(report['contact']['min_distance'])
