"""4D trajectories (Eq. 11): states, holds, joints, exact length and peaks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from gcs_tau.core import tau
from gcs_tau.core.trajectory import Segment, Trajectory, stack_states

coord = st.floats(min_value=-30, max_value=30)
point = st.tuples(coord, coord, coord)


@st.composite
def segments(draw, law=None):
    law = law or draw(st.sampled_from(tau.LAWS))
    hi = 1.0 if law == "tau-h" else 0.49
    k = draw(st.tuples(*[st.floats(min_value=0.05, max_value=hi)] * 3))
    t0 = draw(st.floats(min_value=0, max_value=20))
    T = draw(st.floats(min_value=2, max_value=60))
    return Segment(law, t0, T, draw(point), draw(point), k)


@settings(max_examples=100, deadline=None)
@given(segments())
def test_segment_rests_at_both_ends_and_hits_its_points(seg):
    p, v, a = seg.state([seg.t0 - 5.0, seg.t0, seg.t1, seg.t1 + 5.0])
    np.testing.assert_allclose(p[0], seg.start, atol=1e-12)
    np.testing.assert_allclose(p[1], seg.start, atol=1e-12)
    np.testing.assert_array_equal(p[2], seg.goal)
    np.testing.assert_array_equal(p[3], seg.goal)
    assert not v.any()
    assert not a[[0, 2, 3]].any()
    if seg.law != "tau-g":
        assert not a[1].any()


@settings(max_examples=60, deadline=None)
@given(segments(), st.sampled_from(tau.LAWS))
def test_same_k_same_3d_path_for_every_law(seg, other):
    """Eq. 12: with the same coupling coefficients, tau-G, tau-J and tau-H trace one curve."""
    k = tuple(min(x, 0.49) for x in seg.k)
    a = Segment(seg.law, 0.0, 10.0, seg.start, seg.goal, k)
    b = Segment(other, 3.0, 25.0, seg.start, seg.goal, k)
    pa = a.state(np.linspace(0, 10, 301))[0]
    pb = b.state(np.linspace(3, 28, 4001))[0]
    # every point of a lies on b's curve: the closest sample of b is within the sampling step
    d = np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=-1), axis=1)
    step = np.max(np.linalg.norm(np.diff(pb, axis=0), axis=1))
    assert np.all(d <= step)
    # and the curve is Eq. 12: y = y0 (x/x0)^(kx/ky) in gap coordinates
    gap = np.asarray(seg.goal) - pb
    x0 = np.asarray(seg.goal) - np.asarray(seg.start)
    if abs(x0[0]) > 1e-3 and abs(x0[1]) > 1e-3:
        ratio = np.clip(gap[:, 0] / x0[0], 0, 1)
        live = ratio > 1e-6  # rounding of goal - p would be amplified by the power below that
        np.testing.assert_allclose(
            gap[live, 1], x0[1] * ratio[live] ** (k[0] / k[1]), atol=1e-6 * (1 + abs(x0[1]))
        )


@settings(max_examples=60, deadline=None)
@given(segments())
def test_velocity_and_acceleration_are_the_derivatives_of_position(seg):
    t = np.linspace(seg.t0 + 0.02 * seg.duration, seg.t1 - 0.02 * seg.duration, 41)
    h = 1e-5 * seg.duration
    _, v, a = seg.state(t)
    pp, vp, _ = seg.state(t + h)
    pm, vm, _ = seg.state(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v, atol=1e-5 * (np.abs(v).max() + 1e-9))
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-4 * (np.abs(a).max() + 1e-9))


@settings(max_examples=40, deadline=None)
@given(segments())
def test_length_is_exact(seg):
    ref, _ = quad(lambda t: float(np.linalg.norm(seg.state(t)[1][0])), seg.t0, seg.t1, epsabs=0, epsrel=1e-12, limit=1000)
    assert seg.length() == pytest.approx(ref, rel=1e-6, abs=1e-9)
    assert float(tau.path_length(seg.delta, seg.k)) == pytest.approx(ref, rel=1e-6, abs=1e-9)
    # and never shorter than the straight line
    assert seg.length() >= np.linalg.norm(seg.delta) * (1 - 1e-12)


@settings(max_examples=40, deadline=None)
@given(segments())
def test_peaks_are_exact_per_axis(seg):
    t = np.linspace(seg.t0, seg.t1, 400001)
    _, v, a = seg.state(t)
    pv, pa = seg.peak_velocity(), seg.peak_acceleration()
    assert np.all(np.abs(v).max(axis=0) <= pv * (1 + 1e-9) + 1e-12)
    assert np.all(pv <= np.abs(v).max(axis=0) * (1 + 1e-6) + 1e-12)
    assert np.all(np.abs(a).max(axis=0) <= pa * (1 + 1e-9) + 1e-12)
    assert np.all(pa <= np.abs(a).max(axis=0) * (1 + 1e-6) + 1e-12)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(tau.LAWS), st.lists(point, min_size=3, max_size=6), st.floats(min_value=0, max_value=10), st.data())
def test_multi_segment_trajectory_is_continuous_at_every_joint(law, pts, delay, data):
    m = len(pts) - 1
    durations = data.draw(st.lists(st.floats(min_value=2, max_value=20), min_size=m, max_size=m))
    times = delay + np.concatenate([[0.0], np.cumsum(durations)])
    hi = 1.0 if law == "tau-h" else 0.49
    k = data.draw(st.lists(st.tuples(*[st.floats(min_value=0.05, max_value=hi)] * 3), min_size=m, max_size=m))
    tr = Trajectory.from_points(law, pts, times, k)
    assert tr.t_start == pytest.approx(delay) and tr.t_end == pytest.approx(times[-1])
    np.testing.assert_array_equal(tr.waypoints, np.asarray(pts, dtype=float))
    eps = 1e-7
    for tj, pj in zip(times[1:-1], pts[1:-1], strict=True):
        p, v, _ = tr.state([tj - eps, tj, tj + eps])
        np.testing.assert_allclose(p, np.tile(pj, (3, 1)), atol=1e-5)
        np.testing.assert_allclose(v, 0.0, atol=1e-4)
    # holds before the start (delayed start) and after the goal
    p, v, a = tr.state([delay - 1.0, times[-1] + 1.0])
    np.testing.assert_allclose(p[0], pts[0])
    np.testing.assert_allclose(p[1], pts[-1])
    assert not v.any() and not a.any()


def test_straight_profile_for_oaat_is_the_straight_segment():
    seg = Segment.straight("tau-h", 0.0, 20.0, (0, 0, 5), (10, -20, 15), 0.6)
    p, _, _ = seg.state(np.linspace(0, 20, 101))
    d = np.array([10, -20, 10.0])
    rel = p - np.array([0, 0, 5.0])
    cross = np.cross(rel, d)
    np.testing.assert_allclose(cross, 0.0, atol=1e-9)
    assert seg.length() == pytest.approx(np.linalg.norm(d), rel=1e-12)


def test_invalid_segments_are_rejected_with_a_reason():
    with pytest.raises(ValueError, match=r"tau-g.*0\.7"):
        Segment("tau-g", 0, 10, (0, 0, 0), (1, 1, 1), (0.3, 0.7, 0.3))
    with pytest.raises(ValueError, match="duration"):
        Segment("tau-h", 0, 0, (0, 0, 0), (1, 1, 1), (0.3, 0.3, 0.3))
    a = Segment("tau-h", 0, 10, (0, 0, 0), (1, 1, 1), (0.3, 0.3, 0.3))
    b = Segment("tau-h", 11, 10, (1, 1, 1), (2, 2, 2), (0.3, 0.3, 0.3))
    with pytest.raises(ValueError, match="starts at t=11"):
        Trajectory((a, b))
    c = Segment("tau-h", 10, 10, (1, 1, 2), (2, 2, 2), (0.3, 0.3, 0.3))
    with pytest.raises(ValueError, match="segment 1 starts at"):
        Trajectory((a, c))


def test_stack_states_shapes():
    tr = Trajectory((Segment("tau-h", 0, 10, (0, 0, 0), (1, 2, 3), (0.5, 0.6, 0.7)),))
    p, v, a = stack_states([tr, tr], np.linspace(0, 10, 11))
    assert p.shape == v.shape == a.shape == (2, 11, 3)


# --------------------------------------------------------------------------- pass mode: overlapping legs


def _pass_pair(w: float, law: str = "tau-h", k1=(0.9, 0.7, 1.0), k2=(0.8, 1.0, 0.6)) -> Trajectory:
    """(0,0,0) -> (10,5,3) -> (20,15,0): nominal joint at t = 6 s, arrival at 11 s; the legs
    overlap by 2 w around the joint."""
    a = Segment(law, 0.0, 6.0 + w, (0, 0, 0), (10, 5, 3), k1)
    b = Segment(law, 6.0 - w, 5.0 + w, (10, 5, 3), (20, 15, 0), k2)
    return Trajectory((a, b), "pass")


def _summed(tr: Trajectory, t: np.ndarray):
    """The construction written out independently: start + sum of every leg's displacement so far."""
    p = np.broadcast_to(tr.start, (t.size, 3)).copy()
    v = np.zeros((t.size, 3))
    a = np.zeros((t.size, 3))
    for s in tr.segments:
        ps, vs, as_ = s.state(t)
        p += ps - np.asarray(s.start)
        v += vs
        a += as_
    return p, v, a


