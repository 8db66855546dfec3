"""A stack's robot from its URDF: any free-floating tree, one-degree-of-freedom joints, the
contact link by name; the same dynamics as ours when given ours; clear refusals."""

import foreign_stack as stack
import numpy as np
import pinocchio as pin
import pytest

from space_id_common.robot import load_robot_model, robot_from_urdf, urdf_path
from space_id_estimator.estimator import MomentumEstimator, preset_config
from space_id_estimator.session import session_from


def test_our_urdf_as_a_stacks_gives_the_same_model():
    ours = load_robot_model()
    theirs = robot_from_urdf(urdf_path().read_text(), 'tool')
    assert theirs.joint_names == ours.joint_names
    np.testing.assert_array_equal(theirs.arm_v_index, ours.arm_v_index)
    assert theirs.last_body_joint == ours.last_body_joint
    q = ours.start_configuration()
    v = np.linspace(-0.2, 0.3, ours.model.nv)
    def dynamics(robot):
        data = robot.model.createData()
        return (pin.crba(robot.model, data, q).copy(),
                pin.computeCentroidalMap(robot.model, data, q).copy(),
                pin.nle(robot.model, data, q, v).copy())

    for a, b in zip(dynamics(ours), dynamics(theirs), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_two_joint_arm_with_its_contact_link():
    robot = robot_from_urdf(stack.URDF, 'pad')
    assert robot.joint_names == ('shoulder_yaw', 'elbow_pitch')
    assert robot.model.frames[robot.base_frame].name == 'chaser_body'
    assert robot.model.names[robot.last_body_joint] == 'elbow_pitch'
    assert robot.fingertip_frames == () and len(robot.spheres.radius) == 0


@pytest.mark.parametrize(('xml', 'contact', 'message'), [
    ('', None, 'robot_description: empty'),
    ('<robot name="x">', None, 'not a URDF that pinocchio reads'),
    (stack.URDF, 'gripper', "contact_link: 'gripper' is not a link"),
    (stack.URDF.replace('type="revolute"', 'type="continuous"', 1), None,
     r"joints \['shoulder_yaw \(JointModelRUBZ\)'\]"),
])
def test_a_bad_robot_is_refused_naming_what(xml, contact, message):
    with pytest.raises(ValueError, match=message):
        robot_from_urdf(xml, contact)


def test_the_estimator_sizes_its_noise_by_the_robot_and_refuses_effort_rows_it_cannot_make():
    robot = robot_from_urdf(stack.URDF, 'pad')
    session = session_from(robot, {'sources': ['base_wrench']})
    assert len(session.estimator.config.effort_sigma) == 2
    assert len(session.estimator.config.state_sigma) == 9 + 2
    with pytest.raises(ValueError, match=r'joint_effort .* 6 joints \(this robot has 2'):
        session_from(robot, {'sources': ['base_wrench', 'joint_effort']})
    with pytest.raises(ValueError, match='effort_sigma: needs one value per joint'):
        session_from(robot, {'sources': ['base_wrench'], 'effort_sigma': [0.1] * 6})
    with pytest.raises(ValueError, match='effort_sigma: needs one value per joint'):
        MomentumEstimator(robot, preset_config('nominal'))  # ours: six
    stated = [1e-4] * 3 + [2e-5] * 6 + [3e-4] * 2  # a stack's own base navigation, joints
    session = session_from(robot, {'sources': ['base_wrench'], 'state_sigma': stated})
    assert list(session.estimator.config.state_sigma) == stated
    with pytest.raises(ValueError, match=r'state_sigma: needs 9 values .* \(9 \+ 2; got 15\)'):
        session_from(robot, {'sources': ['base_wrench'], 'state_sigma': [1e-4] * 15})


def test_a_variant_of_our_robot_for_the_sim_and_controller_or_a_clear_refusal():
    import rclpy
    from rclpy.parameter import Parameter

    from space_id_control.node import ControllerNode

    ours = urdf_path().read_text()
    heavier = ours.replace('<link name="link6">\n    <inertial>\n      <origin xyz="0.12 0 0" '
                           'rpy="0 0 0"/>\n      <mass value="10"/>',
                           '<link name="link6">\n    <inertial>\n      <origin xyz="0.12 0 0" '
                           'rpy="0 0 0"/>\n      <mass value="12"/>')
    assert heavier != ours
    variant = load_robot_model(description=heavier)  # a heavier wrist
    assert variant.joint_names == load_robot_model().joint_names
    assert variant.model.inertias[7].mass == 12.0
    with pytest.raises(ValueError, match=r"missing \['fingertip_2'\]"):
        load_robot_model(description=ours.replace('fingertip_2', 'pad_2'))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = ControllerNode(context=context, parameter_overrides=[
            Parameter('autostart', value=False),
            Parameter('robot_description', value=stack.URDF)])
        node.trigger_configure()
        assert 'robot_description: this robot needs the joints' in node.startup_error
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_the_estimator_node_takes_a_stacks_robot_with_its_per_joint_noise():
    """The per-joint figures are checked once the robot is known, not against ours."""
    import rclpy
    from rclpy.parameter import Parameter

    from space_id_estimator.node import EstimatorNode

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = EstimatorNode(context=context, parameter_overrides=[
            Parameter('autostart', value=False), Parameter('robot_description', value=stack.URDF),
            Parameter('contact_link', value='pad'), Parameter('sources', value=['base_wrench']),
            Parameter('effort_sigma', value=[0.1, 0.2]),
            Parameter('state_sigma', value=[1e-4] * 9 + [2e-4, 3e-4])])
        node.trigger_configure()
        assert node.startup_error is None
        config = node.session.estimator.config
        assert config.effort_sigma == (0.1, 0.2) and config.state_sigma[-2:] == (2e-4, 3e-4)
        node.trigger_cleanup()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
