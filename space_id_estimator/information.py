"""Information-form accumulation of the row sources (rows.py) with walking momenta.

The unknowns are x = [theta (10), c (one scale per source), H (6 per source)]. Samples are
grouped in blocks within which every H is held constant; between blocks each H takes a
random-walk step with the covariance of the noise integrated into its impulse, and the
old H is marginalised (a Kalman smoother in information form), so the information stays
(16 + 7 S)^2 whatever the run length.

A block keeps the exact second moments of its samples' rows (`Block`), so its
contribution can be formed for any row weight: every sample's rows count, not a block mean
(no information of the samples within a block is lost), and a block can be weighted again
when the estimate the weights come from improves (estimator.py re-linearises a window).
"""

import numpy as np

N_THETA = 10
_EYE6 = np.eye(6)


class Layout:
    """Where each unknown and each feature column sits, for S sources."""

    def __init__(self, n_sources: int) -> None:
        self.s = n_sources
        self.n_static = N_THETA + n_sources  # theta and the scales
        self.n = self.n_static + 6 * n_sources
        self.rows = 6 * n_sources
        # per-sample feature columns: [Y (10), -K_a (S), L_a (S)]
        self.p = N_THETA + 2 * n_sources
        self.theta = slice(0, N_THETA)
        self.h = slice(self.n_static, self.n)

    def scale(self, a: int) -> int:
        return N_THETA + a

    def h_of(self, a: int) -> slice:
        return slice(self.n_static + 6 * a, self.n_static + 6 * a + 6)

    def design_columns(self, a: int) -> list[int]:
        """Feature columns of source a's design row: Y, then -K_a."""
        return [*range(N_THETA), N_THETA + a]

    def design_slots(self, a: int) -> list[int]:
        """Unknowns those columns multiply: theta, then c_a."""
        return [*range(N_THETA), self.scale(a)]

    def rest_column(self, a: int) -> int:
        return N_THETA + self.s + a


def features(sample, layout: Layout) -> np.ndarray:
    """(6, P) per row index: [Y_i, -K_a,i for each source, L_a,i for each source]."""
    return np.hstack([sample.regressor, -sample.impulse.T, sample.rest.T])


class Block:
    """The exact second moments of a block's sample rows, and what weighting needs."""

    __slots__ = ('n', 'moments', 'sums', 'noise', 'basis', 'sigma', 'state_map', 'start',
                 'end', 'walk', 'broken', 'in_contact', 'weight', 'contribution', 'smoothed')

    def __init__(self, layout: Layout, sample) -> None:
        p = layout.p
        self.n = 0
        self.moments = np.zeros((6 * p, 6 * p))  # sum of f f^T, f = features.ravel()
        self.sums = np.zeros((6, p))
        # sum over samples of E[vec(dY) vec(dY)^T]: the regressor noise, each sample's own
        self.noise = np.zeros((6 * N_THETA, 6 * N_THETA))
        self.basis = sample.basis  # at the block's first sample (for the weight)
        self.sigma = sample.sigma
        self.state_map = sample.state_map
        self.start = self.end = sample.stamp
        # the walks of its samples: from the end of the last block to the end of this one
        self.walk = np.zeros((layout.s, 6, 6))
        self.broken = sample.broken.copy()  # before this block
        self.in_contact = sample.in_contact
        # set by the estimator: the row weight, the block's (A, g, y'Wy) with it, and the
        # smoothed covariance of its H (for the bias)
        self.weight: np.ndarray | None = None
        self.contribution: tuple | None = None
        self.smoothed: np.ndarray | None = None

    def add(self, f: np.ndarray, sample) -> None:
        flat = f.ravel()
        self.moments += np.outer(flat, flat)
        self.sums += f
        scaled = (sample.basis * sample.sigma[:, None, None]).reshape(len(sample.sigma), -1)
        self.noise += scaled.T @ scaled
        self.walk += sample.walk
        self.n += 1
        self.end = sample.stamp

    def per_sample_walk(self) -> np.ndarray:
        """(S, 6, 6) mean covariance of a sample's H about the block's H (its value at the
        block's end): sample j of n is (n - 1 - j) sample walks away, (n - 1) / 2 on
        average."""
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


