"""Target start placement (space_id_common.placement) for the shipped paper cube.

Checked: the gap placement puts the box centre on the tool's approach axis (its x axis) and
the box's nearest point exactly `gap` beyond the front of the foremost fingertip sphere, also
for a rotated target; `initial_target_state` returns that configuration and the body twist of
the scenario's CoM velocity and angular velocity; a start interpenetrating the robot or inside
the base is refused naming its key; the separating-axis box overlap test on separated,
touching, overlapping and edge-edge cases; `box_vertices` gives the eight corners.
"""

from dataclasses import replace
from itertools import product

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.geometry import sphere_box_proximity
from space_id_common.placement import (
    box_vertices,
    boxes_overlap,
    gap_position,
    initial_target_state,
)
from space_id_common.robot import START_JOINTS, load_robot_model
from space_id_common.scenario import Scenario, ScenarioError, load_scenario


@pytest.fixture(scope='module')
def scenario(repo_root) -> Scenario:
    return load_scenario(repo_root / 'config/scenarios/paper_cube.yaml')


@pytest.fixture(scope='module')
def robot():
    return load_robot_model()


@pytest.fixture(scope='module')
def start(robot) -> np.ndarray:
    return robot.start_configuration()


def _tool(robot, q) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.tool_frame].copy()


