"""A servicing stack's own bag: its topic names, its frames, extra joints in its joint
states; `space-id estimate --params --remap` reads it as the estimator node would, and gives
the estimate of the same measurements under our names. And a stack of its own robot
(foreign_stack.py: a 2-joint arm, its URDF): offline and the live node fed by the player give
the same estimate, with the truth within its 3 sigma."""

import json
import subprocess
import sys

import foreign_stack as stack
import numpy as np
import pytest
from rosgraph import SideNode, short_scenario
from streams import write_measurement_bag

from space_id_bringup.graph import Graph, private_environment, random_domain
from space_id_bringup.offline import BagError, estimate_bag, load_parameters
from space_id_ros import contract

pytestmark = pytest.mark.slow

STACK = {contract.JOINT_STATES: '/chaser/arm/joint_states',
         contract.BASE_ODOM: '/chaser/nav/base_odom',
         contract.BASE_WRENCH: '/chaser/gnc/wrench_measured',
         contract.TARGET_ODOM: '/chaser/relnav/client_odom'}
PARAMS = """/**/estimator:
  ros__parameters:
    world_frame: map
    base_frame: chaser/base
    target_frame: client
    noise: nominal
"""


def _stack_frames(topic: str, msg) -> None:
    """The stack's frames, and a gripper joint (first, not an arm joint) in JointState."""
    if topic == contract.JOINT_STATES:
        msg.name = ['gripper', *msg.name]
        msg.position = [0.02, *msg.position]
        msg.velocity = [0.0, *msg.velocity]
        msg.effort = [0.5, *msg.effort]
    elif topic == contract.BASE_WRENCH:
        msg.header.frame_id = 'chaser/base'
    else:
        msg.header.frame_id = 'map'
        msg.child_frame_id = 'chaser/base' if topic == contract.BASE_ODOM else 'client'


def test_a_stacks_bag_with_its_params_and_remaps_gives_our_estimate(tmp_path):
    scenario = short_scenario(tmp_path, 6.0)
    ours, theirs = tmp_path / 'ours', tmp_path / 'theirs'
    write_measurement_bag(ours, scenario)
    write_measurement_bag(theirs, scenario, STACK, _stack_frames)
    params = tmp_path / 'estimator.yaml'
    params.write_text(PARAMS)
    remaps = [f'{t}:={name}' for t, name in STACK.items()]
    result = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'estimate',
                             str(theirs), '--params', str(params), '--json',
                             *(f'--remap={r}' for r in remaps)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)
    expected = estimate_bag(ours, noise='nominal')
    assert report['rejected'] == {}
    np.testing.assert_array_equal(report['estimate']['theta'], expected.estimate.theta)
    # without the frames, every message of the stack's is refused naming its frame
    with pytest.raises(BagError):
        estimate_bag(theirs, noise='nominal')
    without = estimate_bag(theirs, noise='nominal',
                           remaps=dict(r.split(':=') for r in remaps))
    assert without.estimate is None and without.rejected.get('frame', 0) > 0


def test_a_bad_params_file_or_remap_is_refused_naming_it(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/estimator:\n  ros__parameters:\n    world_frme: map\n')
    with pytest.raises(BagError, match='world_frme'):
        load_parameters(bad)
    other = tmp_path / 'other.yaml'
    other.write_text('/**/sim:\n  ros__parameters:\n    mode: lockstep\n')
    with pytest.raises(BagError, match='no ros__parameters for estimator'):
        load_parameters(other)


def test_the_parameters_file_knows_every_parameter_of_the_estimator_node():
    from space_id_bringup.offline import ESTIMATOR_PARAMETERS
    from space_id_estimator.node import PARAMS

    assert {p.name for p in PARAMS} | {'autostart', 'use_sim_time'} == \
        set(ESTIMATOR_PARAMETERS)


def test_a_stack_of_its_own_robot_gives_one_estimate_offline_and_live_with_the_truth_in_3_sigma(
        tmp_path):
    bag, urdf, params = tmp_path / 'stack_bag', tmp_path / 'chaser.urdf', tmp_path / 'est.yaml'
    counts = stack.write_stack_bag(bag)
    urdf.write_text(stack.URDF)
    params.write_text(stack.PARAMS)
    remaps = {ours: theirs for ours, theirs in stack.TOPICS.items()
              if ours != contract.ROBOT_DESCRIPTION}
    result = subprocess.run([sys.executable, '-m', 'space_id_bringup.cli', 'estimate',
                             str(bag), '--robot', str(urdf), '--params', str(params), '--json',
                             *(f'--remap={a}:={b}' for a, b in remaps.items())],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    offline = json.loads(result.stdout)
    assert offline['rejected'] == {} and offline['sources'] == ['base_wrench']
    assert offline['robot'] == f'--robot {urdf}'
    navigation = counts[stack.TOPICS[contract.TARGET_ODOM]]
    assert offline['samples'] == navigation
    # every navigation sample weighed by the covariance its message carries
    assert offline['navigation_noise'] == {'pose_message': navigation,
                                           'twist_message': navigation}

    # the truth within the reported 3 sigma, parameter by parameter
    estimate = estimate_bag(bag, params=load_parameters(params), remaps=remaps,
                            robot=urdf).estimate
    assert estimate.theta.tolist() == offline['estimate']['theta']
    z = (estimate.parameters - stack.TRUTH.parameters) / estimate.parameters_std
    assert np.all(np.abs(z) < 3.0), z

    # the live node: the same parameters and remaps, its robot from the bag's description
    # (the stack's own topic), the measurements from the player (which the same remaps keep
    # on the stack's names: it plays a name that ends as ours on its relative name)
    domain = random_domain()
    side = SideNode('client', domain)
    remaps[contract.ROBOT_DESCRIPTION] = stack.TOPICS[contract.ROBOT_DESCRIPTION]
    try:
        with Graph(private_environment(domain), tmp_path / 'logs') as graph:
            graph.start('estimator', params_file=params, remaps=remaps)
            graph.start('bag_player', {'bag': str(bag), 'rate': 0.0}, remaps=remaps)
            graph.expected_exit.add('bag_player')
            assert graph.wait('bag_player', 300) == 0, graph.tail('bag_player')
            answer = side.solve_until(navigation, stall=60.0)
            graph.check()
    finally:
        side.close()
    assert answer is not None and answer['samples'] == navigation, answer
    assert answer['theta'] == offline['estimate']['theta']
    assert answer['navigation_noise'] == offline['navigation_noise']
