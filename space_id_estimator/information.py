"""Information-form accumulation of the row sources (rows.py) with walking momenta.

The unknowns are x = [theta' (10), the scale unknowns, H (6 per source)]. Rows are grouped
in blocks within which every H is held constant; between blocks each H takes a random-walk
step with the covariance of the noise integrated into its impulse, and the old H is
marginalised (a Kalman smoother in information form), so the information stays bounded
whatever the run length. A block keeps its mean row (`Block`), so its contribution can be
formed for any row weight and linearisation point, and a block can be weighted and
linearised again when the estimate they come from improves (estimator.py re-linearises a
window).

Scales. Without them a row of source a is Y theta - H_a = K_a + L_a. A sensor's scale
bias b (measured = (1 + b) acting) is estimated by dividing each row by c = 1 / (1 + b) of
the reference source (the base wrench, if used): Y theta' - d L_a - H'_a = K_a, with
theta' = theta / c and d = 1 / c, so that the measured impulse K, whose integrated noise is
what makes H walk, stays on the right-hand side (as a regressor it would take part of its
own random walk for signal: a scale biased by several sigma, measured). With both sources
the joint-effort rows read Y theta' - rho K_e - d L_e - H'_e = 0, rho = c_e / c_b: its
impulse's walk is the smaller one.
"""

import numpy as np
import pinocchio as pin

from space_id_estimator.regressor import momentum_regressors

N_THETA = 10
MIXED = True
_EYE6 = np.eye(6)


