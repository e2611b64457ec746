"""The statistics of the study: intervals over cases and paired tests between methods (pure).

- :func:`bootstrap_ci`: 95 % percentile bootstrap interval of a statistic over cases
  (:func:`scipy.stats.bootstrap`, seeded, vectorised); :func:`mean_ci` for a mean.
- :func:`proportion_ci`: exact Clopper-Pearson interval of a rate (a bootstrap of a rate
  of 0 or 100 % collapses to a point; the exact interval does not).
- :func:`mcnemar_exact`: paired solve rates, the exact binomial test on the discordant pairs.
- :func:`wilcoxon_paired`: paired values (iterations, costs) on the cases both methods solved.
- :func:`variance_components`: one-way random-effects split of a metric measured with
  several PSO seeds per case into within-case (optimiser) and between-case variance.

Every function takes plain arrays and returns plain numbers; a sample too small for the
statistic gives ``nan`` (no exception), so a report can always be written.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

LEVEL = 0.95
"""Confidence level of every interval."""
RESAMPLES = 2000
"""Bootstrap resamples per interval."""
SEED = 20261222
"""Seed of every bootstrap (the same data give the same interval)."""


@dataclass(frozen=True)
class Interval:
    """An estimate with its 95 % interval and the number of cases behind it."""

    value: float
    low: float
    high: float
    n: int


NAN_INTERVAL = Interval(math.nan, math.nan, math.nan, 0)


def bootstrap_ci(statistic: Callable[[NDArray[np.int64]], Array], n: int, *, resamples: int = RESAMPLES,
                 seed: int = SEED, level: float = LEVEL) -> tuple[float, float]:
    """Percentile bootstrap interval over ``n`` cases of ``statistic(indices)``.

    ``statistic`` gets case indices of shape ``(..., n)`` (resamples along the last axis) and
    returns one value per row; this lets a statistic of whole curves (Table 1) resample cases.
    ``nan`` for fewer than 2 cases.
    """
    if n < 2:
        return math.nan, math.nan
    from scipy.stats import bootstrap

    idx = np.arange(n)

    def stat(x: Array, axis: int = -1) -> Array:
        return np.asarray(statistic(np.moveaxis(x, axis, -1).astype(np.int64)), dtype=float)

    res = bootstrap((idx,), stat, n_resamples=resamples, confidence_level=level, method="percentile",
                    vectorized=True, rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return lo, hi


def mean_ci(values: ArrayLike, *, seed: int = SEED) -> Interval:
    """Mean of ``values`` (one per case) with its 95 % percentile bootstrap interval."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return NAN_INTERVAL
    if np.all(x == x[0]):
        return Interval(float(x[0]), float(x[0]), float(x[0]), int(x.size))
    lo, hi = bootstrap_ci(lambda i: x[i].mean(axis=-1), x.size, seed=seed)
    return Interval(float(x.mean()), lo, hi, int(x.size))


def proportion_ci(successes: int, n: int, *, level: float = LEVEL) -> Interval:
    """Rate ``successes / n`` (as a fraction) with its exact Clopper-Pearson interval."""
    if n <= 0:
        return NAN_INTERVAL
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="exact")
    return Interval(successes / n, float(ci.low), float(ci.high), int(n))


@dataclass(frozen=True)
class Paired:
    """A paired comparison of methods ``a`` and ``b`` on the same cases.

    McNemar: ``a_only``/``b_only`` cases solved by one method only, ``both``/``neither``.
    Wilcoxon: ``median_diff`` = median of ``a - b`` over the ``pairs`` both solved.
    ``p`` is two-sided; ``nan`` where no test is possible.
    """

    test: str
    pairs: int
    p: float
    a_only: int = 0
    b_only: int = 0
    both: int = 0
    neither: int = 0
    mean_a: float = math.nan
    mean_b: float = math.nan
    median_diff: float = math.nan


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> Paired:
    """Exact McNemar test of paired successes ``a[i]``, ``b[i]`` (one pair per case).

    ``p`` = two-sided binomial test of the ``a_only`` discordant pairs among all discordant
    ones at 1/2 (:func:`scipy.stats.binomtest`); 1 when no pair is discordant.
    """
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.shape != y.shape:
        raise ValueError(f"paired samples differ in length: {x.size} and {y.size}")
    a_only, b_only = int(np.sum(x & ~y)), int(np.sum(~x & y))
    both, neither = int(np.sum(x & y)), int(np.sum(~x & ~y))
    if a_only + b_only == 0:
        p = 1.0 if x.size else math.nan
    else:
        from scipy.stats import binomtest

        p = float(binomtest(a_only, a_only + b_only, 0.5).pvalue)
    return Paired("mcnemar", int(x.size), p, a_only, b_only, both, neither,
                  float(x.mean()) if x.size else math.nan, float(y.mean()) if y.size else math.nan)


def wilcoxon_paired(a: ArrayLike, b: ArrayLike) -> Paired:
    """Wilcoxon signed-rank test of paired values ``a[i]``, ``b[i]`` (:func:`scipy.stats.wilcoxon`,
    zero differences dropped, exact distribution for small samples without ties).

    ``p`` = 1 when every difference is zero, ``nan`` with no pair.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"paired samples differ in length: {x.size} and {y.size}")
    if x.size == 0:
        return Paired("wilcoxon", 0, math.nan)
    d = x - y
    if np.all(d == 0):
        p = 1.0
    else:
        from scipy.stats import wilcoxon

        p = float(wilcoxon(x, y).pvalue)
    return Paired("wilcoxon", int(x.size), p, mean_a=float(x.mean()), mean_b=float(y.mean()),
                  median_diff=float(np.median(d)))


@dataclass(frozen=True)
class Components:
    """Variance of a metric split into between-case and within-case (PSO seed) parts.

    ``cases`` with ``seeds`` runs each; ``between``/``within`` are variances; ``icc`` =
    between / (between + within), the share of the variance due to the case.
    """

    cases: int
    seeds: int
    mean: float
    between: float
    within: float
    icc: float


def variance_components(values: ArrayLike) -> Components:
    """One-way random-effects ANOVA of ``values`` (cases, seeds), balanced.

    ``within`` = mean over cases of the sample variance across seeds (MSW); ``between`` =
    ``max(0, (MSB - MSW) / seeds)`` with ``MSB = seeds * var(case means)``.
    Needs >= 2 cases and >= 2 seeds (else ``nan`` parts).
    """
    y = np.asarray(values, dtype=float)
    if y.ndim != 2:
        raise ValueError(f"values must be (cases, seeds), got shape {y.shape}")
    c, k = y.shape
    mean = float(y.mean()) if y.size else math.nan
    if c < 2 or k < 2:
        return Components(c, k, mean, math.nan, math.nan, math.nan)
    msw = float(y.var(axis=1, ddof=1).mean())
    msb = k * float(y.mean(axis=1).var(ddof=1))
    between = max(0.0, (msb - msw) / k)
    total = between + msw
    return Components(c, k, mean, between, msw, between / total if total > 0 else math.nan)
