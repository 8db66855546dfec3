"""Where the target starts: the gap placement of DESIGN.md and the interpenetration check."""

from itertools import product

import numpy as np
import pinocchio as pin

from space_id_common.geometry import sphere_box_proximity
from space_id_common.robot import RobotModel
from space_id_common.scenario import Scenario, ScenarioError, TargetSpec
from space_id_common.target import body_twist_from_world, configuration


def box_vertices(size: np.ndarray) -> np.ndarray:
    """The eight vertices of the box [0, size] in its own frame."""
    return np.array(list(product(*[(0.0, s) for s in size])))


def sphere_centers(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """World centres of every robot collision sphere at configuration q."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q)
    spheres = robot.spheres
    return np.array([data.oMi[int(j)].act(c) for j, c in zip(spheres.joint, spheres.center,
                                                             strict=True)])


def gap_position(robot: RobotModel, q_robot: np.ndarray, target: TargetSpec) -> np.ndarray:
    """Target frame origin so the box is centred on the tool axis, `gap` beyond the fingertips.

    The gap is measured along the tool's approach axis (its x axis) from the front of the
    foremost fingertip to the nearest point of the box.
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q_robot)
    tool = data.oMf[robot.tool_frame]
    axis = tool.rotation[:, 0]
    tips = robot.spheres.is_fingertip
    centers = sphere_centers(robot, q_robot)[tips]
    front = float(np.max(centers @ axis + robot.spheres.radius[tips]))
    rotation = pin.Quaternion(np.asarray(target.orientation)).matrix()
    vertices = box_vertices(target.size) @ rotation.T
    centre = rotation @ (0.5 * target.size)
    lateral = tool.translation - centre  # put the box centre on the tool axis ...
    lateral -= axis * float(axis @ lateral)
    nearest = float(np.min(vertices @ axis))  # ... and its nearest point `gap` ahead
    along = front + target.gap - nearest
    return lateral + axis * along


def initial_target_state(
    scenario: Scenario, robot: RobotModel, q_robot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Target configuration and body twist at t = 0; refuses a start inside the robot."""
    target = scenario.target
    position = target.position if target.position is not None else gap_position(
        robot, q_robot, target)
    q_target = configuration(position, target.orientation)
    placement = pin.XYZQUATToSE3(q_target)
    local = (sphere_centers(robot, q_robot) - placement.translation) @ placement.rotation
    distance = sphere_box_proximity(local, robot.spheres.radius, target.size).distance
    worst = int(np.argmin(distance))
    if distance[worst] <= 0.0:
        key = 'target.position' if target.position is not None else 'target.gap'
        value = target.position.tolist() if target.position is not None else target.gap
        raise ScenarioError(
            f'{key}: the target starts interpenetrating the robot ({robot.spheres.names[worst]} '
            f'at {distance[worst]:.4f} m) (got {value!r})')
    base_half = 1.0  # the 2 m base box
    corners = box_vertices(target.size) @ placement.rotation.T + placement.translation
    if np.any(np.all(np.abs(corners) < base_half, axis=1)):
        raise ScenarioError(f'target.position: the target starts inside the spacecraft base '
                            f'(got {position.tolist()!r})')
    twist = body_twist_from_world(placement.rotation, target.com, target.linear_velocity,
                                  target.angular_velocity)
    return q_target, twist
