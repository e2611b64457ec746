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
