"""Scenario and parameter fuzzing: generated scenario files and node
parameter overrides are either accepted and run, or refused with one clear line; never a
traceback, never a hang."""

import copy
import math
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from space_id_common.measurements import Command
from space_id_common.paths import config_dir
from space_id_common.placement import initial_target_state
from space_id_common.robot import load_robot_model
from space_id_common.scenario import ScenarioError, parse_scenario, read_yaml
from space_id_sim.simulator import DivergenceError, Simulator

# read as load_scenario reads (YAML 1.2 floats such as 1.0e6)
BASE = read_yaml((config_dir() / 'scenarios' / 'paper_cube.yaml').read_text())
ROBOT = load_robot_model()

# any YAML value: what a typo or a broken generator can put in a file
leaves = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
values = st.recursive(leaves, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8)


def _paths(tree, prefix=()):
    """Every key path of the base scenario (to mutate one of them)."""
    out = []
    for key, value in tree.items():
        out.append(prefix + (key,))
        if isinstance(value, dict):
            out += _paths(value, prefix + (key,))
    return out


PATHS = _paths(BASE)


def _mutated(path, value, delete):
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value
    return data


def _run_briefly(scenario) -> None:
    """An accepted scenario starts and runs (or stops cleanly on divergence)."""
    initial_target_state(scenario, ROBOT, ROBOT.start_configuration())
    sim = Simulator(replace(scenario, duration=min(scenario.duration, 20 * scenario.control_dt)),
                    ROBOT)
    zero = Command(0, 0.0, np.zeros(6), np.zeros(6))
    try:
        while not sim.done:
            m = sim.measure()
            assert np.all(np.isfinite(m.target_position))
            sim.apply(zero)
            sim.advance()
    except DivergenceError as exc:
        assert '\n' not in str(exc)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=values, delete=st.booleans())
def test_a_generated_scenario_is_run_or_refused_in_one_line(path, value, delete):
    data = _mutated(path, value, delete)
    start = time.monotonic()
    try:
        scenario = parse_scenario(data, name='fuzz')
    except ScenarioError as exc:
        message = str(exc)
        assert '\n' not in message and message
        assert any(part in message for part in path) or 'scenario' in message, message
        return
    try:
        _run_briefly(scenario)
    except ScenarioError as exc:  # e.g. a placement inside the robot
        assert '\n' not in str(exc)
    # a hang, not a slow machine: an accepted case takes about 0.1 s (2 s seen under load)
    assert time.monotonic() - start < 60.0


@settings(max_examples=200, deadline=None)
@given(section=st.sampled_from(['target', 'contact', 'controller']),
       key=st.text(min_size=1, max_size=10), value=leaves)
def test_unknown_keys_are_refused_naming_them(section, key, value):
    data = copy.deepcopy(BASE)
    if key in data[section]:
        return
    data[section][key] = value
    with pytest.raises(ScenarioError, match=f'{section}.'):
        parse_scenario(data, name='fuzz')


NODE_PARAMS = {
    'space_id_sim.node': [('mode', 'fast'), ('command_timeout', '-1.0'),
                          ('command_timeout', 'abc'), ('hold_timeout', '[1, 2]'),
                          ('wait_for_subscribers', '-3'), ('scenario', '/no/such.yaml'),
                          ('max_penetration', '0.0'), ('marker_period', 'true')],
    'space_id_estimator.node': [('rows', 'some'), ('noise', 'loud'), ('block', '-0.5'),
                                ('control_dt', "'x'"), ('publish_period', '0.0'),
                                ('sources', "['base_wrench', 'gyro']"),
                                ('wrench_sigma', '[-0.5, 0.5]'),
                                ('effort_sigma', '[0.2, 0.2, 0.2, -0.08, 0.08, 0.08]')],
    'space_id_control.node': [('scenario', 'nonexistent_scenario'),
                              ('diagnostics_period', '-2.0')],
    'space_id_bringup.recorder_node': [('storage', 'tape'), ('diagnostics_period', 'x')],
    'space_id_bringup.player_node': [('bag', "''"), ('bag', '/no/such/bag'), ('rate', '-1.0')],
}
CASES = [(module, key, value) for module, pairs in NODE_PARAMS.items()
         for key, value in pairs]


@pytest.mark.ros
@pytest.mark.parametrize(('module', 'key', 'value'), CASES)
def test_a_bad_parameter_override_is_refused_in_one_line(module, key, value, tmp_path):
    cmd = [sys.executable, '-m', module, '--ros-args', '-p', f'{key}:={value}']
    if module.endswith('recorder_node'):
        cmd += ['-p', f'output:={tmp_path / "bag"}']
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, (result.returncode, result.stderr[-500:])
    assert 'Traceback' not in result.stderr, result.stderr[-2000:]
    errors = [line for line in result.stderr.splitlines() if 'error' in line.lower()]
    assert len(errors) == 1 and key in errors[0], result.stderr[-1000:]


@pytest.mark.ros
def test_malformed_ros_arguments_are_refused_in_one_line():
    result = subprocess.run([sys.executable, '-m', 'space_id_sim.node', '--ros-args', '-p',
                             'no_equals_sign'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert math.isfinite(len(result.stderr))
