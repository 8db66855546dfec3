"""ContactLaw: Hunt-Crossley normal force and regularised Coulomb friction.

Checked: no force without penetration whatever the velocity; F_n = K d^n (1 + (D/K) d') when
approaching and receding, never negative (a fast separation gives no pull); friction opposes
the tangential slip with magnitude mu F_n above the slip speed and proportional to the slip
below it, never above mu F_n; the normal part of `forces()` lies along the normal; rows of a
batch are independent (the simulator's compiled form: test_narrow_phase).
"""

import numpy as np
import pytest

from space_id_common.scenario import ContactSpec
from space_id_sim.contact import ContactLaw

LAW = ContactLaw(stiffness=2.0e5, damping=300.0, exponent=1.5, friction=0.4, slip_speed=2e-3)
NORMAL = np.array([[0.0, 0.0, 1.0]])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize('depth', [0.0, -1e-9, -0.01, -1.0])
@pytest.mark.parametrize('rate', [-5.0, 0.0, 3.0, 100.0])
def test_there_is_no_force_without_penetration_whatever_the_velocity(depth, rate):
    assert LAW.normal_force(np.array([depth]), np.array([rate]))[0] == 0.0
    velocity = np.array([[0.3, -0.2, -rate]])
    np.testing.assert_array_equal(LAW.forces(np.array([depth]), velocity, NORMAL),
                                  np.zeros((1, 3)))


@pytest.mark.parametrize('rate', [-0.5, -0.01, 0.0, 0.02, 1.5])
def test_the_normal_force_is_hunt_crossley_while_approaching_and_receding(rate):
    depth = np.array([1e-4, 2e-3, 5e-3])
    expected = 2.0e5 * depth**1.5 * (1.0 + (300.0 / 2.0e5) * rate)
    assert np.all(expected > 0.0)
    force = LAW.normal_force(depth, np.full(3, rate))
    np.testing.assert_allclose(force, expected, rtol=1e-12)
    # the same through forces(): the depth grows when the body moves against the normal
    velocity = np.array([[0.0, 0.0, -rate]] * 3)
    total = LAW.forces(depth, velocity, np.repeat(NORMAL, 3, axis=0))
    np.testing.assert_allclose(total, expected[:, None] * NORMAL, rtol=1e-12)


def test_the_exponent_shapes_the_elastic_force():
    law = ContactLaw(stiffness=1.0e6, damping=0.0, exponent=1.5)
    ratio = law.normal_force(np.array([4e-3]), np.zeros(1)) / law.normal_force(
        np.array([1e-3]), np.zeros(1))
    assert ratio[0] == pytest.approx(8.0, rel=1e-12)
    linear = ContactLaw(stiffness=1.0e6, damping=0.0, exponent=1.0)
    assert linear.normal_force(np.array([2e-3]), np.zeros(1))[0] == pytest.approx(2.0e3)


def test_a_fast_separation_gives_no_pull():
    depth = np.array([1e-3, 1e-3, 1e-3])
    # D/K d' < -1 beyond d' = -K/D: the damping would pull, the law gives zero
    threshold = -2.0e5 / 300.0
    rates = np.array([threshold * 1.01, threshold * 2.0, -1e4])
    np.testing.assert_array_equal(LAW.normal_force(depth, rates), np.zeros(3))
    velocity = np.array([[0.5, 0.0, -r] for r in rates])
    np.testing.assert_array_equal(LAW.forces(depth, velocity, np.repeat(NORMAL, 3, axis=0)),
                                  np.zeros((3, 3)))
    # just below the threshold the force is small but still a push
    assert LAW.normal_force(depth[:1], np.array([threshold * 0.99]))[0] > 0.0


def _friction(depth: float, slip: np.ndarray, normal: np.ndarray, approach: float = 0.0):
    """Friction part of forces() for a tangential slip plus an approach speed along -normal."""
    velocity = slip - approach * normal
    total = LAW.forces(np.array([depth]), velocity[None], normal[None])[0]
    fn = LAW.normal_force(np.array([depth]), np.array([approach]))[0]
    return total - fn * normal, fn


