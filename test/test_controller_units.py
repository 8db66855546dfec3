"""Unit checks of the controller core: admittance, inverse kinematics, computed torque."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from space_id_common.robot import load_robot_model
from space_id_control.admittance import AdmittanceLaw
from space_id_control.computed_torque import computed_torque
from space_id_control.kinematics import ArmLimitError, as_slice, check_arm, damped_pseudo_inverse


def test_pure_damper_decays_the_twist_exponentially():
    mass, damping, period = np.diag([10, 10, 10, 1, 1, 1.0]), 100.0 * np.eye(6), 0.005
    law = AdmittanceLaw(mass, damping, np.zeros((6, 6)), period)
    twist = np.array([0.1, -0.05, 0.02, 0.3, 0.0, -0.1])
    tip = law.step(pin.SE3.Identity(), twist, pin.SE3.Identity())
    decay = np.exp(-np.diag(damping) / np.diag(mass) * period)
    np.testing.assert_allclose(tip.twist, twist * decay, rtol=1e-12)
    # displacement is the integral of the decaying twist; acceleration is -D/M nu
    moved = pin.log6(tip.pose).vector
    expected = twist * (1 - decay) * np.diag(mass) / np.diag(damping)
    np.testing.assert_allclose(moved[:3], expected[:3], rtol=1e-6)
    np.testing.assert_allclose(tip.acceleration, -np.diag(damping) / np.diag(mass) * tip.twist)


def test_spring_damper_matches_an_ode_solution():
    m, d, k, period = 10.0, 100.0, 1e5, 0.005
    law = AdmittanceLaw(m * np.eye(6), d * np.eye(6), k * np.eye(6), period)
    anchor = pin.SE3.Identity()
    start = pin.SE3(np.eye(3), np.array([0.01, 0.0, 0.0]))
    tip = law.step(start, np.zeros(6), anchor)
    sol = solve_ivp(lambda _, y: [y[1], -(d * y[1] + k * y[0]) / m], (0, period),
                    [0.01, 0.0], rtol=1e-12, atol=1e-15)
    assert tip.pose.translation[0] == pytest.approx(sol.y[0, -1], rel=1e-8)
    assert tip.twist[0] == pytest.approx(sol.y[1, -1], rel=1e-8)


def test_held_wrench_drives_a_damper_to_its_terminal_speed():
    law = AdmittanceLaw(10.0 * np.eye(6), 100.0 * np.eye(6), np.zeros((6, 6)), 0.005)
    wrench = np.array([1.0, 0, 0, 0, 0, 0])
    twist = np.zeros(6)
    for _ in range(2000):
        twist = law.step(pin.SE3.Identity(), twist, pin.SE3.Identity(), wrench).twist
    assert twist[0] == pytest.approx(0.01, rel=1e-9)  # f / D


def test_damped_inverse_is_the_pseudo_inverse_away_from_singularities():
    rng = np.random.default_rng(3)
    jacobian = rng.normal(size=(6, 6))
    inverse, singular = damped_pseudo_inverse(jacobian, threshold=1e-3)
    np.testing.assert_allclose(singular, np.linalg.svd(jacobian, compute_uv=False))
    assert singular[-1] > 1e-3
    np.testing.assert_allclose(inverse, np.linalg.pinv(jacobian), atol=1e-10)
    singular = jacobian.copy()
    singular[:, 0] = singular[:, 1]  # rank 5
    damped, values = damped_pseudo_inverse(singular)
    assert values[-1] < 1e-12
    assert np.abs(damped).max() < 1e3  # bounded where the plain inverse is not


def test_arm_check_names_the_joint_and_the_limit():
    names = tuple(f'joint{i}' for i in range(1, 7))
    lower, upper = -np.full(6, 2.8), np.full(6, 2.8)
    check_arm(np.zeros(6), lower, upper, 0.05, 0.3, 0.05, names, 1.0)
    with pytest.raises(ArmLimitError, match='joint3 at 2.780 rad reached its limit 2.800'):
        check_arm(np.array([0, 0, 2.78, 0, 0, 0]), lower, upper, 0.05, 0.3, 0.05, names, 1.0)
    with pytest.raises(ArmLimitError, match='singularity'):
        check_arm(np.zeros(6), lower, upper, 0.05, 0.01, 0.05, names, 1.0)


def test_computed_torque_realises_the_commanded_acceleration():
    robot = load_robot_model()
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(7)
    q = robot.start_configuration()
    v = rng.normal(scale=0.05, size=model.nv)
    a_des = rng.normal(scale=0.1, size=model.nv)
    tau = computed_torque(model, data, q, v, q, v, a_des, kp=100.0, kd=20.0)
    np.testing.assert_allclose(pin.aba(model, model.createData(), q, v, tau), a_des,
                               atol=1e-9)
    # a position error is corrected along the Lie-group difference
    q_des = pin.integrate(model, q, 0.01 * np.ones(model.nv))
    tau = computed_torque(model, data, q, np.zeros(model.nv), q_des, np.zeros(model.nv),
                          np.zeros(model.nv), kp=100.0, kd=20.0)
    accel = pin.aba(model, model.createData(), q, np.zeros(model.nv), tau)
    np.testing.assert_allclose(accel, 100.0 * 0.01 * np.ones(model.nv), atol=1e-9)


@pytest.mark.parametrize('index', [[6, 7, 8, 9, 10, 11], [0], [3, 4, 6], [7, 6], [], [[1, 2]]])
def test_an_index_array_as_a_slice_reads_and_writes_the_same_entries(index):
    index = np.array(index, dtype=int)
    taken = as_slice(index)
    consecutive = index.ndim == 1 and index.size > 0 and bool(np.all(np.diff(index) == 1))
    assert isinstance(taken, slice) == consecutive
    values = np.arange(13.0)
    np.testing.assert_array_equal(values[taken], values[index])
    written, expected = values.copy(), values.copy()
    written[taken], expected[index] = -1.0, -1.0
    np.testing.assert_array_equal(written, expected)
