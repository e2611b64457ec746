"""The study's statistics against values known by hand or by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs_tau.study import stats


def test_mcnemar_on_a_hand_made_table() -> None:
    # 1 case solved by a only, 9 by b only, 5 by both, 3 by neither:
    # p = 2 P(X <= 1 | n = 10, 1/2) = 2 * 11 / 1024
    a = [True] * 1 + [False] * 9 + [True] * 5 + [False] * 3
    b = [False] * 1 + [True] * 9 + [True] * 5 + [False] * 3
    r = stats.mcnemar_exact(a, b)
    assert (r.a_only, r.b_only, r.both, r.neither, r.pairs) == (1, 9, 5, 3, 18)
    assert r.p == pytest.approx(22 / 1024, rel=1e-12)
    assert r.mean_a == pytest.approx(6 / 18) and r.mean_b == pytest.approx(14 / 18)


def test_mcnemar_without_discordant_pairs_is_one() -> None:
    assert stats.mcnemar_exact([True, False], [True, False]).p == 1.0
    assert math.isnan(stats.mcnemar_exact([], []).p)
    with pytest.raises(ValueError, match="differ in length"):
        stats.mcnemar_exact([True], [True, False])


def test_wilcoxon_matches_the_exact_distribution() -> None:
    # 6 positive differences of distinct sizes: exact two-sided p = 2 / 2**6
    a = np.array([11.0, 12.0, 13.0, 14.0, 15.0, 16.0])
    b = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 10.0])
    r = stats.wilcoxon_paired(a, b)
    assert r.p == pytest.approx(2 / 64)
    assert r.median_diff == pytest.approx(3.5) and r.pairs == 6
    assert stats.wilcoxon_paired(a, a).p == 1.0
    assert math.isnan(stats.wilcoxon_paired([], []).p)


def test_bootstrap_interval_covers_a_known_mean_and_is_seeded() -> None:
    rng = np.random.default_rng(7)
    covered = 0
    for _ in range(40):
        x = rng.normal(3.0, 1.0, size=60)
        ci = stats.mean_ci(x)
        assert ci.low < ci.value < ci.high and ci.n == 60
        covered += ci.low <= 3.0 <= ci.high
    assert covered >= 34  # 95 % nominal: 38 expected of 40; >= 34 holds with probability > 0.99
    x = rng.normal(size=30)
    assert stats.mean_ci(x) == stats.mean_ci(x)  # same data, same interval


def test_bootstrap_resamples_whole_cases() -> None:
    curves = np.array([[1.0, 0.5, 0.0], [1.0, 0.05, 0.0], [1.0, 0.2, 0.0], [1.0, 0.01, 0.0]])

    def first_below(idx: np.ndarray) -> np.ndarray:
        mean = curves[idx].mean(axis=-2)
        return np.argmax(mean <= 0.1, axis=-1).astype(float)

    lo, hi = stats.bootstrap_ci(first_below, len(curves))
    assert 1.0 <= lo <= hi <= 2.0  # every resample reaches 0.1 at iteration 1 or 2
    assert math.isnan(stats.bootstrap_ci(first_below, 1)[0])


def test_proportion_interval_is_exact_and_not_degenerate_at_100_percent() -> None:
    ci = stats.proportion_ci(100, 100)
    assert ci.value == 1.0 and ci.high == 1.0
    assert ci.low == pytest.approx(0.025 ** (1 / 100), rel=1e-9)  # Clopper-Pearson: (alpha/2)^(1/n)
    mid = stats.proportion_ci(50, 100)
    assert mid.low < 0.5 < mid.high
    assert math.isnan(stats.proportion_ci(0, 0).value)


def test_variance_components_recover_a_known_split() -> None:
    rng = np.random.default_rng(3)
    case = rng.normal(0.0, 2.0, size=(400, 1))  # between-case variance 4
    y = 10.0 + case + rng.normal(0.0, 1.0, size=(400, 5))  # within-case variance 1
    c = stats.variance_components(y)
    assert (c.cases, c.seeds) == (400, 5)
    assert c.within == pytest.approx(1.0, rel=0.1)
    assert c.between == pytest.approx(4.0, rel=0.2)
    assert c.icc == pytest.approx(0.8, abs=0.05)
    assert math.isnan(stats.variance_components(y[:, :1]).within)
    with pytest.raises(ValueError, match="cases, seeds"):
        stats.variance_components(np.zeros(3))
