"""The pre-flight verdict: separation in continuous time, limits, geofence, route, start and arrival."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning.planfile import Plan
from gcs_tau.planning.verify import verify_plan


def seg(t0, T, p, q, k=(1.0, 1.0, 1.0), law="tau-h"):
    return Segment(law, t0, T, p, q, k)


def straight(m, strategy="tau-h"):
    """Every vehicle on one straight segment from t = 0 to the arrival (k = 1 for tau-H, 0.4 otherwise)."""
    law = "tau-h" if strategy == "oaat" else strategy
    k = (1.0,) * 3 if law == "tau-h" else (0.4,) * 3
    trajs = {v.id: Trajectory((seg(0.0, m.arrival_time, v.start, v.goal, law=law, k=k),)) for v in m.vehicles}
    return Plan(m, strategy, 0, True, "global", trajs)


def with_traj(plan, vid, traj):
    return replace(plan, trajectories={**plan.trajectories, vid: traj})


def test_a_sound_plan_verifies(make_mission):
    v = verify_plan(straight(make_mission()))
    assert v.ok and v.problems == []
    assert v.min_separation.value == pytest.approx(10.0) and v.min_separation.pair == ("a", "b")


def test_conflict_between_samples_is_caught_with_pair_and_time(make_mission):
    # a along x, b along y, both at (10, 0, 5) at t = 2.05 s; with dt = 0.1 s every sample is clear
    m = make_mission(
        arrival_time=4.0,
        limits={"vmax": 11.0, "amax": 9.0},
        paz={"diameter": 0.2, "height": 0.2},
        safe_distance=0.05,
        vehicles=[
            {"id": "a", "start": [0, 0, 5], "goal": [20, 0, 5]},
            {"id": "b", "start": [10, -10, 5], "goal": [10, 10, 5]},
        ],
    )
    plan = Plan(
        m, "tau-h", 0, True, "global",
        {v.id: Trajectory((seg(0.1, 3.9, v.start, v.goal),)) for v in m.vehicles},
    )  # fmt: skip
    t = [2.0, 2.1]
    gap = np.linalg.norm(plan.trajectories["a"].state(t)[0] - plan.trajectories["b"].state(t)[0], axis=1)
    assert np.all(gap > 0.5)
    v = verify_plan(plan, dt=0.1)
    assert not v.ok
    paz = [p for p in v.problems if "PAZ" in p]
    assert paz and paz[0].startswith("a and b: inside each other's PAZ") and "t=2.05" in paz[0]
    # the margin is safe_distance + 2 * tracking_tolerance, the tolerance what the PAZ leaves: (0.1 - 0.05) / 2
    assert any("closer than safe_distance + 2 * tracking_tolerance = 0.1 m" in p for p in v.problems)
    assert v.min_separation.value < 0.01 and v.min_separation.t == pytest.approx(2.05, abs=1e-3)


def test_plans_keep_the_separation_margin_of_the_tracking_tolerance(make_mission):
    # a and b 10 m apart: fine for a tolerance of 1 m (margin 3 m), not for 4.6 m (margin 10.2 m)
    assert verify_plan(straight(make_mission(paz={"diameter": 6.0, "height": 6.0}, tracking_tolerance=1.0))).ok
    # a mission the pre-checks would refuse (its PAZ cannot hold the margin), verified anyway: the margin is checked on its own
    v = verify_plan(straight(replace(make_mission(), tracking_tolerance=4.6)))
    assert not v.ok and [p for p in v.problems if "PAZ" in p] == []
    assert any("closer than safe_distance + 2 * tracking_tolerance = 10.2 m (10 m)" in p for p in v.problems), v.problems


def test_limits_use_exact_peaks(make_mission):
    plan = straight(make_mission(limits={"vmax": 0.8, "amax": 0.1}))
    v = verify_plan(plan)
    # tau-H with k = 1: peak speed 2 * 10 / 20 = 1 m/s, peak acceleration 2 pi 10 / 400 = 0.157 m/s^2
    assert "a: peak |vx| 1 m/s exceeds limits.vmax 0.8 m/s" in v.problems
    assert "b: peak |ax| 0.1571 m/s^2 exceeds limits.amax 0.1 m/s^2" in v.problems
    assert not any("|vy|" in p for p in v.problems)


def test_geofence_is_checked_on_every_segment_point(make_mission):
    m = make_mission(geofence={"min": [-1, -1, 0], "max": [30, 30, 30]})
    bad = Trajectory((seg(0.0, 10.0, (0, 0, 5), (5, -3, 5)), seg(10.0, 10.0, (5, -3, 5), (10, 0, 5))))
    v = verify_plan(with_traj(straight(m), "a", bad))
    assert any(p.startswith("a: point [5, -3, 5] (t=10 s) is outside the geofence") for p in v.problems)


def test_route_and_arrival_checks(make_mission):
    m = make_mission(vehicles=[
        {"id": "a", "start": [0, 0, 5], "via": [[5, 3, 5]], "goal": [10, 0, 5]},
        {"id": "b", "start": [0, 10, 5], "goal": [10, 10, 5]},
    ])  # fmt: skip
    plan = straight(m)
    v = verify_plan(plan)
    assert "a: does not pass via[0] [5, 3, 5] (in order, as a segment joint)" in v.problems
    early = Trajectory((seg(0.0, 19.5, (0, 10, 5), (10, 10, 5)),))
    assert "b: reaches its goal at t=19.5 s, not at arrival_time 20 s" in verify_plan(with_traj(plan, "b", early)).problems
    wrong_goal = Trajectory((seg(0.0, 20.0, (0, 10, 5), (10, 11, 5)),))
    assert "b: ends at [10, 11, 5], the mission's goal is [10, 10, 5]" in verify_plan(with_traj(plan, "b", wrong_goal)).problems
    wrong_start = Trajectory((seg(0.0, 20.0, (1, 10, 5), (10, 10, 5)),))
    assert "b: starts at [1, 10, 5], the mission's start is [0, 10, 5]" in verify_plan(with_traj(plan, "b", wrong_start)).problems
    through = Trajectory((seg(0.0, 8.0, (0, 0, 5), (5, 3, 5)), seg(8.0, 12.0, (5, 3, 5), (10, 0, 5))))
    assert verify_plan(with_traj(plan, "a", through)).ok
    missing = replace(plan, trajectories={"a": through})
    assert any(p.startswith("vehicles: the plan has ['a']") for p in verify_plan(missing).problems)


def test_motion_may_start_late_but_never_before_the_mission_clock(make_mission):
    """A delayed start is how CR-DST resolves a conflict; a start before t = 0 would be before
    the synchronised start of the fleet, which nothing streams."""
    plan = straight(make_mission())
    late = Trajectory((seg(2.5, 17.5, (0, 10, 5), (10, 10, 5)),))
    assert verify_plan(with_traj(plan, "b", late)).ok
    early = Trajectory((seg(-1.0, 21.0, (0, 10, 5), (10, 10, 5)),))
    v = verify_plan(with_traj(plan, "b", early))
    assert v.problems == ["b: starts moving at t=-1 s, before the mission clock's 0"]


def test_law_and_straightness_match_the_strategy(make_mission):
    m = make_mission()
    plan = straight(m)
    assert any("uses tau-h, strategy tau-g flies tau-g" in p for p in verify_plan(replace(plan, strategy="tau-g")).problems)
    curved = Trajectory((seg(0.0, 20.0, (0, 0, 5), (10, 0, 5), k=(0.9, 0.5, 1.0)),))
    oaat = with_traj(replace(plan, strategy="oaat"), "a", curved)
    assert any("a: segment 0 is not straight" in p for p in verify_plan(oaat).problems)
    assert verify_plan(straight(m, "tau-j")).ok


# --------------------------------------------------------------------------- via_mode: pass


def _through(w, via=(10, 5, 5), goal=(20, 0, 5), k=(1.0, 1.0, 1.0)):
    """(0,0,5) -> via -> goal in 20 s, nominal joint at 10 s, legs overlapping by 2 w."""
    a = seg(0.0, 10.0 + w, (0, 0, 5), via, k)
    b = seg(10.0 - w, 10.0 + w, via, goal, k)
    return Trajectory((a, b), "pass")


def _via_mission(make_mission, **fields):
    return make_mission(via_mode="pass", vehicles=[
        {"id": "a", "start": [0, 0, 5], "via": [[10, 5, 5]], "goal": [20, 0, 5]},
        {"id": "b", "start": [0, 20, 5], "goal": [20, 20, 5]},
    ], **fields)  # fmt: skip


def test_a_pass_trajectory_verifies_within_the_tolerance(make_mission):
    m = _via_mission(make_mission, via_tolerance=2.0)
    tr = _through(3.0)
    (ps,) = tr.passes()
    assert 0.0 < ps.distance < 2.0
    assert verify_plan(with_traj(straight(m), "a", tr)).ok


def test_a_via_point_passed_too_far_is_a_problem(make_mission):
    tr = _through(3.0)
    d = tr.passes()[0].distance
    m = _via_mission(make_mission, via_tolerance=d / 2)
    v = verify_plan(with_traj(straight(m), "a", tr))
    assert any(p.startswith(f"a: passes via[0] [10, 5, 5] at {d:.4g} m") and f"via_tolerance {d / 2:g} m" in p
               for p in v.problems)


def test_a_stop_vehicle_may_not_fly_through(make_mission):
    m = make_mission(vehicles=[
        {"id": "a", "start": [0, 0, 5], "via": [[10, 5, 5]], "goal": [20, 0, 5]},
        {"id": "b", "start": [0, 20, 5], "goal": [20, 20, 5]},
    ])  # fmt: skip
    v = verify_plan(with_traj(straight(m), "a", _through(0.5)))
    assert "a: flies through its via points (via_mode pass) but the mission asks it to stop at them (via_mode stop)" in v.problems
    # the other way round is fine: stopping at a via point passes it at distance 0
    stop = Trajectory(_through(0.0).segments)
    assert verify_plan(with_traj(straight(_via_mission(make_mission)), "a", stop)).ok


def test_limits_of_overlapping_legs_are_the_summed_rates(make_mission):
    """Each leg alone peaks at 2 m/s along x; where they overlap their velocities add up."""
    tr = _through(4.0, via=(10, 0, 5), goal=(20, 0, 5))
    own = max(float(s.peak_velocity()[0]) for s in tr.segments)
    assert tr.peak_velocity()[0] > own * 1.05
    limit = 0.5 * (own + float(tr.peak_velocity()[0]))  # above every leg, below the sum
    m = make_mission(via_mode="pass", limits={"vmax": limit, "amax": 2.0}, vehicles=[
        {"id": "a", "start": [0, 0, 5], "via": [[10, 0, 5]], "goal": [20, 0, 5]},
        {"id": "b", "start": [0, 20, 5], "goal": [20, 20, 5]},
    ])  # fmt: skip
    v = verify_plan(with_traj(straight(m), "a", tr))
    assert any(p.startswith("a: peak |vx|") and "exceeds limits.vmax" in p for p in v.problems)


def test_geofence_of_overlapping_legs(make_mission):
    """y rises to the via point and falls back. Overlapping almost entirely, with the second
    leg's y falling early (k_y = 0.1), the path dips to y = -3.04 although every route point
    has y >= 0: a fence at y = -1 is left (and reported), one at y = -3.2 holds (and is proven,
    the bound being within 0.13 m of the true dip)."""
    a = seg(0.0, 19.0, (0, 0, 5), (10, 5, 5))
    b = seg(1.0, 19.0, (10, 5, 5), (20, 0, 5), k=(1.0, 0.1, 1.0))
    tr = Trajectory((a, b), "pass")
    assert float(tr.state(np.linspace(0.0, 20.0, 20001))[0][:, 1].min()) == pytest.approx(-3.035, abs=1e-3)
    for y_min, ok in ((-1.0, False), (-3.2, True)):
        m = _via_mission(make_mission, geofence={"min": [-1, y_min, 0], "max": [30, 30, 30]}, via_tolerance=10.0)
        v = verify_plan(with_traj(straight(m), "a", tr))
        bad = [p for p in v.problems if "cannot be proven inside the geofence" in p]
        assert (not bad) == ok, v.problems
    assert bad == [] and any(p.startswith("a: between t=1 s and t=19 s") for p in verify_plan(with_traj(straight(
        _via_mission(make_mission, geofence={"min": [-1, -1, 0], "max": [30, 30, 30]}, via_tolerance=10.0)), "a", tr)).problems)


def test_via_passes_lists_the_vehicles_with_via_points(make_mission):
    """A ``pass`` vehicle without via points has nothing to pass: ``check`` shows no line for it."""
    from gcs_tau.planning.verify import via_passes

    m = _via_mission(make_mission)
    plan = with_traj(straight(m), "a", _through(3.0))
    plan = with_traj(plan, "b", Trajectory(plan.trajectories["b"].segments, "pass"))
    passes = via_passes(plan)
    assert list(passes) == ["a"] and passes["a"][0]["distance"] == plan.trajectories["a"].passes()[0].distance
