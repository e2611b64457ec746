"""Overlapping legs while planning: the batch's positions, summed peaks and pass distances
against the exact trajectories the planner builds from the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.planning import passing
from gcs_tau.planning.passing import PassBatch, pass_batch, sampled_peak
from gcs_tau.planning.planner import build_trajectory


def random_routes(law: str, n: int, seed: int):
    """``n`` one-particle routes of 2-3 legs with random k and overlaps within the layout's caps."""
    rng = np.random.default_rng(seed)
    k_hi = 1.0 if law == "tau-h" else 0.495
    out = []
    for _ in range(n):
        m = int(rng.integers(2, 4))
        pts = rng.uniform(0, 30, size=(1, 1, m + 1, 3))
        D = rng.uniform(2, 10, size=m)
        times = np.concatenate([[0.0], np.cumsum(D)])[None, None]
        k = rng.uniform(0.05, k_hi, size=(1, 1, m, 3))
        ov = np.zeros((1, 1, m + 1))
        for j in range(1, m):
            cap = min(D[j - 1] * (0.5 if j - 1 > 0 else 1.0), D[j] * (0.5 if j < m - 1 else 1.0))
            ov[0, 0, j] = rng.uniform(0, 1) * cap
        out.append((pts, times, k, ov))
    return out


@pytest.mark.parametrize("law", ["tau-h", "tau-g", "tau-j"])
def test_batch_positions_are_the_built_trajectory(law):
    """The planner's batch and the plan's trajectory are the same motion (t0 = tau - w, end = tau' + w')."""
    for pts, times, k, ov in random_routes(law, 20, 1):
        batch = pass_batch(law, pts, times, k, ov)
        tr = build_trajectory(law, pts[0, 0], times[0, 0], k[0, 0], ov[0, 0], "pass")
        t = np.linspace(-0.5, times[0, 0, -1] + 0.5, 501)
        # the trajectory's leg times are rounded to 2^-20 s: positions agree to ~v * 1e-6 m
        np.testing.assert_allclose(batch.positions(t)[0, 0], tr.state(t)[0], atol=1e-4)


@pytest.mark.parametrize("law", ["tau-h", "tau-g", "tau-j"])
def test_summed_peaks_with_their_safety_are_never_below_the_exact_peaks(law):
    """What the planner calls within the limits, the verifier does too (PASS_PEAK_SAFETY covers the sampling)."""
    for pts, times, k, ov in random_routes(law, 150, 2):
        sv, sa = pass_batch(law, pts, times, k, ov).summed_peaks()
        tr = build_trajectory(law, pts[0, 0], times[0, 0], k[0, 0], ov[0, 0], "pass")
        assert np.all(sv[0, 0].max(axis=0) >= tr.peak_velocity() * (1.0 - 1e-9))
        assert np.all(sa[0, 0].max(axis=0) >= tr.peak_acceleration() * (1.0 - 1e-9))
        # and not far above them: the estimate is not a loose bound
        assert np.all(sv[0, 0].max(axis=0) <= tr.peak_velocity() * (1.0 + 2.0 * passing.PASS_PEAK_SAFETY) + 1e-12)


def test_sampled_peak_refines_between_samples():
    x = np.linspace(0.0, 1.0, 9)
    f = 1.0 - (x - 0.53) ** 2  # the peak is between samples
    assert sampled_peak(f[:, None], x)[0] == pytest.approx(1.0, abs=1e-12)
    masked = np.where(x > 0.6, 0.0, f)  # a masked neighbour: no parabola through it
    assert sampled_peak(masked[:, None], x)[0] == pytest.approx(f[4])


def test_pass_distance_is_a_witness_of_the_closest_approach():
    for pts, times, k, ov in random_routes("tau-h", 30, 3):
        batch = pass_batch("tau-h", pts, times, k, ov)
        d = batch.pass_distances()[0, 0]
        tr = build_trajectory("tau-h", pts[0, 0], times[0, 0], k[0, 0], ov[0, 0], "pass")
        exact = np.array([p.distance for p in tr.passes()])
        assert np.all(d >= exact - 1e-6)  # never closer than the true closest approach
        assert np.all(d <= 1.01 * exact + 1e-3)  # and close to it


def test_miss_penalty_counts_only_points_passed_too_far():
    (pts, times, k, ov), = random_routes("tau-h", 1, 4)
    batch = pass_batch("tau-h", pts, times, k, ov)
    d = batch.pass_distances()[0, 0]
    tol = float(d.max()) / 2.0
    assert tol > 0.0
    assert batch.miss_penalty(float(d.max()) * 2.0)[0, 0] == 0.0
    expected = sum(x / tol for x in d if x > tol * (1.0 - passing.TOLERANCE_MARGIN))
    assert batch.miss_penalty(tol)[0, 0] == pytest.approx(expected) and expected >= 2.0
    stop = pass_batch("tau-h", pts, times, k, np.zeros_like(ov))
    assert not stop.pass_distances().any() and stop.miss_penalty(1e-9)[0, 0] == 0.0


def test_legs_without_overlap_keep_the_table_peaks():
    from gcs_tau.planning.cost import RouteBatch, peak_table

    (pts, times, k, ov), = random_routes("tau-h", 1, 5)
    table = peak_table("tau-h", 0.05, 1.0)
    none = pass_batch("tau-h", pts, times, k, np.zeros_like(ov))
    for x, y in zip(none.peaks(table), RouteBatch.peaks(none, table), strict=True):
        assert np.array_equal(x, y)
    assert isinstance(none, PassBatch)
