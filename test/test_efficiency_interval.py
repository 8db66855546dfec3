"""The efficiency's bootstrap interval over the seeds: how closely a calibration's
efficiency (RMS error over RMS bound) is known, which a comparison with a target needs.

Checked: it holds the point estimate; every run at the same ratio gives that ratio alone;
it is reproducible; it narrows as runs are added (about as one over the square root of
their number); fewer than two runs give none; and the calibration summary carries it."""

import numpy as np
import pytest

from space_id_experiments.identification import _group_statistics, efficiency_interval


def _runs(n: int, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    bounds = rng.uniform(0.5, 2.0, n)
    return np.abs(rng.normal(size=n)) * bounds * 1.3, bounds


def test_it_holds_the_point_estimate_and_is_reproducible():
    errors, bounds = _runs(10)
    point = np.sqrt(np.mean(errors**2) / np.mean(bounds**2))
    low, high = efficiency_interval(errors, bounds)
    assert low < point < high
    assert efficiency_interval(errors, bounds) == (low, high)


def test_runs_all_at_one_ratio_give_that_ratio():
    bounds = np.linspace(1.0, 3.0, 8)
    low, high = efficiency_interval(1.7 * bounds, bounds)
    assert low == pytest.approx(1.7, rel=1e-12) and high == pytest.approx(1.7, rel=1e-12)


def test_it_narrows_with_more_runs():
    widths = []
    for n in (10, 40, 160):
        low, high = efficiency_interval(*_runs(n))
        widths.append(high - low)
    assert widths[0] > 1.5 * widths[1] > 2.25 * widths[2]


def test_too_few_runs_give_none():
    assert efficiency_interval([0.1], [0.2]) is None
    assert efficiency_interval([0.1, 0.2], [0.2]) is None


def test_the_summary_carries_it():
    errors, bounds = _runs(6)
    runs = [{'errors': {'mass_rel': e, 'com_m': e, 'inertia_rel_fro': e},
             'bound': {'mass_rel': b, 'com_m': b, 'inertia_rel_fro': b}}
            for e, b in zip(errors, bounds, strict=True)]
    stats = _group_statistics(runs)['com_m']
    assert stats['efficiency_interval'] == efficiency_interval(errors, bounds)
    low, high = stats['efficiency_interval']
    assert low < stats['efficiency'] < high
