"""The timing pre-check: the fastest admissible trajectory of every route bounds ``arrival_time``."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.planning.cost import PeakTable
from gcs_tau.planning.planner import plan_mission
from gcs_tau.planning.timing import precheck_timing, segment_min_time


def test_arrival_time_too_short_is_refused_before_planning(make_mission):
    # 40 m in 10 s: tau-H needs peak speed >= 2 * 40 / 10 = 8 m/s on the straight line (> vmax 5)
    m = make_mission(arrival_time=10.0, vehicles=[{"id": "a", "start": [0, 0, 0], "goal": [40, 0, 0]}])
    with pytest.raises(InputError) as exc:
        plan_mission(m)
    msg = str(exc.value)
    assert "vehicles[0] ('a'): arrival_time 10 s is too short" in msg and "vmax=5" in msg


def test_the_bound_is_the_fastest_trajectory_and_a_via_point_stops_the_vehicle(make_mission):
    """30 m on one leg: the fastest tau-H profile (k = 1) is velocity-bound, 2 x 30 / 5 = 12 s.
    Through a via point halfway the vehicle stops there: two legs of 15 m, each bound by the
    acceleration, sqrt(15 x 2 pi / 2) = 6.86 s, so 13.73 s in all."""

    def route(T, via=()):
        return make_mission(arrival_time=T, vehicles=[{"id": "a", "start": [0, 0, 0], "via": list(via), "goal": [30, 0, 0]}])

    precheck_timing(route(12.0), "tau-h")  # exactly the bound is enough
    with pytest.raises(InputError, match=r"needs 12 s .*start -> goal: 12 s"):
        precheck_timing(route(11.99), "tau-h")
    precheck_timing(route(13.73, via=[[15, 0, 0]]), "tau-h")
    with pytest.raises(InputError, match=r"needs 13.7 s .*longest leg start -> via\[0\]: 6.86 s"):
        precheck_timing(route(13.7, via=[[15, 0, 0]]), "tau-h")
    with pytest.raises(InputError, match="fastest straight tau-h trajectory"):
        precheck_timing(route(11.99), "oaat")


def test_every_vehicle_too_slow_is_named(make_mission):
    m = make_mission(arrival_time=1.0)
    with pytest.raises(InputError) as exc:
        precheck_timing(m, "tau-g")
    msg = str(exc.value)
    assert "vehicles[0] ('a')" in msg and "vehicles[1] ('b')" in msg
    precheck_timing(make_mission(), "tau-g")


def test_segment_min_time_takes_the_best_k_of_the_table():
    """Per axis and k: max(|d| pv(k) / vmax, sqrt(|d| pa(k) / amax)); the best k wins."""
    table = PeakTable("tau-h", np.array([0.5, 1.0]), np.array([3.0, 2.0]), np.array([10.0, 2.0 * np.pi]))
    d = np.array([[30.0, 0.0, 0.0], [0.0, 15.0, -15.0], [0.0, 0.0, 0.0]])
    got = segment_min_time(d, 5.0, 2.0, table, straight=False)
    # 30 m: k = 0.5 needs max(18, 12.2) s, k = 1 max(12, 9.71) s; 15 m: max(9, 8.66) s or max(6, 6.86) s
    assert got == pytest.approx([12.0, np.sqrt(15.0 * np.pi), 0.0], rel=1e-12)
