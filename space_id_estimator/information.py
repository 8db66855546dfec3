"""Information-form accumulation of the row sources (rows.py) with walking momenta
(docs/estimator.md, Equations, E1 and E3-E7).

The unknowns are x = [theta' (10), the scale unknowns, H (6 per source)]. Rows are grouped
in blocks within which every H is held constant; between blocks each H takes a random-walk
step with the covariance of the noise integrated into its impulse, and the old H is
marginalised (a Kalman smoother in information form), so the information stays bounded
whatever the run length. A block keeps its mean row (`Block`), so its contribution can be
formed for any row weight and linearisation point, and a block can be weighted and
linearised again when the estimate they come from improves (estimator.py re-linearises a
window).

Scales. Without them a row of source a is Y_k theta - H_a = K_a,k + L_a,k (E2). A sensor's scale
bias b (measured = (1 + b) acting) is estimated by dividing each row by c = 1 / (1 + b) of
the reference source (the base wrench, if used): Y theta' - d L_a - H'_a = K_a, with
theta' = theta / c and d = 1 / c, so that the measured impulse K, whose integrated noise is
what makes H walk, stays on the right-hand side (as a regressor it would take part of its
own random walk for signal: a scale biased by several sigma, measured). With both sources
the joint-effort rows read Y theta' - rho K_e - d L_e - H'_e = 0, rho = c_e / c_b: its
impulse's walk is the smaller one.
"""

import numpy as np

