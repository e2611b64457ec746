"""The cost of Eq. 16: the vectorised route batch, the conservative peak tables, the penalties."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core import tau
from gcs_tau.planning.cost import CostWeights, RouteBatch, collision_penalty, limit_penalty, peak_table, total_cost
from gcs_tau.planning.planner import TIME_QUANTUM, build_trajectory


def test_batch_positions_and_lengths_equal_the_trajectory_module():
    """The planner's vectorised evaluation is the same motion as gcs_tau.core.trajectory."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 20, (2, 3, 4, 3))
    times = np.sort(rng.uniform(0, 30, (2, 3, 4)), axis=-1)
    times[..., -1] = 30.0
    times[..., :-1] = np.round(times[..., :-1] / TIME_QUANTUM) * TIME_QUANTUM  # as build_trajectory stores them
    k = rng.uniform(0.05, 1.0, (2, 3, 3, 3))
    batch = RouteBatch("tau-h", pts, times[..., :-1], np.diff(times, axis=-1), k)
    t = np.linspace(0, 30, 301)
    got = batch.positions(t)
    for p in range(2):
        for n in range(3):
            tr = build_trajectory("tau-h", pts[p, n], times[p, n], k[p, n])
            assert np.allclose(got[p, n], tr.state(t)[0], rtol=0, atol=1e-9)
            assert batch.lengths()[p, n] == pytest.approx(tr.length(), rel=1e-7)


@pytest.mark.parametrize("law,hi", [("tau-h", 1.0), ("tau-g", 0.495), ("tau-j", 0.495)])
def test_peak_tables_never_underestimate(law, hi):
    table = peak_table(law, 0.05, hi)
    k = np.random.default_rng(0).uniform(0.05, hi, 40)
    pv, pa = tau.peak_factors(law, k)
    tv, ta = table(k)
    assert np.all(tv >= pv) and np.all(ta >= pa)
    assert np.all(tv <= pv * 1.01) and np.all(ta <= pa * 1.01)


def test_limit_penalty_counts_each_segment_axis_over_the_limit():
    # one particle, two vehicles, two segments, three axes; limit 2
    peak = np.zeros((1, 2, 2, 3))
    peak[0, 0, 0, 0] = 3.0  # 50 % over: 1.5
    peak[0, 0, 1, 2] = 2.0  # at the limit: free
    peak[0, 1, 1, 1] = 2.2  # 10 % over: 1.1
    assert limit_penalty(peak, 2.0) == pytest.approx(np.array([[1.5, 1.1]]))


def test_collision_penalty_is_one_plus_the_depth_inside():
    distance = np.array([[0.5, 1.0, 2.0, 0.0]])  # threshold 1: half inside, touching, clear, centre
    penalty, flags = collision_penalty(distance, 1.0)
    assert flags.tolist() == [[True, False, False, True]]
    assert penalty == pytest.approx([1.5 + 2.0])


def test_total_cost_weights_the_penalties_by_l0():
    w = CostWeights(collision=10.0, velocity=20.0, acceleration=30.0, arrival=1.0)
    one = np.ones(1)
    assert total_cost(5.0 * one, one, 0 * one, 0 * one, 0 * one, 2.0, w) == pytest.approx([5.0 + 2.0 * 10.0])
    got = total_cost(5.0 * one, 0 * one, 0.5 * one, 0.25 * one, 0.1 * one, 2.0, w)
    assert got == pytest.approx([5.0 + 2.0 * (20.0 * 0.5 + 30.0 * 0.25 + 0.1)])


def test_positions_add_every_overlapping_segment_and_whole_finished_ones():
    """Windows may overlap (legs flown at once): each sample adds ``delta_j (1 - g(s_j))`` of
    every segment, the whole delta of a finished one and nothing of one not yet started."""
    rng = np.random.default_rng(9)
    P, N, M = 3, 4, 3
    pts = rng.uniform(-10, 10, (P, N, M + 1, 3))
    t0 = np.sort(rng.uniform(0, 12, (P, N, M)), axis=-1)  # later legs start before earlier ones end
    dur = rng.uniform(3, 10, (P, N, M))
    k = rng.uniform(0.05, 1.0, (P, N, M, 3))
    batch = RouteBatch("tau-h", pts, t0, dur, k)
    t = np.linspace(-1, 25, 261)
    assert np.any(t0[..., 1:] < (t0 + dur)[..., :-1])  # the case really overlaps
    delta = pts[:, :, 1:] - pts[:, :, :-1]
    s = np.clip((t - t0[..., None]) / dur[..., None], 0.0, 1.0)  # (P, N, M, S)
    g, _, _ = tau.coupled_gap("tau-h", s[..., None], k[..., None, :])  # (P, N, M, S, 3)
    expected = pts[:, :, :1] + np.sum(delta[:, :, :, None, :] * (1.0 - g), axis=2)
    assert np.allclose(batch.positions(t), expected, rtol=0, atol=1e-12)


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x).view(np.int64)


@pytest.mark.parametrize("law", ["tau-h", "tau-g"])
def test_stop_routes_take_the_fast_path_with_the_same_bits_as_segment_by_segment(law):
    """Routes whose segments follow each other (delays, padding, one segment or several) give
    bit-for-bit the positions of the general segment-by-segment evaluation: plans stay the same."""
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 30.0, 131)
    for M, pad in ((1, 0), (2, 0), (2, 2), (5, 0)):
        P, N = 4, 6
        pts = rng.uniform(-10, 10, (P, N, M + 1, 3))
        pts[0, 0, 1] = pts[0, 0, 0]  # a zero-length leg
        start = rng.uniform(0.0, 8.0, (P, N, 1))  # delayed starts: samples before every window
        times = np.concatenate([start, start + np.cumsum(rng.uniform(0.5, 4.0, (P, N, M)), axis=-1)], axis=-1)
        times[..., -1] = 30.0 if pad == 0 else times[..., -1]
        k = rng.uniform(0.05, 0.49, (P, N, M, 3))
        if pad:
            pts = np.concatenate([pts, np.repeat(pts[:, :, -1:], pad, axis=2)], axis=2)
            times = np.concatenate([times, times[..., -1:] + np.arange(1, pad + 1)], axis=2)
            k = np.concatenate([k, np.ones((P, N, pad, 3))], axis=2)
        batch = RouteBatch(law, pts, times[..., :-1], np.diff(times, axis=-1), k)
        s = (t[None, None, None, :] - batch.t0[..., None]) / batch.duration[..., None]
        general = batch._overlapping_block(slice(None), t, s, s >= 1.0, s > 0.0)
        fast = batch.positions(t, shared_timing=False)
        assert np.array_equal(_bits(fast), _bits(general))
