"""PAZ conflict detection: chord bound, broad phase = brute force; the continuous-time proof (planning.proof)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_tau.core.mission import Paz, paz_metric
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning import conflict, proof


def brute_chord(q):
    a, b = conflict.all_pairs(q.shape[1])
    rel = q[:, a] - q[:, b]
    d, _ = conflict.chord_min(rel[:, :, :-1], rel[:, :, 1:])
    return d.min(axis=2), d.argmin(axis=2)


def test_chord_min_matches_dense_sampling():
    rng = np.random.default_rng(0)
    r0, r1 = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    d, tau = conflict.chord_min(r0, r1)
    s = np.linspace(0, 1, 20001)[None, :, None]
    dense = np.linalg.norm(r0[:, None] + s * (r1 - r0)[:, None], axis=-1).min(axis=1)
    assert np.allclose(d, dense, atol=1e-7)
    assert np.all((tau >= 0) & (tau <= 1))
    # degenerate chord (no motion)
    d0, _ = conflict.chord_min(np.array([[3.0, 4.0, 0.0]]), np.array([[3.0, 4.0, 0.0]]))
    assert d0[0] == 5.0


@pytest.mark.parametrize("n", [2, 3, 7, 30])
def test_broad_phase_never_changes_the_answer(n):
    rng = np.random.default_rng(n)
    P, S = 5, 121
    q = np.cumsum(rng.normal(0, 0.25, (P, n, S, 3)), axis=2) + rng.uniform(0, 8, (P, n, 1, 3))
    reach = 1.3
    close = conflict.closest_approach(q, conflict.all_pairs(n), reach)
    dist, arg = brute_chord(q)
    near = dist < reach
    assert np.array_equal(close.distance[near], dist[near])
    assert np.array_equal(close.interval[near], arg[near])
    assert np.all(close.distance[~near] >= reach)
    # one moving vehicle against fixed ones gives the same numbers as the all-pairs version
    one = conflict.closest_to_fixed(q[:, 0], q[0, 1:], reach)
    qq = np.concatenate([q[:, :1], np.broadcast_to(q[:1, 1:], (P, n - 1, S, 3))], axis=1)
    d2, _ = brute_chord(qq)
    a, _ = conflict.all_pairs(n)
    d_first = d2[:, a == 0]
    m = d_first < reach
    assert np.array_equal(one.distance[m], d_first[m]) and np.all(one.distance[~m] >= reach)


def test_broad_phase_skips_far_pairs():
    # two vehicles 100 units apart the whole time: no window survives, distance reported as inf
    q = np.zeros((1, 2, 50, 3))
    q[0, 1, :, 0] = 100.0
    close = conflict.closest_approach(q, conflict.all_pairs(2), 2.0)
    assert np.isinf(close.distance[0, 0]) and close.interval[0, 0] == -1


def test_eq13_metric_is_the_ellipsoid():
    paz = Paz(diameter=4.0, height=2.0)
    assert paz_metric(np.array([1.9, 0.0, 0.0]), paz) < 1.0
    assert paz_metric(np.array([0.0, 0.0, 1.1]), paz) > 1.0
    assert paz_metric(np.array([1.2, 1.2, 0.5]), paz) == pytest.approx((1.44 + 1.44) / 4 + 0.25)
    assert conflict.conflict_matrix(np.array([True, False, True]), conflict.all_pairs(3), 3).tolist() == [
        [False, True, False],
        [True, False, True],
        [False, True, False],
    ]


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(*[st.floats(-5, 5)] * 3),
    st.tuples(*[st.floats(-5, 5)] * 3),
    st.floats(0.2, 1.0),
    st.floats(0.2, 1.0),
    st.floats(0.5, 4.0),
)
def test_interpolation_margin_bounds_the_true_distance(p0, p1, k1, k2, T):
    """True relative distance >= chord distance - A h^2/8 with A from the exact peak accelerations."""
    a = Trajectory((Segment("tau-h", 0.0, T, p0, (0.0, 0.0, 0.0), (k1, k2, 1.0)),))
    b = Trajectory((Segment("tau-h", 0.0, T, (0.0, 0.0, 0.0), p1, (k2, 1.0, k1)),))
    A = np.linalg.norm(a.peak_acceleration()) + np.linalg.norm(b.peak_acceleration())
    t = np.linspace(0, T, 9)
    r = a.state(t)[0] - b.state(t)[0]
    d, _ = conflict.chord_min(r[:-1], r[1:])
    h = t[1] - t[0]
    for i in range(8):
        tt = np.linspace(t[i], t[i + 1], 201)
        true = np.linalg.norm(a.state(tt)[0] - b.state(tt)[0], axis=1).min()
        assert true >= d[i] - conflict.interpolation_margin(A, h) - 1e-9


def crossing_pair(offset: float, delay: float = 0.1):
    """A along x and B along y through (10, 0, 0), both at the centre at t = 2.05 s (+offset in z)."""
    a = Trajectory((Segment("tau-h", delay, 4.0 - delay, (0, 0, 0), (20, 0, 0), (1, 1, 1)),))
    b = Trajectory((Segment("tau-h", delay, 4.0 - delay, (10, -10, offset), (10, 10, offset), (1, 1, 1)),))
    return [a, b]


def test_proof_catches_a_conflict_between_samples():
    trajs = crossing_pair(0.0)
    inv = np.full(3, 1.0 / 0.1)  # PAZ radius 0.1 m
    t = np.linspace(0.0, 4.0, 41)  # dt = 0.1 s: samples at 2.0 and 2.1, conflict at 2.05
    d = np.linalg.norm(trajs[0].state(t)[0] - trajs[1].state(t)[0], axis=1)
    assert d.min() > 0.5  # every sample is clear: sampling alone misses it
    res = proof.prove_clearance(trajs, inv, 4.0, dt=0.1)
    assert not res.ok
    (pc,) = res.problems
    assert (pc.i, pc.j, pc.status) == (0, 1, "conflict")
    assert pc.t == pytest.approx(2.05, abs=0.01) and pc.distance < 1.0


def test_proof_clears_a_near_miss_by_refining():
    trajs = crossing_pair(0.12)  # passes 0.12 m apart: just outside the 0.1 m PAZ
    res = proof.prove_clearance(trajs, np.full(3, 1.0 / 0.1), 4.0, dt=0.1)
    assert res.ok and res.intervals_refined > 0
    value, t, pair = proof.minimum_distance(trajs, 4.0, dt=0.1)
    assert value == pytest.approx(0.12, abs=1e-6) and t == pytest.approx(2.05, abs=1e-3) and pair == (0, 1)


def test_proof_handles_delayed_and_parked_vehicles():
    # A passes (10, 0, 0) late (t ~ 8 s); B's goal is 3 m off A's path: clear; 0.5 m off: B is
    # already nearly there when A passes, a conflict
    a = Trajectory((Segment("tau-h", 0.0, 10.0, (-8, 0, 0), (12, 0, 0), (1, 1, 1)),))
    b_late = Trajectory((Segment("tau-h", 0.0, 10.0, (10, 10, 0), (10, 3, 0), (1, 1, 1)),))
    b_on_path = Trajectory((Segment("tau-h", 0.0, 10.0, (10, 10, 0), (10, 0.5, 0), (1, 1, 1)),))
    inv = np.full(3, 1.0 / 1.5)
    assert proof.prove_clearance([a, b_late], inv, 10.0, dt=0.1).ok
    bad = proof.prove_clearance([a, b_on_path], inv, 10.0, dt=0.1)
    assert not bad.ok and bad.problems[0].status == "conflict"


def test_proof_of_a_long_mission_starts_coarse_and_still_finds_a_short_burst():
    """1e5 s at dt = 0.1 s would be 1e6 samples: the proof starts on MAX_SAMPLES (5 s apart)
    and refines where the motion is: A waits 50,000 s, then crosses parked B within 10 s."""
    T = 1.0e5
    a = Trajectory((Segment("tau-h", 50000.0, 10.0, (0, 0, 0), (20, 0, 0), (1, 1, 1)),
                    Segment("tau-h", 50010.0, T - 50010.0, (20, 0, 0), (20, 30, 0), (1, 1, 1))))  # fmt: skip
    parked = Trajectory((Segment("tau-h", 0.0, T, (10, 0.5, 0), (10, 0.5, 0), (1, 1, 1)),))
    aside = Trajectory((Segment("tau-h", 0.0, T, (10, 5.0, 0), (10, 5.0, 0), (1, 1, 1)),))
    inv = np.full(3, 1.0 / 1.5)
    bad = proof.prove_clearance([a, parked], inv, T, dt=0.1)
    assert not bad.ok and bad.problems[0].status == "conflict"
    assert 50000.0 < bad.problems[0].t < 50010.0
    assert proof.prove_clearance([a, aside], inv, T, dt=0.1).ok
    value, t, _ = proof.minimum_distance([a, aside], T, dt=0.1)
    assert value == pytest.approx(5.0, abs=1e-6) and 50000.0 < t < 50010.0


def test_moving_against_fixed_broad_phase_never_changes_the_answer():
    """``closest_to_fixed`` = brute-force chord minima for every pair within reach, also for
    boxes that overlap on two axes and are apart on the third (each axis must be tested)."""
    rng = np.random.default_rng(11)
    P, F, S = 6, 9, 97
    qm = np.cumsum(rng.normal(0, 0.3, (P, S, 3)), axis=1) + rng.uniform(0, 6, (P, 1, 3))
    qf = np.cumsum(rng.normal(0, 0.3, (F, S, 3)), axis=1) + rng.uniform(0, 6, (F, 1, 3))
    qf[::3, :, 2] += 40.0  # far away in z only
    qf[1::3, :, 0] += 40.0  # far away in x only
    origin = np.array([100.0, 0.0, 50.0])  # axes on different scales: no axis stands in for another
    qm += origin
    qf += origin
    reach = 1.5
    got = conflict.closest_to_fixed(qm, qf, reach, window=8)
    rel = qm[:, None] - qf[None]  # (P, F, S, 3)
    d, _ = conflict.chord_min(rel[:, :, :-1], rel[:, :, 1:])
    brute = d.min(axis=2)
    near = brute < reach
    assert near.any() and (~near).any()
    assert np.allclose(got.distance[near], brute[near], rtol=0, atol=1e-12)
    assert np.all(got.interval[near] == d.argmin(axis=2)[near])
    assert np.all(got.distance[~near] >= reach)  # skipped (inf) or found farther than reach


@pytest.mark.parametrize("S,window", [(130, 8), (129, 8), (5, 8), (40, 3), (17, 1)])
def test_window_boxes_are_the_exact_extremes_of_each_window(S, window):
    """Each box is the min and max of its samples (end sample included), the last window ending at
    the last sample, on a non-contiguous input too."""
    q = np.cumsum(np.random.default_rng(S).normal(size=(3, 4, S, 3)), axis=-2)[:, ::-1]
    lo, hi = conflict.window_boxes(q, window)
    starts = list(range(0, max(S - 1, 1), window))
    assert lo.shape == hi.shape == (3, 4, len(starts), 3)
    for w, a in enumerate(starts):
        block = q[..., a : min(a + window, S - 1) + 1, :]
        assert np.array_equal(lo[..., w, :], block.min(axis=-2)) and np.array_equal(hi[..., w, :], block.max(axis=-2))


def _crossing_fleet(n: int) -> list[Trajectory]:
    """``n`` vehicles crossing the middle of a 20 m square at nearly the same instant, each a
    little higher than the last (several pairs almost equally close)."""
    ang = np.pi * np.arange(n) / n
    return [Trajectory((Segment("tau-h", 0.0, 10.0, (10 - 10 * np.cos(a), 10 - 10 * np.sin(a), 5 + 0.7 * i),
                                (10 + 10 * np.cos(a), 10 + 10 * np.sin(a), 5 + 0.7 * i), (0.8, 0.7, 0.9)),))
            for i, a in enumerate(ang)]


def test_minimum_distance_finds_the_closest_pair_of_a_fleet():
    """The fleet's smallest distance and its pair, as dense sampling finds them (the pairs its
    chord bound puts beyond the best are not refined: the answer is the same)."""
    trajs = _crossing_fleet(6)
    value, t, pair = proof.minimum_distance(trajs, 10.0, dt=0.1)
    tt = np.linspace(0.0, 10.0, 20001)
    p = np.stack([tr.state(tt)[0] for tr in trajs])
    a, b = conflict.all_pairs(len(trajs))
    d = np.linalg.norm(p[a] - p[b], axis=-1)
    per_pair = np.sort(d.min(axis=1))
    assert per_pair[1] - per_pair[0] < 0.05  # several pairs nearly as close: some are refined, some skipped
    k, j = np.unravel_index(np.argmin(d), d.shape)
    fine = np.linspace(tt[j] - 1e-3, tt[j] + 1e-3, 2001)
    best = np.linalg.norm(trajs[a[k]].state(fine)[0] - trajs[b[k]].state(fine)[0], axis=1).min()
    assert value == pytest.approx(best, abs=1e-7) and pair == (int(a[k]), int(b[k])) and t == pytest.approx(tt[j], abs=1e-3)


def test_verification_sampled_once_gives_the_same_answers():
    """prove_clearance and minimum_distance on positions sampled once equal their own sampling."""
    trajs, inv = _crossing_fleet(5), np.full(3, 1.0 / 1.5)
    q = proof.sample_positions(trajs, 10.0, dt=0.1)
    assert proof.prove_clearance(trajs, inv, 10.0, dt=0.1, positions=q) == proof.prove_clearance(trajs, inv, 10.0, dt=0.1)
    assert proof.minimum_distance(trajs, 10.0, dt=0.1, positions=q) == proof.minimum_distance(trajs, 10.0, dt=0.1)