N_THETA = 10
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
    row, the second moments of the navigation noise in that mean's regressor, and what
    weighting needs."""

    __slots__ = ('n', 'mean', 'noise', 'basis', 'sigma', 'state_map', 'end', 'walk', 'broken',
                 'step', 'weight', 'contribution', 'bias')

    def __init__(self, layout: Layout, rows) -> None:
        self.n = n = len(rows)
        self.mean = features(rows).mean(axis=0)  # (6, P)
        # E[vec(dY) vec(dY)^T] of the mean regressor's noise dY: each row's own noise
        scaled = (rows.basis * rows.sigma[:, :, None, None]).reshape(-1, 6 * N_THETA)
        self.noise = scaled.T @ scaled / n**2
        self.basis = rows.basis[0]  # at the block's first row (for the weight)
        self.sigma = rows.sigma[0]
        self.state_map = rows.state_map[0]
        self.end = float(rows.stamp[-1])
        # the walks of its rows: from the end of the last block to the end of this one
        self.walk = rows.walk.sum(axis=0)
        self.broken = rows.broken[0].copy()  # before this block
        self.step = None  # its `walk_step`, made by the estimator
        # set by the estimator: the row weight, the block's NormalEquations with it, and the
        # errors-in-variables bias that NormalEquations carries (`theta_bias`)
        self.weight: np.ndarray | None = None
        self.contribution: NormalEquations | None = None
        self.bias = np.zeros((N_THETA, N_THETA))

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


class NormalEquations:
    """NormalEquations equations A x = g over x = [theta', scales, H] of rows with walking H, and
    y'Wy (the residual at any x)."""

    __slots__ = ('a', 'g', 'rr')

    def __init__(self, a: np.ndarray, g: np.ndarray, rr: float) -> None:
        self.a, self.g, self.rr = a, g, rr

    @classmethod
    def zero(cls, n: int) -> 'NormalEquations':
        return cls(np.zeros((n, n)), np.zeros(n), 0.0)

    def __add__(self, other: 'NormalEquations') -> 'NormalEquations':
        return NormalEquations(self.a + other.a, self.g + other.g, self.rr + other.rr)

    def residual(self, x: np.ndarray) -> float:
        """The weighted residual of the rows (and walks) at x."""
        return max(float(x @ self.a @ x - 2 * x @ self.g + self.rr), 0.0)


def block_information(block: Block, weight: np.ndarray, layout: Layout) -> NormalEquations:
    """The block's n rows (its mean row n times) with row weight `weight` (R, R).

    Row (a, i) of source a is f_i @ design_a on the static unknowns, -1 on H_a, and
    f_i @ rhs_a on the right.
    """
    s, ns, n, f = layout.s, layout.n_static, block.n, block.mean
    w4 = weight.reshape(s, 6, s, 6)
    design = np.einsum('ip,apu->aiu', f, layout.design)  # (S, 6, n_static)
    rhs = f @ layout.rhs.T  # (6, S)
    wd = np.einsum('aibj,aiu->bju', w4, design)  # W applied to the design
    a = np.zeros((layout.n, layout.n))
    g = np.zeros(layout.n)
    a[:ns, :ns] = n * np.einsum('bju,bjv->uv', wd, design)
    g[:ns] = n * np.einsum('bju,jb->u', wd, rhs)
    a[:ns, ns:] = -n * wd.reshape(-1, ns).T  # H_a enters row (a, i) with -1
    a[ns:, :ns] = a[:ns, ns:].T
    a[ns:, ns:] = n * weight
    g[ns:] = -n * np.einsum('aibj,jb->ai', w4, rhs).ravel()
    rr = n * float(np.einsum('ia,aibj,jb->', rhs, w4, rhs))
    return NormalEquations(a, g, rr)


def _eliminate(a: np.ndarray, g: np.ndarray, qi: np.ndarray,
               m: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The old H (the last k unknowns of a) walked to new ones with information qi (k, k)
    and eliminated: (A, g, what the eliminated part took from y'Wy)."""
    k = len(qi)
    col = np.vstack([a[:m, m:], -qi])  # (n, k): [kept; H_new] x H_old
    pivot = a[m:, m:] + qi
    rhs = np.hstack([col.T, g[m:, None]])
    try:
        solved = np.linalg.solve(pivot, rhs)
    except np.linalg.LinAlgError:
        solved = np.linalg.lstsq(pivot, rhs, rcond=None)[0]
    a_new = np.zeros_like(a)
    a_new[:m, :m] = a[:m, :m]
    a_new[m:, m:] = qi
    a_new -= col @ solved[:, :len(a)]
    g_new = np.concatenate([g[:m], np.zeros(k)]) - col @ solved[:, -1]
    return a_new, g_new, float(g[m:] @ solved[:, -1])


def walk_step(covariance: np.ndarray, broken: np.ndarray, layout: Layout) -> tuple | None:
    """What a walk step of every H takes (S, 6, 6 covariance; a broken source's H starts
    afresh, one with a zero covariance stays): (the moving sources, the information of
    their step), or None when no H moves. Made once per block, used at every re-weighting."""
    moving, q_inv = [], []
    for source in range(layout.s):
        if broken[source]:
            moving.append(source)
            q_inv.append(np.zeros((6, 6)))
        elif covariance[source].any():
            moving.append(source)
            q_inv.append(np.linalg.inv(covariance[source] + 1e-18 * _EYE6))
    if not moving:
        return None
    k = 6 * len(moving)
    qi = np.zeros((k, k))
    for i, inv in enumerate(q_inv):
        qi[6 * i:6 * i + 6, 6 * i:6 * i + 6] = inv
    return tuple(moving), qi


def walk(normal: NormalEquations, step: tuple | None, layout: Layout) -> NormalEquations:
    """Every H takes its random-walk step (`walk_step`) and the old ones are marginalised."""
    if step is None:
        return normal
    moving, qi = step
    k = len(qi)
    order = None
    if len(moving) < layout.s:  # put the moving H last, as when all move
        old, keep = layout.walk_index(moving)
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

    a, g, taken = _eliminate(ordered(normal.a), ordered(normal.g), qi, m)
    a = back(a)
    return NormalEquations(0.5 * (a + a.T), back(g), normal.rr - taken)


# ------------------------------------------------- the errors-in-variables bias
# Noise dY in a block's mean regressor adds E[dY^T M dY] to the information about theta,
# M = n W - n W P n W from eliminating the momenta H: P is the smoothed covariance of the
# block's H in the H-only model (a random walk seen through the rows with weights n W),
# which depends on the weights and the walks, not on the data. Subtracting it
# (bias-compensated least squares) removes the bias; the plain sum of dY^T n W dY
# over-corrects by the part the elimination of H has already taken.

def h_start(layout: Layout) -> np.ndarray:
    """No information about the H."""
    return np.zeros((layout.rows, layout.rows))


def h_walk(info: np.ndarray, covariance: np.ndarray, broken: np.ndarray) -> np.ndarray:
    """The information about the H (R, R) after each takes its walk step (S, 6, 6); a broken
    source's H is forgotten."""
    info = info.copy()
    for source in np.flatnonzero(broken):
        part = slice(6 * source, 6 * source + 6)
        info[part, :] = 0.0
        info[:, part] = 0.0
    if not covariance.any():
        return info
    q = np.zeros_like(info)
    for source, cov in enumerate(covariance):
        q[6 * source:6 * source + 6, 6 * source:6 * source + 6] = cov
    out = info @ np.linalg.inv(np.eye(len(info)) + q @ info)
    return 0.5 * (out + out.T)


def h_step(info: np.ndarray, block: Block) -> np.ndarray:
    """The information about the H after the block's walk and then its rows."""
    return h_walk(info, block.walk, block.broken) + block.n * block.weight


def theta_bias(block: Block, smoothed: np.ndarray, layout: Layout) -> np.ndarray:
    """(10, 10) E[dY^T M dY] of the block, P = `smoothed`, M folded over the sources (they
    share Y; their rows, the design's identity on theta')."""
    w = block.n * block.weight
    m = w - w @ smoothed @ w
    s = layout.s
    folded = m.reshape(s, 6, s, 6).sum(axis=(0, 2))
    out = np.einsum('ij,ipjq->pq', folded, block.noise.reshape(6, N_THETA, 6, N_THETA))
    return 0.5 * (out + out.T)


def smooth_biases(blocks, prior: np.ndarray, layout: Layout) -> np.ndarray:
    """Every block's `bias` from its smoothed H covariance (a two-filter smoother of the
    H-only model over `blocks`, `prior` the information before the first); returns the
    forward information after the last."""
    forward, info = [], prior
    for block in blocks:
        info = h_step(info, block)
        forward.append(info)
    after = h_start(layout)  # about H_k from the blocks after k
    for block, before in zip(reversed(blocks), reversed(forward), strict=True):
        block.bias = theta_bias(block, np.linalg.inv(before + after), layout)  # n W > 0 in it
        after = h_walk(after + block.n * block.weight, block.walk, block.broken)
    return info