def test_pass_without_overlap_is_the_stop_chain_bit_for_bit():
    stop = Trajectory(_pass_pair(0.0).segments)
    t = np.linspace(-1.0, 12.0, 3001)
    for x, y in zip(stop.state(t), _pass_pair(0.0).state(t), strict=True):
        assert np.array_equal(x, y)
    assert not _pass_pair(0.0).overlapping and _pass_pair(1.0).overlapping


@pytest.mark.parametrize("law", ["tau-h", "tau-g", "tau-j"])
def test_overlapping_legs_are_summed_and_consistent(law):
    k1, k2 = ((0.9, 0.7, 1.0), (0.8, 1.0, 0.6)) if law == "tau-h" else ((0.45, 0.3, 0.4), (0.35, 0.45, 0.25))
    tr = _pass_pair(2.0, law, k1, k2)
    t = np.linspace(-1.0, 12.0, 40001)
    p, v, a = tr.state(t)
    ps, vs, as_ = _summed(tr, t)
    np.testing.assert_allclose(p, ps, atol=1e-12)
    np.testing.assert_allclose(v, vs, atol=1e-12)
    np.testing.assert_allclose(a, as_, atol=1e-12)
    # velocity is the derivative of position (central differences, away from the leg ends, where
    # tau-G's acceleration jumps and tau-J's is steep)
    h = t[1] - t[0]
    ends = np.array([x for s in tr.segments for x in (s.t0, s.t1)])
    mid = np.min(np.abs(t[:, None] - ends[None, :]), axis=1) > 4 * h
    np.testing.assert_allclose(np.gradient(p, h, axis=0)[mid], v[mid], atol=1e-5)
    # the ends are exact: at rest at the start before, at the goal after
    p_end, v_end, _ = tr.state([tr.t_end, tr.t_end + 3.0])
    assert np.array_equal(p_end[1], tr.goal) and np.array_equal(p_end[0], tr.goal) and not v_end.any()