def block_information(block: Block, weight: np.ndarray,
                      layout: Layout) -> tuple[np.ndarray, np.ndarray, float]:
    """(A, g, y'Wy) of every sample row of the block with row weight `weight` (R, R), over
    x = [theta, c, H]: the exact sum over samples, from the block's moments."""
    p, s = layout.p, layout.s
    moments = block.moments.reshape(6, p, 6, p)
    a_out = np.zeros((layout.n, layout.n))
    g_out = np.zeros(layout.n)
    yy = 0.0
    for a in range(s):
        ra, da, sa, la = slice(6 * a, 6 * a + 6), layout.design_columns(a), \
            layout.design_slots(a), layout.rest_column(a)
        for b in range(s):
            rb, db, sb, lb = slice(6 * b, 6 * b + 6), layout.design_columns(b), \
                layout.design_slots(b), layout.rest_column(b)
            w = weight[ra, rb]
            q = np.einsum('ij,ipjq->pq', w, moments)  # (P, P): sum_k f_a W_ab f_b^T
            a_out[np.ix_(sa, sb)] += q[np.ix_(da, db)]
            g_out[sa] += q[da, lb]
            yy += q[la, lb]
            # H_b enters row (b, j) with -1: cross terms with the design and the rest
            cross = block.sums[:, da].T @ w  # (nD, 6): sum_k f_a^T W_ab
            a_out[np.ix_(sa, range(layout.h_of(b).start, layout.h_of(b).stop))] -= cross
            a_out[layout.h_of(b), layout.h_of(a)] += block.n * w.T
            g_out[layout.h_of(b)] -= w.T @ block.sums[:, la]
    # the lower-left H x design part, by symmetry
    a_out[layout.h, :layout.n_static] = a_out[:layout.n_static, layout.h].T
    return a_out, g_out, yy


def walk(a: np.ndarray, g: np.ndarray, yy: float, covariance: np.ndarray,
         broken: np.ndarray, layout: Layout) -> tuple[np.ndarray, np.ndarray, float]:
    """Every H takes a random-walk step (S, 6, 6 covariance; a broken source's H starts
    afresh, one with a zero covariance stays) and the old ones are marginalised."""
    moving, q_inv = [], []
    for source in range(layout.s):
        q = covariance[source]
        if broken[source]:
            moving.append(source)
            q_inv.append(np.zeros((6, 6)))
        elif np.any(q):
            moving.append(source)
            q_inv.append(np.linalg.inv(q + 1e-18 * _EYE6))
    if not moving:
        return a, g, yy
    old = np.concatenate([np.arange(layout.h_of(m).start, layout.h_of(m).stop)
                          for m in moving])
    keep = np.setdiff1d(np.arange(layout.n), old)
    # joint information over [kept, H_old(moving), H_new(moving)], then H_old out
    k = len(old)
    qi = np.zeros((k, k))
    for i, inv in enumerate(q_inv):
        qi[6 * i:6 * i + 6, 6 * i:6 * i + 6] = inv
    a_kk, a_ko, a_oo = a[np.ix_(keep, keep)], a[np.ix_(keep, old)], a[np.ix_(old, old)]
    g_k, g_o = g[keep], g[old]
    # [kept; H_new] x H_old coupling, and H_old's own information
    cross = np.vstack([a_ko, -qi])
    h_oo = a_oo + qi
    try:
        solved = np.linalg.solve(h_oo, np.hstack([cross.T, g_o[:, None]]))
    except np.linalg.LinAlgError:
        solved = np.linalg.lstsq(h_oo, np.hstack([cross.T, g_o[:, None]]), rcond=None)[0]
    top = np.zeros((len(keep) + k, len(keep) + k))
    top[:len(keep), :len(keep)] = a_kk
    top[len(keep):, len(keep):] = qi
    top -= cross @ solved[:, :-1]
    vec = np.concatenate([g_k, np.zeros(k)]) - cross @ solved[:, -1]
    yy -= float(g_o @ solved[:, -1])
    order = np.concatenate([keep, old])  # the new H take the old ones' places
    a_new = np.zeros_like(a)
    g_new = np.zeros_like(g)
    a_new[np.ix_(order, order)] = top
    g_new[order] = vec
    return 0.5 * (a_new + a_new.T), g_new, yy


def h_walk(info: np.ndarray, covariance: np.ndarray, broken: np.ndarray,
           layout: Layout) -> np.ndarray:
    """The same step for an information about the H alone (the bias smoother)."""
    out = info.copy()
    for source in range(layout.s):
        block = slice(6 * source, 6 * source + 6)
        if broken[source]:
            out[block, :] = 0.0
            out[:, block] = 0.0
    moving = [s for s in range(layout.s) if not broken[s] and np.any(covariance[s])]
    if not moving:
        return out
    q = np.zeros_like(info)
    for source in moving:
        block = slice(6 * source, 6 * source + 6)
        q[block, block] = covariance[source]
    return out @ np.linalg.inv(np.eye(len(info)) + q @ out)


def theta_bias(block: Block, weight: np.ndarray, smoothed: np.ndarray,
               layout: Layout) -> np.ndarray:
    """Expected errors-in-variables part of the (static) information of a block: the
    navigation noise of every sample's regressor, sum_k E[dY_k^T (W - W P W) dY_k] summed
    over the rows of every source (they share Y), P the smoothed covariance of the
    block's H."""
    m = weight - weight @ smoothed @ weight
    s = layout.s
    folded = sum(m[6 * a:6 * a + 6, 6 * b:6 * b + 6] for a in range(s) for b in range(s))
    noise = block.noise.reshape(6, N_THETA, 6, N_THETA)
    out = np.zeros((layout.n_static, layout.n_static))
    out[:N_THETA, :N_THETA] = np.einsum('ij,ipjq->pq', folded, noise)
    return 0.5 * (out + out.T)
