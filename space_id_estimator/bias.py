"""Errors-in-variables bias of the theta information once the walking momentum is eliminated.

Noise delta_b in a block's averaged regressor adds E[delta_b^T M_bb delta_b] to the
information about theta, where M = W - W P W comes from eliminating the momentum H: P_bb
is the smoothed covariance of H_b in the H-only model (a random walk observed through the
rows with weights W_b), which depends on the weights and the walk, not on the data. It is
computed by a two-filter smoother over a bounded ring of recent blocks; older blocks are
final. Subtracting the plain sum of sigma^2 B^T W B instead over-corrects by the part the
elimination of H has already removed (measured: +3 % mass bias under `harsh` noise).
"""

from collections import deque

import numpy as np

_EYE = np.eye(6)


class _Entry:
    __slots__ = ('info', 'weight', 'walk', 'basis')

    def __init__(self, info: np.ndarray, weight: np.ndarray, basis: np.ndarray) -> None:
        self.info = info  # filtered information about H_b, this block included
        self.weight = weight  # (6, 6) W_b
        self.walk: np.ndarray | None = None  # covariance of H_b+1 - H_b; None: 0; inf: gap
        self.basis = basis  # (k, 6, 10): regressor noise per unit of each noise component


class WalkBias:
    """Accumulates sum_b sum_i S_bi^T M_bb S_bi with a fixed-lag smoother (constant memory)."""

    def __init__(self, lag: int = 40) -> None:
        self.lag = lag
        self.reset()

    def reset(self) -> None:
        self.final = np.zeros((10, 10))
        self._ring: deque[_Entry] = deque()
        self._predicted = np.zeros((6, 6))  # information about the next H before its rows
        self._total: np.ndarray | None = None

    def __getstate__(self) -> dict:
        """The state without the derived cache of `total()`."""
        state = dict(self.__dict__)
        state['_total'] = None
        return state

    def add(self, weight: np.ndarray, basis: np.ndarray) -> None:
        """A block's row weight and its noise basis (already scaled by sigma / sqrt(n))."""
        self._total = None
        self._ring.append(_Entry(self._predicted + weight, weight, basis))
        self._predicted = self._ring[-1].info
        if len(self._ring) > self.lag:
            bias = self._contributions(oldest_only=True)
            self.final += bias
            self._ring.popleft()

    def walk(self, covariance: np.ndarray) -> None:
        """H takes a random-walk step with this covariance before the next block."""
        if not self._ring:
            return
        self._total = None
        last = self._ring[-1]
        last.walk = covariance
        self._predicted = last.info @ np.linalg.inv(_EYE + covariance @ last.info)

    def forget(self) -> None:
        """A gap: nothing links the next H to the last one."""
        self._total = None
        if self._ring:
            self._ring[-1].walk = np.full((6, 6), np.inf)
        self._predicted = np.zeros((6, 6))

    def total(self) -> np.ndarray:
        """The bias so far: final blocks plus the ring smoothed with the future seen yet."""
        if self._total is None:
            self._total = self.final + self._contributions(oldest_only=False)
        return self._total.copy()

    def _contributions(self, oldest_only: bool) -> np.ndarray:
        out = np.zeros((10, 10))
        ring = self._ring
        back = np.zeros((6, 6))  # information about H_j from the blocks after j
        for j in range(len(ring) - 1, -1, -1):
            entry = ring[j]
            if j < len(ring) - 1:
                ahead = back + ring[j + 1].weight
                walk = entry.walk
                if walk is None:  # H did not walk (no wrench noise)
                    back = ahead
                elif not np.all(np.isfinite(walk)):  # a gap
                    back = np.zeros((6, 6))
                else:
                    back = ahead @ np.linalg.inv(_EYE + walk @ ahead)
            if oldest_only and j > 0:
                continue
            w = entry.weight
            smoothed = np.linalg.inv(entry.info + back)
            m = w - w @ smoothed @ w
            basis = entry.basis
            out += basis.reshape(-1, 10).T @ np.matmul(m, basis).reshape(-1, 10)
        return 0.5 * (out + out.T)
