"""The compiled midpoint arithmetic against the numpy expressions it replaces, to the bit.

The world's midpoint step takes its velocities and displacements from `half_stage` and
`full_stage`; each must give what `v + h * a`, `v * h` give in numpy, element by element
(a product, then a sum: never a fused multiply-add), over magnitudes from subnormal to 1e300
and signed zeros, and a step of the world must be the step written with numpy.
"""

import numpy as np
import pinocchio as pin
import pytest

from space_id_common.paths import config_dir
from space_id_common.scenario import load_scenario
from space_id_sim.midpoint import full_stage, half_stage
from space_id_sim.simulator import Simulator


def _vectors(seed: int, n: int) -> np.ndarray:
    """Values of every scale, both signs, zeros and subnormals among them."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    x[:4] = [0.0, -0.0, 5e-324, -2.5e-310]
    return x


@pytest.mark.parametrize('seed', range(20))
def test_stages_are_numpys_expressions_to_the_bit(seed):
    v, a, v2 = _vectors(seed, 12), _vectors(seed + 100, 12), _vectors(seed + 200, 12)
    vt, at, vt2 = _vectors(seed + 300, 6), _vectors(seed + 400, 6), _vectors(seed + 500, 6)
    h = float(np.random.default_rng(seed).uniform(1e-5, 1e-2))
    got = half_stage(v, a, vt, at, h)
    want = (v + h * a, vt + h * at, v * h, vt * h)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.view(np.int64), w.view(np.int64))
    got = full_stage(v, a, vt, at, v2, vt2, 2 * h)
    want = (v2 * (2 * h), vt2 * (2 * h), v + 2 * h * a, vt + 2 * h * at)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.view(np.int64), w.view(np.int64))


def test_stages_make_new_vectors_and_refuse_other_types():
    v, a = np.ones(12), np.full(12, 2.0)
    vt, at = np.ones(6), np.full(6, 3.0)
    v2, vt2, dq, dqt = half_stage(v, a, vt, at, 0.5)
    assert not any(np.shares_memory(x, y) for x in (v2, vt2, dq, dqt) for y in (v, a, vt, at))
    np.testing.assert_array_equal(v, np.ones(12))  # the inputs untouched
    with pytest.raises(TypeError):
        half_stage(v.astype(np.float32), a, vt, at, 0.5)
    with pytest.raises(TypeError):
        half_stage(np.ones((2, 6)), a, vt, at, 0.5)


def _numpy_step(w, tau: np.ndarray, dt: float) -> None:
    """The explicit midpoint step as the world took it before its arithmetic was compiled."""
    q, v, qt, vt = w.q, w.v, w.q_target, w.v_target
    a1 = pin.aba(w.model, w.data, q, v, tau, w._fext)
    at1 = pin.aba(w.target_model, w.target_data, qt, vt, np.zeros(6), w._fext_target)
    v2, vt2 = v + 0.5 * dt * a1, vt + 0.5 * dt * at1
    q2 = pin.integrate(w.model, q, v * (0.5 * dt))
    qt2 = pin.integrate(w.target_model, qt, vt * (0.5 * dt))
    a2, at2, _ = w._accelerations(q2, v2, qt2, vt2, tau, keep=False)
    w.q, w.q_target = pin.integrate(w.model, q, v2 * dt), pin.integrate(w.target_model, qt,
                                                                         vt2 * dt)
    w.v, w.v_target = v + dt * a2, vt + dt * at2


def test_a_world_step_is_the_midpoint_step_written_in_numpy():
    scenario = load_scenario(config_dir() / 'scenarios/paper_cube.yaml')
    stepped, reference = Simulator(scenario).world, Simulator(scenario).world
    rng = np.random.default_rng(7)
    v, v_target = rng.standard_normal(stepped.model.nv) * 0.1, rng.standard_normal(6) * 0.1
    for w in (stepped, reference):
        w.set_state(w.q, v, w.q_target, v_target)
    tau = rng.standard_normal(stepped.model.nv)
    for _ in range(20):
        stepped.step(tau, scenario.physics_dt)
        _numpy_step(reference, tau, scenario.physics_dt)
        for got, want in zip((stepped.q, stepped.v, stepped.q_target, stepped.v_target),
                             (reference.q, reference.v, reference.q_target,
                              reference.v_target), strict=True):
            np.testing.assert_array_equal(got, want)