@pytest.mark.parametrize("law", ["tau-h", "tau-g", "tau-j"])
def test_pass_peaks_are_the_exact_peaks_of_the_sum(law):
    """Not the largest leg peak (too low where overlapping legs add up) and not the sum of the
    legs' peaks (too high): the maximum of the summed rates, to ~1e-9."""
    k1, k2 = ((0.9, 0.7, 1.0), (0.8, 1.0, 0.6)) if law == "tau-h" else ((0.45, 0.3, 0.4), (0.35, 0.45, 0.25))
    tr = _pass_pair(2.5, law, k1, k2)
    t = np.linspace(tr.t_start, tr.t_end, 600001)
    _, v, a = tr.state(t)
    dense_v, dense_a = np.abs(v).max(axis=0), np.abs(a).max(axis=0)
    assert np.all(tr.peak_velocity() >= dense_v - 1e-12)
    assert np.all(tr.peak_acceleration() >= dense_a - 1e-12)
    np.testing.assert_allclose(tr.peak_velocity(), dense_v, rtol=1e-6)  # the grid's own error
    np.testing.assert_allclose(tr.peak_acceleration(), dense_a, rtol=1e-5 if law != "tau-h" else 1e-6)
    own = np.max([s.peak_velocity() for s in tr.segments], axis=0)
    summed = np.sum([s.peak_velocity() for s in tr.segments], axis=0)
    assert np.any(tr.peak_velocity() > own * 1.01) and np.all(tr.peak_velocity() < summed)


