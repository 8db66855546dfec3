"""WalkBias against a dense reference: the errors-in-variables bias with the momentum eliminated.

The reference builds the joint information of every block's momentum H_b directly: the block
weights W_b on the diagonal plus the random-walk prior Q^-1 between consecutive H (H shared
exactly between blocks with no walk, no link across a gap), inverts it for the smoothed
covariances P_bb and sums S_bi^T (W_b - W_b P_bb W_b) S_bi. Checked: `total()` matches it with
the whole history in the ring, with and without walks; a gap decouples the two sides; blocks
that left a short ring are final (smoothed with the lag they saw, unchanged afterwards);
`reset()` starts afresh; `total()` is symmetric.
"""

import numpy as np
import pytest

from space_id_estimator.bias import WalkBias

WALK = 'walk'
GAP = 'gap'


def _spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T / n + 0.2 * np.eye(n))


def _blocks(seed: int, count: int, k: int = 3):
    """Random block weights (6, 6), noise bases (k, 6, 10) and walk covariances (6, 6)."""
    rng = np.random.default_rng(seed)
    weights = [_spd(rng, 6, scale=10.0 ** rng.uniform(-1, 1)) for _ in range(count)]
    bases = [rng.standard_normal((k, 6, 10)) for _ in range(count)]
    walks = [_spd(rng, 6, scale=0.3) for _ in range(count)]
    return weights, bases, walks


def _reference_terms(weights, bases, links) -> list[np.ndarray]:
    """Per-block bias terms from the dense H-only model.

    links[b] joins block b to b + 1: a (6, 6) walk covariance, None (H unchanged) or GAP.
    """
    var = [0]
    for link in links:
        var.append(var[-1] if link is None else var[-1] + 1)
    size = 6 * (var[-1] + 1)
    info = np.zeros((size, size))

    def sl(b):
        return slice(6 * var[b], 6 * var[b] + 6)

    for b, w in enumerate(weights):
        info[sl(b), sl(b)] += w
    for b, link in enumerate(links):
        if link is None or isinstance(link, str):
            continue
        qi = np.linalg.inv(link)
        info[sl(b), sl(b)] += qi
        info[sl(b + 1), sl(b + 1)] += qi
        info[sl(b), sl(b + 1)] -= qi
        info[sl(b + 1), sl(b)] -= qi
    cov = np.linalg.inv(info)
    terms = []
    for b, (w, s) in enumerate(zip(weights, bases, strict=True)):
        m = w - w @ cov[sl(b), sl(b)] @ w
        terms.append(sum(si.T @ m @ si for si in s))
    return terms


def _feed(bias: WalkBias, weights, bases, links) -> None:
    for b, (w, s) in enumerate(zip(weights, bases, strict=True)):
        bias.add(w, s)
        if b < len(links):
            link = links[b]
            if link is GAP:
                bias.forget()
            elif link is not None:
                bias.walk(link)


def _plain(weights, bases) -> np.ndarray:
    """The sum of S^T W S, what the bias would be without eliminating H."""
    return sum(sum(si.T @ w @ si for si in s) for w, s in zip(weights, bases, strict=True))


def _assert_close(actual: np.ndarray, expected: np.ndarray, scale: float | None = None,
                  rtol: float = 1e-9) -> None:
    """Equal to `rtol` relative to `scale` (default: the largest entry expected)."""
    scale = np.abs(expected).max() if scale is None else scale
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rtol * scale)


@pytest.mark.parametrize('pattern', ['walks', 'constant', 'mixed'])
def test_total_matches_the_dense_reference_with_the_whole_history_in_the_ring(pattern):
    count = 7
    weights, bases, walks = _blocks(seed=11, count=count)
    links = {
        'walks': walks[:count - 1],
        'constant': [None] * (count - 1),
        'mixed': [walks[0], None, walks[2], walks[3], None, walks[5]],
    }[pattern]
    bias = WalkBias(lag=count)
    _feed(bias, weights, bases, links)
    expected = sum(_reference_terms(weights, bases, links))
    _assert_close(bias.total(), expected)
    # the elimination of H removed a real share: the plain sum S^T W S is far larger
    plain = _plain(weights, bases)
    assert np.trace(plain - expected) > 0.1 * np.trace(plain)


def test_a_single_block_keeps_only_what_its_own_momentum_does_not_absorb():
    weights, bases, _ = _blocks(seed=3, count=1)
    bias = WalkBias()
    bias.add(weights[0], bases[0])
    # H alone absorbs everything the block's six rows see: W - W W^-1 W = 0
    _assert_close(bias.total(), np.zeros((10, 10)), scale=np.abs(_plain(weights, bases)).max())


