"""The explicit midpoint step's vector arithmetic, compiled: two calls per physics step
instead of eight small numpy operations (each costs more than its arithmetic here).

Each element is computed as numpy computes it (a product, then a sum, never fused), so the
step is the same to the bit: `test/test_midpoint.py` holds the two equal.
"""

import numpy as np
from numba import njit

# every argument a C-contiguous float64 vector (robot 1, target 1) or a float; any other
# raises a TypeError, never a silent second compilation
_VECTORS = 'float64[::1], float64[::1], float64[::1], float64[::1]'
SIGNATURE = f'UniTuple(float64[::1], 4)({_VECTORS}, float64)'
END_SIGNATURE = f'UniTuple(float64[::1], 4)({_VECTORS}, float64[::1], float64[::1], float64)'


@njit(SIGNATURE, cache=True, nogil=True)
def half_stage(v, a, vt, at, h):  # pragma: no cover - compiled
    """To the midpoint: the velocities v + h a, vt + h at and the displacements v h, vt h
    (robot, target) that `pin.integrate` takes."""
    v2, dq = np.empty(v.shape[0]), np.empty(v.shape[0])
    vt2, dqt = np.empty(vt.shape[0]), np.empty(vt.shape[0])
    for i in range(v.shape[0]):
        v2[i] = v[i] + h * a[i]
        dq[i] = v[i] * h
    for i in range(vt.shape[0]):
        vt2[i] = vt[i] + h * at[i]
        dqt[i] = vt[i] * h
    return v2, vt2, dq, dqt


@njit(END_SIGNATURE, cache=True, nogil=True)
def full_stage(v, a, vt, at, v2, vt2, dt):  # pragma: no cover - compiled
    """Across the step with the midpoint's rates: the displacements v2 dt, vt2 dt and the
    velocities v + dt a, vt + dt at at the step's end (robot, target)."""
    dq, v_end = np.empty(v.shape[0]), np.empty(v.shape[0])
    dqt, vt_end = np.empty(vt.shape[0]), np.empty(vt.shape[0])
    for i in range(v.shape[0]):
        dq[i] = v2[i] * dt
        v_end[i] = v[i] + dt * a[i]
    for i in range(vt.shape[0]):
        dqt[i] = vt2[i] * dt
        vt_end[i] = vt[i] + dt * at[i]
    return dq, dqt, v_end, vt_end
