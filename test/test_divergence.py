"""Divergence: a non-finite state or an implausibly deep contact stops the
simulator with a message naming the step, the bodies and the value; the recorder still
closes its bag."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from bagtools import mcap_topic_counts, topic_counts
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosgraph import short_scenario

from space_id_common.exit_codes import ExitCode
from space_id_common.robot import load_robot_model
from space_id_common.scenario import load_scenario
from space_id_sim.simulator import DivergenceError, Simulator


def _soft(scenario):
    """A contact law far too soft for a 1000 kg cube: the fingertips sink in."""
    return replace(scenario, contact=replace(scenario.contact, stiffness=1e2, damping=0.0))


def _run(sim):
    from space_id_common.measurements import Command

    zero = Command(0, 0.0, np.zeros(6), np.zeros(6))
    while not sim.done:
        sim.measure()
        sim.apply(zero)
        sim.advance()


def test_a_deep_penetration_stops_the_simulator_naming_sphere_step_and_depth(repo_root):
    scenario = _soft(load_scenario(repo_root / 'config/scenarios/paper_cube.yaml'))
    sim = Simulator(replace(scenario, duration=2.0), load_robot_model(), max_penetration=0.005)
    with pytest.raises(DivergenceError, match=r'step \d+ \(t = .* s\): robot sphere '
                       r'fingertip_\w+ is 0\.00\d+ m inside the target \(bound 0\.005 m\)'):
        _run(sim)


def test_a_non_finite_state_stops_the_simulator(repo_root):
    scenario = load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')
    sim = Simulator(replace(scenario, duration=1.0), load_robot_model())
    sim.world.v_target[4] = np.inf
    with pytest.raises(DivergenceError,
                       match=r'step 0 \(t = 0\.0000 s\): non-finite .*target velocity'):
        _run(sim)


@pytest.mark.ros
@pytest.mark.slow
def test_the_demo_stops_on_divergence_and_the_bag_is_complete(tmp_path):
    scenario = short_scenario(tmp_path, 4.0)
    text = scenario.read_text().replace('stiffness: 1.0e6, damping: 100.0',
                                        'stiffness: 1.0e2, damping: 0.0')
    scenario.write_text(text)
    out = tmp_path / 'run'
    result = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'demo',
                             str(scenario), '--out', str(out)], capture_output=True,
                            text=True, timeout=180)
    assert result.returncode != 0
    assert f'sim exited with status {ExitCode.DIVERGED}' in result.stderr
    assert 'inside the target' in result.stderr
    bag = out / 'bag'
    counts = topic_counts(bag)  # metadata written: the bag was closed
    assert counts == mcap_topic_counts(bag)
    assert counts['/joint_states'] > 0
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        diag = [c for c in reader.connections if c.topic == '/diagnostics']
        states = [kv.value for c, _, raw in reader.messages(connections=diag)
                  for status in reader.deserialize(raw, c.msgtype).status
                  for kv in status.values if kv.key == 'state']
    assert 'diverged' in states