def test_walks_leave_more_bias_than_a_constant_momentum():
    count = 5
    weights, bases, walks = _blocks(seed=5, count=count)
    walking = WalkBias(lag=count)
    _feed(walking, weights, bases, walks[:count - 1])
    constant = WalkBias(lag=count)
    _feed(constant, weights, bases, [None] * (count - 1))
    # a walking H is known less well from the other blocks: it absorbs more of each block
    difference = np.linalg.eigvalsh(constant.total() - walking.total())
    assert difference.min() > -1e-9 * np.abs(difference).max()
    assert difference.max() > 0.0
    # far too quick a walk decouples the blocks entirely: each block absorbs all of itself
    loose = WalkBias(lag=count)
    _feed(loose, weights, bases, [1e12 * np.eye(6)] * (count - 1))
    np.testing.assert_allclose(loose.total(), np.zeros((10, 10)), atol=1e-6)


def test_a_gap_decouples_the_blocks_before_and_after_it():
    count = 8
    weights, bases, walks = _blocks(seed=21, count=count)
    links = [walks[0], walks[1], None, GAP, walks[4], None, walks[6]]
    joined = WalkBias(lag=count)
    _feed(joined, weights, bases, links)
    before, after = WalkBias(lag=count), WalkBias(lag=count)
    _feed(before, weights[:4], bases[:4], links[:3])
    _feed(after, weights[4:], bases[4:], links[4:])
    _assert_close(joined.total(), before.total() + after.total())
    _assert_close(joined.total(), sum(_reference_terms(weights, bases, links)))
    # the gap matters: with a walk in its place the total differs
    bridged = WalkBias(lag=count)
    _feed(bridged, weights, bases, [*links[:3], walks[3], *links[4:]])
    assert np.abs(bridged.total() - joined.total()).max() > 1e-6 * np.abs(
        joined.total()).max()


def test_blocks_that_left_a_short_ring_are_final_and_smoothed_with_the_lag_they_saw():
    count, lag = 9, 3
    weights, bases, walks = _blocks(seed=8, count=count)
    links = walks[:count - 1]
    scale = np.abs(_plain(weights, bases)).max()
    bias = WalkBias(lag=lag)
    seen_final = []
    for n in range(1, count + 1):
        bias.add(weights[n - 1], bases[n - 1])
        # block j (0-based) leaves the ring once block j + lag has come, smoothed with it
        left = max(0, n - lag)
        final = sum((_reference_terms(weights[:j + lag + 1], bases[:j + lag + 1],
                                      links[:j + lag])[j] for j in range(left)),
                    np.zeros((10, 10)))
        ring = _reference_terms(weights[:n], bases[:n], links[:n - 1])[left:]
        _assert_close(bias.final, final, scale)
        _assert_close(bias.total(), final + sum(ring), scale)
        seen_final.append(bias.final.copy())
        if n < count:
            bias.walk(links[n - 1])
    # what was final stays: `final` only ever grows by the block leaving the ring
    for n in range(lag + 1, count + 1):
        j = n - lag - 1
        term = _reference_terms(weights[:j + lag + 1], bases[:j + lag + 1], links[:j + lag])[j]
        _assert_close(seen_final[n - 1] - seen_final[n - 2], term, scale)
    # and the short ring is an approximation: the full smoother differs for the early blocks
    exact = sum(_reference_terms(weights, bases, links))
    assert np.abs(bias.total() - exact).max() > 1e-12 * np.abs(exact).max()


def test_reset_zeroes_everything_and_starts_afresh():
    count = 6
    weights, bases, walks = _blocks(seed=2, count=count)
    bias = WalkBias(lag=2)
    _feed(bias, weights, bases, walks[:count - 1])
    bias.walk(walks[-1])  # a pending walk is forgotten too
    assert np.abs(bias.total()).max() > 0.0
    bias.reset()
    np.testing.assert_array_equal(bias.total(), np.zeros((10, 10)))
    np.testing.assert_array_equal(bias.final, np.zeros((10, 10)))
    fresh = WalkBias(lag=2)
    _feed(bias, weights[2:], bases[2:], walks[2:count - 1])
    _feed(fresh, weights[2:], bases[2:], walks[2:count - 1])
    np.testing.assert_array_equal(bias.total(), fresh.total())


def test_total_is_symmetric_and_a_copy():
    count = 6
    weights, bases, walks = _blocks(seed=4, count=count)
    bias = WalkBias(lag=3)
    _feed(bias, weights, bases, walks[:count - 1])
    total = bias.total()
    np.testing.assert_array_equal(total, total.T)
    # positive semi-definite: each term is S^T M S with M the Schur complement, M >= 0
    eigenvalues = np.linalg.eigvalsh(total)
    assert eigenvalues.min() > -1e-9 * eigenvalues.max()
    total[:] = 0.0
    assert np.abs(bias.total()).max() > 0.0