def test_passes_are_the_closest_approach_within_the_overlap():
    tr = _pass_pair(2.0)
    (ps,) = tr.passes()
    t = np.linspace(-1.0, 12.0, 400001)
    d = np.linalg.norm(tr.state(t)[0] - tr.waypoints[1], axis=1)
    assert ps.joint == 1 and 0.1 < ps.distance < 3.0
    assert float(d.min()) - 1e-8 <= ps.distance <= float(d.min()) + 1e-12
    assert ps.t == pytest.approx(float(t[np.argmin(d)]), abs=1e-3)
    assert 4.0 <= ps.t <= 8.0  # inside the overlap
    np.testing.assert_array_equal(ps.point, tr.state([ps.t])[0][0])
    # wider overlap, farther pass; none, the joint itself at the time the legs meet
    assert _pass_pair(3.0).passes()[0].distance > ps.distance
    (stop,) = Trajectory(_pass_pair(0.0).segments).passes()
    assert stop.distance == 0.0 and stop.t == 6.0


def test_extent_bounds_the_summed_path():
    tr = _pass_pair(2.5)
    for lo, hi, box_lo, box_hi in tr.extent():
        p = tr.state(np.linspace(lo, hi, 2001))[0]
        assert np.all(p >= box_lo - 1e-12) and np.all(p <= box_hi + 1e-12)
    assert [e[:2] for e in tr.extent()] == [(0.0, 3.5), (3.5, 8.5), (8.5, 11.0)]


def test_pass_length_is_the_summed_path_length():
    tr = _pass_pair(2.0)
    p = tr.state(np.linspace(0.0, 11.0, 400001))[0]
    polyline = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    assert tr.length() == pytest.approx(polyline, rel=1e-9)
    assert tr.length() < Trajectory(tr.segments[:1]).length() + Trajectory(tr.segments[1:]).length()  # corner cut


def test_pass_structure_is_checked():
    a = Segment("tau-h", 0.0, 6.0, (0, 0, 0), (10, 0, 0), (1, 1, 1))
    b = Segment("tau-h", 4.0, 6.0, (10, 0, 0), (20, 0, 0), (1, 1, 1))
    c = Segment("tau-h", 5.0, 8.0, (20, 0, 0), (30, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="at most two legs may move at once"):
        Trajectory((a, b, c), "pass")
    with pytest.raises(ValueError, match="after segment 0 has ended"):
        Trajectory((a, Segment("tau-h", 7.0, 6.0, (10, 0, 0), (20, 0, 0), (1, 1, 1))), "pass")
    with pytest.raises(ValueError, match="before segment 0"):
        Trajectory((a, Segment("tau-h", 1.0, 4.0, (10, 0, 0), (20, 0, 0), (1, 1, 1))), "pass")
    with pytest.raises(ValueError, match="starts at t=4 s but segment 0 ends at t=6 s"):
        Trajectory((a, b))  # stop: contiguous only
    with pytest.raises(ValueError, match="via_mode must be one of stop, pass"):
        Trajectory((a,), "fly")