class Layout:
    """Where each unknown and each feature column sits, for S sources (base wrench first
    when present), with or without scale unknowns."""

    def __init__(self, n_sources: int, scaled: bool = False) -> None:
        self.s = n_sources
        self.scaled = scaled
        # scale unknowns: d (1 / the reference scale), and rho for a second source
        self.n_scales = (1 + (n_sources > 1)) if scaled else 0
        self.n_static = N_THETA + self.n_scales
        self.n = self.n_static + 6 * n_sources
        self.rows = 6 * n_sources
        # per-row feature columns: [Y (10), K_a (S), L_a (S)]
        self.p = N_THETA + 2 * n_sources
        self.theta = slice(0, N_THETA)
        self.h = slice(self.n_static, self.n)
        # per source: feature columns -> static unknowns (the design), and -> the right
        # hand side
        self.design = np.zeros((n_sources, self.p, self.n_static))
        self.rhs = np.zeros((n_sources, self.p))
        for a in range(n_sources):
            self.design[a, np.arange(N_THETA), np.arange(N_THETA)] = 1.0
            k, rest = N_THETA + a, N_THETA + n_sources + a
            if not scaled:
                self.rhs[a, [k, rest]] = 1.0
            elif a == 0:
                self.design[a, rest, N_THETA] = -1.0  # d
                self.rhs[a, k] = 1.0
            else:
                self.design[a, k, N_THETA + 1] = -1.0  # rho
                self.design[a, rest, N_THETA] = -1.0  # d
        self._walk_index: dict = {}

    def walk_index(self, moving: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(old H indices of the moving sources, the indices kept), cached."""
        if moving not in self._walk_index:
            old = np.concatenate([np.arange(self.h_of(m).start, self.h_of(m).stop)
                                  for m in moving])
            self._walk_index[moving] = (old, np.setdiff1d(np.arange(self.n), old))
        return self._walk_index[moving]

    def h_of(self, a: int) -> slice:
        return slice(self.n_static + 6 * a, self.n_static + 6 * a + 6)

    def physical(self, x: np.ndarray, covariance: np.ndarray) -> tuple:
        """(theta, its covariance, the sensor scales c_a, their std) from the static
        solution [theta', d, rho] and its covariance: theta = theta' / d."""
        if not self.scaled:
            return x[:N_THETA], covariance[:N_THETA, :N_THETA], np.ones(0), np.zeros(0)
        d = x[N_THETA]
        jac = np.zeros((N_THETA + self.n_scales, self.n_static))
        jac[:N_THETA, :N_THETA] = np.eye(N_THETA) / d
        jac[:N_THETA, N_THETA] = -x[:N_THETA] / d**2
        # scales: c_b = 1 / d, c_e = rho / d
        jac[N_THETA, N_THETA] = -1.0 / d**2
        values = [1.0 / d]
        if self.n_scales > 1:
            rho = x[N_THETA + 1]
            jac[N_THETA + 1, N_THETA] = -rho / d**2
            jac[N_THETA + 1, N_THETA + 1] = 1.0 / d
            values.append(rho / d)
        cov = jac @ covariance @ jac.T
        std = np.sqrt(np.maximum(np.diag(cov)[N_THETA:], 0.0))
        return x[:N_THETA] / d, cov[:N_THETA, :N_THETA], np.array(values), std


def features(rows) -> np.ndarray:
    """(n, 6, P) per row index: [Y_i, K_a,i for each source, L_a,i for each source]."""
    return np.concatenate([rows.regressor, np.transpose(rows.impulse, (0, 2, 1)),
                           np.transpose(rows.rest, (0, 2, 1))], axis=2)


class Block:
    """A block of rows held at one H per source (its value at the block's end): its mean
    row, the instrument of that row, and what weighting needs.

    The instrument is the row with the measured regressor Y replaced by Z, the regressor of
    the twist the target's momentum predicts (`instrument_at`): the robot's side measures
    how that momentum changes, the navigation of the other blocks its constant, so the
    navigation noise of this block is not in Z. Solved with Z on the left (instrumental
    variables), the rows need no errors-in-variables correction, and they stay linear in the
    unknowns whatever point Z was made at (that point only decides how efficient they are).
    """

    __slots__ = ('n', 'mean', 'instrument', 'dual', 'twist', 'basis', 'sigma', 'state_map', 'start',
                 'end', 'walk', 'broken', 'in_contact', 'weight', 'contribution')

    def __init__(self, layout: Layout, rows) -> None:
        self.n = len(rows)
        self.mean = features(rows).mean(axis=0)  # (6, P)
        self.instrument = self.mean  # the row itself until a prediction exists
        self.dual = rows.dual.mean(axis=0)  # the target's mean dual action matrix
        self.twist = rows.twist.mean(axis=0)  # and measured body twist
        self.basis = rows.basis[0]  # at the block's first row (for the weight)
        self.sigma = rows.sigma[0]
        self.state_map = rows.state_map[0]
        self.start, self.end = float(rows.stamp[0]), float(rows.stamp[-1])
        # the walks of its rows: from the end of the last block to the end of this one
        self.walk = rows.walk.sum(axis=0)
        self.broken = rows.broken[0].copy()  # before this block
        self.in_contact = bool(rows.in_contact.all())
        # set by the estimator: the row weight and the block's Normal with it
        self.weight: np.ndarray | None = None
        self.contribution: Normal | None = None

    def reference_change(self, d: float) -> np.ndarray:
        """(6,) z = K_0 / d + L_0: the target's momentum up to a constant, as the reference
        source (0) measures it (d = 1 / its scale; 1 when no scale is estimated)."""
        s = (self.mean.shape[1] - N_THETA) // 2
        return self.mean[:, N_THETA] / d + self.mean[:, N_THETA + s]

    def momentum_offset(self, theta: np.ndarray, d: float) -> np.ndarray:
        """(6,) Y theta - z: the constant the measured twist gives the momentum (noisy:
        this block's navigation noise is in it)."""
        return self.mean[:, :N_THETA] @ theta - self.reference_change(d)

    def instrument_at(self, theta: np.ndarray, momentum: np.ndarray | None) -> None:
        """Z from the twist theta's inertia gives the predicted momentum (6, world, about
        c0); None: the row itself."""
        if momentum is None:
            self.instrument = self.mean
            return
        body = pin.Inertia.FromDynamicParameters(theta)
        momentum = np.linalg.solve(self.dual, momentum)
        if MIXED:
            spin = self.twist[3:]
            twist = np.concatenate([momentum[:3] / body.mass - np.cross(spin, body.lever), spin])
        else:
            twist = np.linalg.solve(body.matrix(), momentum)
        out = self.mean.copy()
        out[:, :N_THETA] = momentum_regressors(self.dual[None], twist[None])[0]
        self.instrument = out

    def per_sample_walk(self) -> np.ndarray:
        """(S, 6, 6) mean covariance of a row's H about the block's H (its value at the
        block's end): row j of n is (n - 1 - j) row walks away, (n - 1) / 2 on average."""
        if self.n <= 1:
            return np.zeros_like(self.walk)
        return self.walk * ((self.n - 1) / 2.0 / self.n)


def row_covariance(basis: np.ndarray, sigma: np.ndarray, theta: np.ndarray | None,
                   state_map: np.ndarray, state_sigma: np.ndarray, floor: np.ndarray,
                   within: np.ndarray, prior: np.ndarray, layout: Layout) -> np.ndarray:
    """(R, R) noise covariance of one sample's rows: the navigation noise through the
    regressor at theta (common to every source: the same Y), the noise of the robot's own
    measurements through each source's rest (correlated between sources), a floor, the walk
    within the block per source; `prior` stands in for the first before theta."""
    s = layout.s
    if theta is None:
        common = prior
    else:
        g = np.einsum('mik,k->im', basis, theta) * sigma  # (6, 12)
        common = g @ g.T
    cov = np.tile(common, (s, s))
    robot = state_map.reshape(6 * s, -1) * state_sigma  # (R, 15)
    cov += robot @ robot.T
    for a in range(s):
        block = slice(6 * a, 6 * a + 6)
        cov[block, block] += floor + within[a]
    return 0.5 * (cov + cov.T)


class Normal:
    """Normal equations over x = [theta', scales, H] of rows with walking H: the
    instrumental ones that give the solution (A_zy x = g_z, instrument on the left), the
    instrument's own information A_zz (its inverse: the covariance, the bound at the point
    the instrument was made at), and the plain least squares (A_yy, g_y, y'Wy: the residual
    at any x)."""

    __slots__ = ('zy', 'gz', 'zz', 'yy', 'gy', 'rr')

    def __init__(self, zy, gz, zz, yy, gy, rr) -> None:
        self.zy, self.gz, self.zz, self.yy, self.gy, self.rr = zy, gz, zz, yy, gy, rr

    @classmethod
    def zero(cls, n: int) -> 'Normal':
        return cls(np.zeros((n, n)), np.zeros(n), np.zeros((n, n)), np.zeros((n, n)),
                   np.zeros(n), 0.0)

    def __add__(self, other: 'Normal') -> 'Normal':
        return Normal(self.zy + other.zy, self.gz + other.gz, self.zz + other.zz,
                      self.yy + other.yy, self.gy + other.gy, self.rr + other.rr)

    def residual(self, x: np.ndarray) -> float:
        """The weighted residual of the rows (and walks) at x."""
        return max(float(x @ self.yy @ x - 2 * x @ self.gy + self.rr), 0.0)


def _normal(left: np.ndarray, right: np.ndarray, n: int, w4: np.ndarray,
            layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(A, g) of n rows with mean features `right` (6, P), their equations taken with the
    features `left` (the instrument, or the rows themselves)."""
    ns = layout.n_static
    design_l = np.einsum('ip,apu->aiu', left, layout.design)  # (S, 6, n_static)
    design_r = np.einsum('ip,apu->aiu', right, layout.design)
    rhs = right @ layout.rhs.T  # (6, S)
    wl = np.einsum('aibj,aiu->bju', w4, design_l)  # W applied to the left design
    a = np.zeros((layout.n, layout.n))
    g = np.zeros(layout.n)
    a[:ns, :ns] = n * np.einsum('bju,bjv->uv', wl, design_r)
    g[:ns] = n * np.einsum('bju,jb->u', wl, rhs)
    a[:ns, ns:] = -n * wl.reshape(-1, ns).T  # H_a enters row (a, i) with -1
    a[ns:, :ns] = -n * np.einsum('aibj,bju->aiu', w4, design_r).reshape(-1, ns)
    a[ns:, ns:] = n * w4.reshape(layout.rows, layout.rows)
    g[ns:] = -n * np.einsum('aibj,jb->ai', w4, rhs).ravel()
    return a, g


def block_information(block: Block, weight: np.ndarray, layout: Layout) -> Normal:
    """The block's n rows (its mean row n times) with row weight `weight` (R, R).

    Row (a, i) of source a is f_i @ design_a on the static unknowns, -1 on H_a, and
    f_i @ rhs_a on the right.
    """
    s = layout.s
    w4 = weight.reshape(s, 6, s, 6)
    n, f, z = block.n, block.mean, block.instrument
    yy, gy = _normal(f, f, n, w4, layout)
    rhs = f @ layout.rhs.T
    rr = n * float(np.einsum('ia,aibj,jb->', rhs, w4, rhs))
    if z is f:
        return Normal(yy, gy, yy, yy, gy, rr)
    zy, gz = _normal(z, f, n, w4, layout)
    zz = _normal(z, z, n, w4, layout)[0]
    return Normal(zy, gz, zz, yy, gy, rr)


def _eliminate(a: np.ndarray, g: np.ndarray | None, qi: np.ndarray,
               m: int) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The old H (the last k unknowns of a) walked to new ones with information qi (k, k)
    and eliminated: (A, g, what the eliminated part took from y'Wy). A need not be
    symmetric (instrumental equations)."""
    k = len(qi)
    col = np.vstack([a[:m, m:], -qi])  # (n, k): [kept; H_new] x H_old
    row = np.hstack([a[m:, :m], -qi])  # (k, n): H_old x [kept; H_new]
    pivot = a[m:, m:] + qi
    rhs = row if g is None else np.hstack([row, g[m:, None]])
    try:
        solved = np.linalg.solve(pivot, rhs)
    except np.linalg.LinAlgError:
        solved = np.linalg.lstsq(pivot, rhs, rcond=None)[0]
    a_new = np.zeros_like(a)
    a_new[:m, :m] = a[:m, :m]
    a_new[m:, m:] = qi
    a_new -= col @ solved[:, :len(a)]
    if g is None:
        return a_new, None, 0.0
    g_new = np.concatenate([g[:m], np.zeros(k)]) - col @ solved[:, -1]
    return a_new, g_new, float(g[m:] @ solved[:, -1])


def walk(normal: Normal, covariance: np.ndarray, broken: np.ndarray,
         layout: Layout) -> Normal:
    """Every H takes a random-walk step (S, 6, 6 covariance; a broken source's H starts
    afresh, one with a zero covariance stays) and the old ones are marginalised."""
    moving, q_inv = [], []
    for source in range(layout.s):
        if broken[source]:
            moving.append(source)
            q_inv.append(np.zeros((6, 6)))
        elif covariance[source].any():
            moving.append(source)
            q_inv.append(np.linalg.inv(covariance[source] + 1e-18 * _EYE6))
    if not moving:
        return normal
    k = 6 * len(moving)
    qi = np.zeros((k, k))
    for i, inv in enumerate(q_inv):
        qi[6 * i:6 * i + 6, 6 * i:6 * i + 6] = inv
    everything = len(moving) == layout.s
    order = None
    if not everything:  # put the moving H last, as when all move
        old, keep = layout.walk_index(tuple(moving))
        order = np.concatenate([keep, old])
    m = layout.n - k  # what stays: the static unknowns and any H that does not move

    def ordered(x):
        if order is None:
            return x
        return x[np.ix_(order, order)] if x.ndim == 2 else x[order]

    def back(x):
        if order is None:
            return x
        inverse = np.argsort(order)
        return x[np.ix_(inverse, inverse)] if x.ndim == 2 else x[inverse]

    def symmetric(x):
        return 0.5 * (x + x.T)

    yy, gy, taken = _eliminate(ordered(normal.yy), ordered(normal.gy), qi, m)
    if normal.zy is normal.yy:  # no instrument yet: one system
        yy, gy = symmetric(back(yy)), back(gy)
        return Normal(yy, gy, yy, yy, gy, normal.rr - taken)
    zy, gz, _ = _eliminate(ordered(normal.zy), ordered(normal.gz), qi, m)
    zz = _eliminate(ordered(normal.zz), None, qi, m)[0]
    return Normal(back(zy), back(gz), symmetric(back(zz)), symmetric(back(yy)), back(gy),
                  normal.rr - taken)


# ---------------------------------------------------------------- the reference momentum
# The constant H of the reference source, seen by each block through its offset
# (Block.momentum_offset) with the noise of its mean row, walks between blocks: a Kalman
# filter in information form (Lambda, eta) over the blocks predicts it at a block from the
# others (forward and backward, the block itself left out), which makes the instruments.

def chain_start() -> tuple[np.ndarray, np.ndarray]:
    """No information about H."""
    return np.zeros((6, 6)), np.zeros(6)


def chain_walk(info: tuple, walk_covariance: np.ndarray, broken: bool) -> tuple:
    """The information about H after a walk step (a break forgets it)."""
    lam, eta = info
    if broken:
        return chain_start()
    if not walk_covariance.any():
        return info
    gain = np.linalg.inv(_EYE6 + lam @ walk_covariance)
    lam = gain @ lam
    return 0.5 * (lam + lam.T), gain @ eta


def chain_see(info: tuple, offset: np.ndarray, covariance: np.ndarray) -> tuple:
    """The information about H after a block's offset, seen with noise `covariance`."""
    lam, eta = info
    seen = np.linalg.inv(covariance)
    return lam + seen, eta + seen @ offset


def chain_mean(info: tuple) -> np.ndarray | None:
    """The estimate of H, or None without information in every direction."""
    lam, eta = info
    if np.linalg.eigvalsh(lam)[0] <= 1e-12 * max(np.trace(lam), 1e-300):
        return None
    return np.linalg.solve(lam, eta)
