"""The pre-flight verdict: separation in continuous time, limits, geofence, route and arrival."""

from __future__ import annotations

from dataclasses import replace

import pytest

from gcs_tau.core.missionfile import mission_from_dict
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning.planfile import Plan
from gcs_tau.planning.verify import verify_plan


def mission(**over):
    d = {
        "name": "v",
        "arrival_time": 10.0,
        "limits": {"vmax": 5.0, "amax": 2.0},
        "paz": {"diameter": 3.0, "height": 3.0},
        "safe_distance": 1.0,
        "geofence": {"min": [0, 0, 0], "max": [30, 30, 30]},
        "vehicles": [
            {"id": "a", "start": [2, 5, 5], "goal": [20, 5, 5]},
            {"id": "b", "start": [2, 20, 5], "goal": [20, 20, 5]},
        ],
    }
    d.update(over)
    return mission_from_dict(d)


def seg(t0, T, p, q, k=(1.0, 1.0, 1.0), law="tau-h"):
    return Segment(law, t0, T, p, q, k)


def straight(m, strategy="tau-h"):
    law = "tau-h" if strategy == "oaat" else strategy
    return Plan(
        m,
        strategy,
        0,
        True,
        "global",
        {v.id: Trajectory((seg(0.0, m.arrival_time, v.start, v.goal, law=law, k=(0.4,) * 3 if law != "tau-h" else (1.0,) * 3),)) for v in m.vehicles},
    )


def with_traj(plan, vid, traj):
    return replace(plan, trajectories={**plan.trajectories, vid: traj})


def test_a_sound_plan_verifies():
    v = verify_plan(straight(mission()))
    assert v.ok and v.problems == []
    assert v.min_separation.value == pytest.approx(15.0) and v.min_separation.pair == ("a", "b")


def test_conflict_between_samples_is_caught_with_pair_and_time():
    # a along x, b along y, both at (10, 0, 5) at t = 2.05 s; with dt = 0.1 s every sample is clear
    m = mission(
        arrival_time=4.0,
        limits={"vmax": 11.0, "amax": 9.0},
        paz={"diameter": 0.2, "height": 0.2},
        safe_distance=0.05,
        geofence=None,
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
    import numpy as np

    gap = np.linalg.norm(plan.trajectories["a"].state(t)[0] - plan.trajectories["b"].state(t)[0], axis=1)
    assert np.all(gap > 0.5)
    v = verify_plan(plan, dt=0.1)
    assert not v.ok
    paz = [p for p in v.problems if "PAZ" in p]
    assert paz and paz[0].startswith("a and b: inside each other's PAZ") and "t=2.05" in paz[0]
    assert any("closer than safe_distance 0.05 m" in p for p in v.problems)
    assert v.min_separation.value < 0.01 and v.min_separation.t == pytest.approx(2.05, abs=1e-3)


def test_limits_use_exact_peaks():
    plan = straight(mission(limits={"vmax": 3.0, "amax": 1.0}))
    v = verify_plan(plan)
    # tau-H with k = 1: peak speed 2 * 18 / 10 = 3.6 m/s, peak acceleration 2 pi 18 / 100 = 1.13 m/s^2
    assert "a: peak |vx| 3.6 m/s exceeds limits.vmax 3 m/s" in v.problems
    assert "b: peak |ax| 1.131 m/s^2 exceeds limits.amax 1 m/s^2" in v.problems
    assert not any("|vy|" in p for p in v.problems)


def test_geofence_is_checked_on_every_segment_point():
    m = mission(geofence={"min": [0, 1, 0], "max": [30, 30, 30]})
    bad = Trajectory((seg(0.0, 5.0, (2, 5, 5), (10, -3, 5)), seg(5.0, 5.0, (10, -3, 5), (20, 5, 5))))
    v = verify_plan(with_traj(straight(m), "a", bad))
    assert any(p.startswith("a: point [10, -3, 5] (t=5 s) is outside the geofence") for p in v.problems)


def test_route_and_arrival_checks():
    m = mission(limits={"vmax": 5.0, "amax": 4.0}, vehicles=[
        {"id": "a", "start": [2, 5, 5], "via": [[10, 8, 5]], "goal": [20, 5, 5]},
        {"id": "b", "start": [2, 20, 5], "goal": [20, 20, 5]},
    ])  # fmt: skip
    plan = straight(m)
    v = verify_plan(plan)
    assert "a: does not pass via[0] [10, 8, 5] (in order, as a segment joint)" in v.problems
    early = Trajectory((seg(0.0, 9.5, (2, 20, 5), (20, 20, 5)),))
    assert "b: reaches its goal at t=9.5 s, not at arrival_time 10 s" in verify_plan(with_traj(plan, "b", early)).problems
    wrong_goal = Trajectory((seg(0.0, 10.0, (2, 20, 5), (20, 21, 5)),))
    assert "b: ends at [20, 21, 5], the mission's goal is [20, 20, 5]" in verify_plan(with_traj(plan, "b", wrong_goal)).problems
    wrong_start = Trajectory((seg(0.0, 10.0, (3, 20, 5), (20, 20, 5)),))
    assert "b: starts at [3, 20, 5], the mission's start is [2, 20, 5]" in verify_plan(with_traj(plan, "b", wrong_start)).problems
    through = Trajectory((seg(0.0, 4.0, (2, 5, 5), (10, 8, 5)), seg(4.0, 6.0, (10, 8, 5), (20, 5, 5))))
    assert verify_plan(with_traj(plan, "a", through)).ok
    missing = replace(plan, trajectories={"a": through})
    assert any(p.startswith("vehicles: the plan has ['a']") for p in verify_plan(missing).problems)


def test_law_and_straightness_match_the_strategy():
    m = mission()
    plan = straight(m)
    assert any("uses tau-h, strategy tau-g flies tau-g" in p for p in verify_plan(replace(plan, strategy="tau-g")).problems)
    curved = Trajectory((seg(0.0, 10.0, (2, 5, 5), (20, 5, 5), k=(0.9, 0.5, 1.0)),))
    oaat = with_traj(replace(plan, strategy="oaat"), "a", curved)
    assert any("a: segment 0 is not straight" in p for p in verify_plan(oaat).problems)
    assert verify_plan(straight(m, "tau-j")).ok
