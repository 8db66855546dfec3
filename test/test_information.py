"""The errors-in-variables bias smoother against a dense reference.

The reference builds the joint information of every block's momenta H_b,a directly: each
block's weight n W on its H (the sources coupled through W), the random-walk prior Q^-1
between consecutive H of a source (the same H where it did not walk, no link where its
chain broke), inverts it for the smoothed covariances P_bb and sums
E[dY^T (nW - nW P nW) dY] with M folded over the sources. `smooth_biases` (a two-filter
smoother) must give every block's term, and what eliminating H takes must be real.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from space_id_estimator.information import N_THETA, Layout, h_start, smooth_biases


def _spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T / n + 0.2 * np.eye(n))


def _blocks(seed: int, count: int, sources: int, pattern: str) -> list:
    rng = np.random.default_rng(seed)
    blocks = []
    for b in range(count):
        noise = rng.standard_normal((6 * N_THETA, 3 * N_THETA))
        walk = np.stack([_spd(rng, 6, 0.3) for _ in range(sources)])
        broken = np.zeros(sources, bool)
        if pattern == 'constant':
            walk[:] = 0.0
        elif pattern == 'mixed':
            walk[b % sources] = 0.0  # one source holds its H, the other walks
            broken[:] = b == count // 2  # every chain breaks once
        blocks.append(SimpleNamespace(
            n=int(rng.integers(1, 40)), weight=_spd(rng, 6 * sources, 10.0 ** rng.uniform(-1, 1)),
            walk=walk, broken=broken, noise=noise @ noise.T / 100.0, bias=None))
    return blocks


def _reference(blocks, sources: int) -> tuple[list, list]:
    """(per-block bias, per-block plain sum E[dY^T n W dY]) from the dense H-only model."""
    index, count = [], 0
    for b, block in enumerate(blocks):
        row = []
        for a in range(sources):
            same = b > 0 and not block.broken[a] and not block.walk[a].any()
            if same:
                row.append(index[-1][a])
            else:
                row.append(count)
                count += 1
        index.append(row)
    info = np.zeros((6 * count, 6 * count))

    def sl(v):
        return slice(6 * v, 6 * v + 6)

    for b, block in enumerate(blocks):
        for a in range(sources):
            for c in range(sources):
                info[sl(index[b][a]), sl(index[b][c])] += \
                    block.n * block.weight[6 * a:6 * a + 6, 6 * c:6 * c + 6]
            if b and not block.broken[a] and block.walk[a].any():
                qi = np.linalg.inv(block.walk[a])
                old, new = index[b - 1][a], index[b][a]
                info[sl(old), sl(old)] += qi
                info[sl(new), sl(new)] += qi
                info[sl(old), sl(new)] -= qi
                info[sl(new), sl(old)] -= qi
    cov = np.linalg.inv(info)
    biases, plain = [], []
    for b, block in enumerate(blocks):
        idx = np.concatenate([np.arange(6 * v, 6 * v + 6) for v in index[b]])
        w = block.n * block.weight
        m = w - w @ cov[np.ix_(idx, idx)] @ w
        noise = block.noise.reshape(6, N_THETA, 6, N_THETA)
        for mm, out in ((m, biases), (w, plain)):
            folded = mm.reshape(sources, 6, sources, 6).sum(axis=(0, 2))
            out.append(np.einsum('ij,ipjq->pq', folded, noise))
    return biases, plain


@pytest.mark.parametrize('sources', [1, 2])
@pytest.mark.parametrize('pattern', ['walks', 'constant', 'mixed'])
def test_smoothed_biases_match_the_dense_reference(sources, pattern):
    blocks = _blocks(seed=11 + sources, count=7, sources=sources, pattern=pattern)
    layout = Layout(sources)
    smooth_biases(blocks, h_start(layout), layout)
    expected, plain = _reference(blocks, sources)
    scale = max(np.abs(e).max() for e in expected)
    for block, reference in zip(blocks, expected, strict=True):
        np.testing.assert_allclose(block.bias, reference, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(block.bias, block.bias.T)
    # the elimination of H took a real share: the plain sum dY^T n W dY is larger
    total, untouched = sum(expected), sum(plain)
    assert np.trace(untouched - total) > 0.05 * np.trace(untouched)


def test_a_break_decouples_the_two_sides():
    layout = Layout(1)
    blocks = _blocks(seed=5, count=6, sources=1, pattern='walks')
    blocks[3].broken[:] = True
    smooth_biases(blocks, h_start(layout), layout)
    joined = [b.bias.copy() for b in blocks]
    before, after = blocks[:3], blocks[3:]
    smooth_biases(before, h_start(layout), layout)
    smooth_biases(after, h_start(layout), layout)
    for block, bias in zip(before + after, joined, strict=True):
        np.testing.assert_allclose(block.bias, bias, rtol=1e-9, atol=1e-12)
