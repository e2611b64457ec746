"""Flyability figures of plans: closed-form start accelerations, bounded vs unbounded jerk."""

from __future__ import annotations

import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.study.flyability import plan_flyability, trajectory_flyability


def _one_leg(law: str, k: float, d: float = 10.0, T: float = 5.0) -> Trajectory:
    return Trajectory((Segment.straight(law, 0.0, T, [0.0, 0.0, 0.0], [d, 0.0, 0.0], k),))


def test_tau_g_starts_with_its_closed_form_acceleration_tau_h_from_rest() -> None:
    g = trajectory_flyability(_one_leg("tau-g", 0.4))
    assert g["accel_start"] == pytest.approx(2 * 10.0 / (0.4 * 25.0), rel=1e-9)  # 2 |x0| / (k T^2)
    assert g["accel_end"] == 0.0 and g["accel_step"] == pytest.approx(g["accel_start"])
    h = trajectory_flyability(_one_leg("tau-h", 0.8))
    assert h["accel_start"] == pytest.approx(0.0, abs=1e-12) and h["accel_end"] == 0.0


def test_tau_h_jerk_is_finite_and_tau_g_jerk_grows_with_the_grid_for_large_k() -> None:
    # tau-H at k = 1: g = h(s), jerk = |x0| 4 pi^2 / T^3 at its largest (s = 0, 1/2, 1)
    h = trajectory_flyability(_one_leg("tau-h", 1.0))
    assert h["peak_jerk"] == pytest.approx(10.0 * 4 * 3.141592653589793 ** 2 / 125.0, rel=2e-3)
    assert trajectory_flyability(_one_leg("tau-h", 1.0), samples=8001)["peak_jerk"] == pytest.approx(
        h["peak_jerk"], rel=2e-3)
    coarse = trajectory_flyability(_one_leg("tau-g", 0.45), samples=501)["peak_jerk"]
    fine = trajectory_flyability(_one_leg("tau-g", 0.45), samples=8001)["peak_jerk"]
    assert fine > 1.5 * coarse  # g''' ~ (1 - s)^(1/k - 3): unbounded at the end of the leg


def test_plan_figures_are_the_largest_over_the_fleet_and_count_via_stops() -> None:
    slow, fast = _one_leg("tau-g", 0.4, d=5.0), _one_leg("tau-g", 0.4, d=10.0)
    both = plan_flyability([slow, fast])
    assert both == trajectory_flyability(fast)
    two = Trajectory.from_points("tau-g", [[0, 0, 0], [10, 0, 0], [10, 20, 0]], [0.0, 5.0, 10.0],
                                 [[0.4] * 3, [0.4] * 3])
    f = trajectory_flyability(two)
    assert f["accel_step"] == pytest.approx(2 * 20.0 / (0.4 * 25.0), rel=1e-9)  # the second leg's start
    assert f["accel_start"] == pytest.approx(2 * 10.0 / (0.4 * 25.0), rel=1e-9)
