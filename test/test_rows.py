"""What the joint-effort rows take from pinocchio: checked against a plain recomputation.

rows.py reads the arm rows of the joint-space mass matrix from the upper triangle `crba`
fills, and the end body's Jacobian from the joint Jacobians `crba` leaves in `data` (no
separate `computeJointJacobians`); both are shortcuts that a pinocchio change could break.
"""

import numpy as np
import pinocchio as pin

from space_id_common.robot import START_JOINTS, load_robot_model
from space_id_estimator.rows import RowBuilder


def _states(robot, count: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = pin.neutral(robot.model)
        q[:3] = rng.normal(0.0, 0.5, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = START_JOINTS + rng.normal(0.0, 0.3, 6)
        yield q, rng.normal(0.0, 0.2, robot.model.nv)


def test_the_effort_rows_inputs_match_a_plain_recomputation():
    robot = load_robot_model()
    builder = RowBuilder(robot, ('base_wrench', 'joint_effort'), np.zeros(6), np.zeros(6), 0.05)
    states = list(_states(robot, 5, seed=3))
    q = np.array([s[0] for s in states])
    v = np.array([s[1] for s in states])
    out = builder.dynamics(q, v)
    model, data = robot.model, robot.model.createData()
    arm, joint = robot.arm_v_index, robot.last_body_joint
    for i in range(len(q)):
        mass = pin.crba(model, data, q[i])
        mass = np.triu(mass) + np.triu(mass, 1).T  # the symmetric matrix
        np.testing.assert_allclose(out['mass'][i], mass[arm], atol=1e-12)
        pin.computeJointJacobians(model, data, q[i])
        jacobian = pin.getJointJacobian(model, data, joint, pin.WORLD)[:, arm]
        np.testing.assert_allclose(out['jacobian'][i], jacobian, atol=1e-12)
        coriolis = pin.computeCoriolisMatrix(model, data, q[i], v[i])
        np.testing.assert_allclose(out['coriolis'][i], (coriolis.T @ v[i])[arm], atol=1e-10)
        pin.ccrba(model, data, q[i], v[i])
        np.testing.assert_allclose(out['ag'][i], data.Ag, atol=1e-12)
        np.testing.assert_allclose(out['com'][i], pin.centerOfMass(model, data, q[i]),
                                   atol=1e-12)
