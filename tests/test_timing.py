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


def test_pass_bound_is_the_bang_bang_time_of_each_monotone_run():
    from gcs_tau.planning.timing import pass_min_time, rest_to_rest_time

    # 23 m with vmax 5 and amax 2: 2.5 s up to speed (6.25 m), 10.5 m cruise (2.1 s), 2.5 s down
    assert float(rest_to_rest_time(23.0, 5.0, 2.0)) == pytest.approx(7.1)
    assert float(rest_to_rest_time(4.0, 5.0, 2.0)) == pytest.approx(2.0 * np.sqrt(2.0))
    # monotone through the via point on every axis: only start -> goal counts (the 7.1 s)
    route = np.array([[3.0, 4.0, 3.0], [17.35, 11.76, 15.0], [25.0, 27.0, 26.0]])
    assert pass_min_time(route, 5.0, 2.0, 1.0) == pytest.approx(7.1)
    # x goes out 10 m and back: two runs, each short by the tolerance at the via point
    back = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert pass_min_time(back, 5.0, 2.0, 1.0) == pytest.approx(2.0 * float(rest_to_rest_time(9.0, 5.0, 2.0)))
    assert pass_min_time(back, 5.0, 2.0, 20.0) == 0.0


def test_the_pass_bound_holds_for_a_planned_pass_route(make_mission):
    """No verified plan, of any kind, flies a pass route faster than the bound."""
    from gcs_tau.core.mission import with_arrival_time
    from gcs_tau.planning.timing import arrival_bound

    m = make_mission(via_mode="pass", arrival_time="auto", arrival_slack=1.0,
                     planner={"particles": 16, "iterations": 40, "seed": 1},
                     vehicles=[{"id": "a", "start": [0, 0, 0], "via": [[15, 8, 4]], "goal": [30, 0, 0]}])
    bound = arrival_bound(m, "tau-h")
    plan = plan_mission(m)
    assert plan.solved and plan.mission.arrival_time >= bound
    with pytest.raises(InputError, match="even the fastest motion through its route"):
        plan_mission(with_arrival_time(m, 0.99 * bound))