@pytest.mark.parametrize('speed', [2e-3, 2.5e-3, 0.01, 0.3, 5.0])
def test_above_the_slip_speed_friction_is_mu_times_the_normal_force_against_the_slip(speed):
    normal = _unit([1.0, -2.0, 0.5])
    direction = _unit(np.cross(normal, [0.3, 0.1, 0.9]))
    friction, fn = _friction(2e-3, speed * direction, normal, approach=0.05)
    assert fn > 0.0
    np.testing.assert_allclose(friction, -0.4 * fn * direction, rtol=1e-12, atol=1e-12 * fn)


@pytest.mark.parametrize('speed', [0.0, 1e-6, 5e-4, 1.9e-3])
def test_below_the_slip_speed_friction_is_proportional_to_the_slip(speed):
    normal = _unit([0.0, 1.0, 1.0])
    direction = _unit([1.0, 0.5, -0.5])
    assert abs(direction @ normal) < 1e-15
    friction, fn = _friction(1e-3, speed * direction, normal)
    expected = -0.4 * fn * (speed / 2e-3) * direction
    np.testing.assert_allclose(friction, expected, rtol=1e-12, atol=1e-15 * fn)
    assert np.linalg.norm(friction) < 0.4 * fn or speed == 0.0


def test_friction_never_exceeds_mu_times_the_normal_force_and_is_tangential():
    rng = np.random.default_rng(3)
    n = 500
    normal = rng.standard_normal((n, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    velocity = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-5, 0, (n, 1))
    depth = rng.uniform(-1e-3, 5e-3, n)
    total = LAW.forces(depth, velocity, normal)
    along = np.einsum('ij,ij->i', total, normal)
    rates = -np.einsum('ij,ij->i', velocity, normal)
    np.testing.assert_allclose(along, LAW.normal_force(depth, rates), rtol=1e-10,
                               atol=1e-12)
    friction = total - along[:, None] * normal
    slip = velocity + rates[:, None] * normal
    magnitude = np.linalg.norm(friction, axis=1)
    assert np.all(along >= 0.0)
    assert np.all(magnitude <= 0.4 * along * (1 + 1e-12) + 1e-15)
    # opposite to the slip wherever there is a force
    moving = magnitude > 1e-9 * np.maximum(along, 1e-300)
    cosine = np.einsum('ij,ij->i', friction[moving], slip[moving]) / (
        magnitude[moving] * np.linalg.norm(slip[moving], axis=1))
    np.testing.assert_allclose(cosine, -1.0, atol=1e-9)
    assert moving.sum() > 100
    # both regimes are present in the sample
    fast = np.linalg.norm(slip, axis=1) > 2e-3
    pressed = along > 0
    assert (fast & pressed).any() and (~fast & pressed).any()
    np.testing.assert_allclose(magnitude[fast & pressed], 0.4 * along[fast & pressed],
                               rtol=1e-10)


def test_rows_of_a_batch_are_independent():
    rng = np.random.default_rng(11)
    n = 40
    normal = rng.standard_normal((n, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    velocity = rng.standard_normal((n, 3)) * 0.01
    depth = rng.uniform(-1e-3, 3e-3, n)
    batch = LAW.forces(depth, velocity, normal)
    for i in range(n):
        alone = LAW.forces(depth[i:i + 1], velocity[i:i + 1], normal[i:i + 1])
        np.testing.assert_allclose(batch[i], alone[0], rtol=1e-14, atol=0)
    # changing one row changes that row only
    depth2 = depth.copy()
    depth2[5] = 4e-3
    changed = LAW.forces(depth2, velocity, normal)
    np.testing.assert_array_equal(np.delete(changed, 5, axis=0), np.delete(batch, 5, axis=0))
    assert np.abs(changed[5] - batch[5]).max() > 0.0


def test_the_default_material_is_the_scenario_default():
    law, spec = ContactLaw(), ContactSpec()
    for name in ('stiffness', 'damping', 'exponent', 'friction', 'slip_speed'):
        assert getattr(law, name) == getattr(spec, name)
    # 1 mm at rest: K d^1.5
    assert law.normal_force(np.array([1e-3]), np.zeros(1))[0] == pytest.approx(
        1e6 * 1e-3**1.5, rel=1e-12)