def _world_spheres(robot, q) -> np.ndarray:
    """Every collision sphere centre in world, from the joint placements."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    spheres = robot.spheres
    return np.array([data.oMi[int(j)].rotation @ c + data.oMi[int(j)].translation
                     for j, c in zip(spheres.joint, spheres.center, strict=True)])


def _front(robot, q, axis: np.ndarray) -> float:
    """How far along `axis` the fingertip spheres reach."""
    tips = robot.spheres.is_fingertip
    return float(np.max(_world_spheres(robot, q)[tips] @ axis + robot.spheres.radius[tips]))


def _corners(size) -> np.ndarray:
    sx, sy, sz = size
    return np.array([[x, y, z] for x in (0.0, sx) for y in (0.0, sy) for z in (0.0, sz)])


def _quaternion(rotation: np.ndarray) -> np.ndarray:
    return pin.Quaternion(rotation).coeffs().copy()


ORIENTATIONS = {
    'identity': np.array([0.0, 0.0, 0.0, 1.0]),
    'yawed': _quaternion(pin.utils.rotate('z', 0.5)),
    'tumbled': _quaternion(pin.rpy.rpyToMatrix(0.4, -0.7, 1.2)),
}


@pytest.mark.parametrize('orientation', ORIENTATIONS)
@pytest.mark.parametrize('gap', [0.05, 0.2])
def test_the_box_is_centred_on_the_tool_axis_gap_beyond_the_fingertips(
        scenario, robot, start, orientation, gap):
    target = replace(scenario.target, orientation=ORIENTATIONS[orientation], gap=gap)
    position = gap_position(robot, start, target)
    tool = _tool(robot, start)
    axis = tool.rotation[:, 0]
    assert np.linalg.norm(axis) == pytest.approx(1.0)
    rotation = pin.Quaternion(target.orientation).matrix()
    corners = position + _corners(target.size) @ rotation.T
    centre = corners.mean(axis=0)
    # on the axis: no offset from the tool origin across the axis
    offset = centre - tool.translation
    np.testing.assert_allclose(offset - axis * (offset @ axis), 0.0, atol=1e-12)
    assert offset @ axis > 0.0  # and in front of the tool
    # nearest corner along the axis: exactly `gap` past the front of the fingertips
    front = _front(robot, start, axis)
    assert float(np.min(corners @ axis)) - front == pytest.approx(gap, abs=1e-12)


def test_the_unrotated_cube_face_is_gap_away_from_the_nearest_fingertip(scenario, robot,
                                                                         start):
    # the tool points along world x: the face is flat in front of the fingertips, so the
    # true sphere-to-box distance of the foremost fingertip is the gap itself
    target = scenario.target
    position = gap_position(robot, start, target)
    tips = robot.spheres.is_fingertip
    local = _world_spheres(robot, start)[tips] - position
    distance = sphere_box_proximity(local, robot.spheres.radius[tips], target.size).distance
    assert distance.min() == pytest.approx(target.gap, abs=1e-12)


@pytest.mark.parametrize('orientation', ['identity', 'tumbled'])
def test_the_initial_state_is_the_gap_placement_with_the_scenarios_velocities(
        scenario, robot, start, orientation):
    target = replace(scenario.target, orientation=ORIENTATIONS[orientation])
    q_target, twist = initial_target_state(replace(scenario, target=target), robot, start)
    assert q_target.shape == (7,) and twist.shape == (6,)
    np.testing.assert_allclose(q_target[:3], gap_position(robot, start, target), atol=1e-15)
    np.testing.assert_allclose(q_target[3:], target.orientation / np.linalg.norm(
        target.orientation), atol=1e-15)
    # from the body twist of the frame origin back to the CoM velocity and w in world
    rotation = pin.Quaternion(q_target[3:]).matrix()
    v_origin, w_world = rotation @ twist[:3], rotation @ twist[3:]
    com_velocity = v_origin + np.cross(w_world, rotation @ target.com)
    np.testing.assert_allclose(com_velocity, target.linear_velocity, atol=1e-14)
    np.testing.assert_allclose(w_world, target.angular_velocity, atol=1e-14)
    # the frame origin is a vertex, not the CoM: its velocity really differs
    assert np.linalg.norm(v_origin - target.linear_velocity) > 0.01


def test_the_paper_cube_starts_with_its_expected_twist(scenario, robot, start):
    # identity attitude, CoM at (0.5, 0.5, 0.5): v_origin = v_com - w x c
    _, twist = initial_target_state(scenario, robot, start)
    w = np.array([0.15, 0.04, 0.04])
    c = np.array([0.5, 0.5, 0.5])
    expected = np.concatenate([np.array([-0.1, 0.0, 0.0]) - np.cross(w, c), w])
    np.testing.assert_allclose(twist, expected, atol=1e-15)
    np.testing.assert_allclose(twist[:3], [-0.1, 0.055, -0.055], atol=1e-15)


def test_an_explicit_position_is_used_as_given(scenario, robot, start):
    position = gap_position(robot, start, scenario.target) + np.array([0.3, 0.1, -0.2])
    target = replace(scenario.target, position=position)
    q_target, _ = initial_target_state(replace(scenario, target=target), robot, start)
    np.testing.assert_array_equal(q_target[:3], position)


@pytest.mark.parametrize('back', [0.06, 0.2])
def test_an_explicit_position_at_the_fingertips_is_refused_naming_target_position(
        scenario, robot, start, back):
    axis = _tool(robot, start).rotation[:, 0]
    # 0.05 m gap minus `back`: the box face is pushed into the fingertips
    position = gap_position(robot, start, scenario.target) - back * axis
    target = replace(scenario.target, position=position)
    with pytest.raises(ScenarioError, match=r'^target\.position: .*interpenetrating'):
        initial_target_state(replace(scenario, target=target), robot, start)


def test_an_explicit_position_just_clear_of_the_fingertips_is_accepted(scenario, robot,
                                                                       start):
    axis = _tool(robot, start).rotation[:, 0]
    position = gap_position(robot, start, scenario.target) - 0.049 * axis
    target = replace(scenario.target, position=position)
    initial_target_state(replace(scenario, target=target), robot, start)


@pytest.mark.parametrize('gap', [0.0, -0.01, -0.5])
def test_a_gap_that_is_not_positive_is_refused_naming_target_gap(scenario, robot, start, gap):
    target = replace(scenario.target, gap=gap)
    with pytest.raises(ScenarioError, match=r'^target\.gap: ') as info:
        initial_target_state(replace(scenario, target=target), robot, start)
    assert repr(gap) in str(info.value)


@pytest.mark.parametrize('position', [(-0.5, -0.5, -0.5), (-1.4, 0.2, 0.3), (0.6, -1.2, -0.4)])
def test_a_start_inside_the_base_is_refused_naming_target_position(scenario, robot, start,
                                                                   position):
    target = replace(scenario.target, position=np.array(position))
    with pytest.raises(ScenarioError, match=r'^target\.position: .*spacecraft base'):
        initial_target_state(replace(scenario, target=target), robot, start)


def test_a_start_beside_the_base_is_accepted(scenario, robot, start):
    # the base is the 2 m cube about the origin: this unit box sits 0.5 m below it
    target = replace(scenario.target, position=np.array([-0.5, -0.5, -2.5]))
    initial_target_state(replace(scenario, target=target), robot, start)


def test_a_gap_placement_reaching_into_the_base_is_refused_naming_target_gap(scenario, robot):
    # the wrist pitched down a quarter turn: the tool points along -z, 0.65 m below the base
    # centre plane, so a box 6 m long in x placed under it reaches back into the base
    joints = START_JOINTS.copy()
    joints[4] += np.pi / 2
    q = robot.start_configuration(joints)
    np.testing.assert_allclose(_tool(robot, q).rotation[:, 0], [0.0, 0.0, -1.0], atol=1e-12)
    long_box = replace(scenario.target, size=np.array([6.0, 1.0, 1.0]))
    with pytest.raises(ScenarioError, match=r'^target\.gap: .*spacecraft base'):
        initial_target_state(replace(scenario, target=long_box), robot, q)
    # the paper cube there is clear of the base and of the robot
    q_target, _ = initial_target_state(scenario, robot, q)
    assert q_target[2] < -1.0


def _rot(axis: str, angle: float) -> np.ndarray:
    return pin.utils.rotate(axis, angle)


HALF = np.ones(3)


@pytest.mark.parametrize(('offset', 'overlap'), [
    ((2.5, 0.0, 0.0), False),  # separated along x
    ((0.0, -3.0, 1.0), False),  # separated along y
    ((2.0, 0.0, 0.0), False),  # touching faces: no interior point shared
    ((2.0, 2.0, 2.0), False),  # touching corners
    ((1.999, 0.0, 0.0), True),
    ((1.0, 1.0, 1.0), True),
    ((0.0, 0.0, 0.0), True),  # coincident
])
def test_axis_aligned_boxes_overlap_only_when_they_share_interior_points(offset, overlap):
    eye = np.eye(3)
    assert boxes_overlap(np.zeros(3), eye, HALF, np.array(offset), eye, HALF) is overlap
    assert boxes_overlap(np.array(offset), eye, HALF, np.zeros(3), eye, HALF) is overlap


def test_a_small_box_inside_a_large_one_overlaps():
    assert boxes_overlap(np.zeros(3), np.eye(3), np.full(3, 5.0), np.array([1.0, -2.0, 0.5]),
                         _rot('x', 0.3) @ _rot('z', 1.0), np.full(3, 0.2))


def test_a_rotated_box_overlaps_where_its_corner_reaches():
    # a cube turned 45 degrees about z reaches sqrt(2) along x
    rotated = _rot('z', np.pi / 4)
    eye = np.eye(3)
    assert boxes_overlap(np.zeros(3), eye, HALF, np.array([2.3, 0.0, 0.0]), rotated, HALF)
    assert not boxes_overlap(np.zeros(3), eye, HALF, np.array([2.5, 0.0, 0.0]), rotated, HALF)


@pytest.mark.parametrize(('height', 'overlap'), [(3.0, False), (2.9, False), (2.7, True)])
def test_crossed_edges_need_the_cross_product_axis(height, overlap):
    # A: turned 45 degrees about x, its top edge along x at z = sqrt(2); B: turned 45 degrees
    # about y, its bottom edge along y at height - sqrt(2). Only the edge-edge axis x cross
    # y = z separates them when height > 2 sqrt(2) = 2.83; all six face axes overlap.
    rotation_a, rotation_b = _rot('x', np.pi / 4), _rot('y', np.pi / 4)
    center_a, center_b = np.zeros(3), np.array([0.0, 0.0, height])
    for axis in [*rotation_a.T, *rotation_b.T]:
        reach = np.abs(rotation_a.T @ axis).sum() + np.abs(rotation_b.T @ axis).sum()
        assert abs((center_b - center_a) @ axis) < reach
    assert boxes_overlap(center_a, rotation_a, HALF, center_b, rotation_b, HALF) is overlap
    assert boxes_overlap(center_b, rotation_b, HALF, center_a, rotation_a, HALF) is overlap


def test_box_vertices_are_the_eight_corners():
    size = np.array([1.0, 2.5, 0.3])
    vertices = box_vertices(size)
    assert vertices.shape == (8, 3)
    expected = {tuple(c) for c in product((0.0, 1.0), (0.0, 2.5), (0.0, 0.3))}
    assert {tuple(v) for v in vertices} == expected
    np.testing.assert_allclose(vertices.mean(axis=0), 0.5 * size)
