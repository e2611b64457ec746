"""tau-H-PSO: each stage on a case that needs it, strategies, determinism, consistency."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.core.missionfile import load_mission
from gcs_tau.planning.conflict import all_pairs
from gcs_tau.planning.planfile import Plan, canonical_json, plan_to_dict
from gcs_tau.planning.planner import TIME_QUANTUM, build_trajectory, plan_mission
from gcs_tau.planning.problem import forced_pairs, pair_thresholds, problem_for
from gcs_tau.planning.tuning import Tuning, global_iterations
from gcs_tau.planning.verify import verify_plan

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.fixture
def case(make_mission):
    """``case(T, vehicles, **fields)``: a mission planned with a small swarm (20 particles, 60 iterations, seed 3)."""

    def build(T, vehicles, **fields):
        planner = {"particles": 20, "iterations": 60, "seed": 3}
        return make_mission(arrival_time=T, vehicles=vehicles, planner=planner, **fields)

    return build


@pytest.fixture
def needs_delay(case):
    """a flies 33 m along x in 13.9 s (peak speed 4.75 of 5 m/s: its timing is all but fixed)
    straight through b's goal; b comes along y and, without a delay, is already within the PAZ
    of its goal when a passes (shape and k cannot make b slower than the k = 1 profile)."""
    return case(
        13.9,
        [
            {"id": "a", "start": [2, 10, 10], "goal": [35, 10, 10]},
            {"id": "b", "start": [32, 20, 10], "goal": [32, 10, 10]},
        ],
    )


@pytest.fixture
def needs_waypoint(case):
    """Head-on swap on one line: single-axis motions cannot bend, and on a line two vehicles
    that swap places must meet whatever their timing: only an inserted waypoint helps."""
    return case(
        20.0,
        [
            {"id": "a", "start": [2, 10, 10], "goal": [22, 10, 10]},
            {"id": "b", "start": [22, 10, 10], "goal": [2, 10, 10]},
        ],
    )


def check_plan(plan):
    m = plan.mission
    verdict = verify_plan(plan)
    assert verdict.ok, verdict.problems
    for v in m.vehicles:
        tr = plan.trajectories[v.id]
        assert tr.t_end == m.arrival_time
        assert np.array_equal(tr.start, v.start) and np.array_equal(tr.goal, v.goal)
        assert np.all(tr.peak_velocity() <= m.limits.vmax) and np.all(tr.peak_acceleration() <= m.limits.amax)
    assert verdict.min_separation.value >= min(m.paz.diameter, m.paz.height) / 2  # outside the PAZ ellipsoid
    return verdict


def test_paper_case_straight_lines_conflict():
    """The example needs the global optimisation: straight legs timed by length collide."""
    m = load_mission(MISSIONS / "paper-5uav.yaml")
    trajs = {}
    for v in m.vehicles:
        legs = np.linalg.norm(np.diff(v.route, axis=0), axis=1)
        times = np.concatenate([[0.0], np.cumsum(legs) / legs.sum() * m.arrival_time])
        trajs[v.id] = build_trajectory("tau-h", v.route, times, np.ones((len(legs), 3)))
    verdict = verify_plan(Plan(m, "tau-h", 0, True, "global", trajs))
    assert not verdict.ok and any("inside each other's PAZ" in p for p in verdict.problems)


def test_paper_case_is_solved_through_the_formation_slots():
    m = load_mission(MISSIONS / "paper-5uav.yaml")
    plan = plan_mission(m)
    assert plan.solved and plan.stage == "global"
    check_plan(plan)
    for v in m.vehicles:
        joints = plan.trajectories[v.id].waypoints[1:-1]
        assert any(np.array_equal(j, v.via[0]) for j in joints)
    met = plan.metrics
    hist = met["global_cost_history"]
    assert len(hist) == met["iterations"]["global"] + 1 and all(b <= a for a, b in itertools.pairwise(hist))
    assert set(met["wall_time_s"]) >= {"global", "verify", "total"}
    assert met["vehicle_stage"] == {v.id: "global" for v in m.vehicles}


def test_global_fails_and_cr_dst_solves_with_a_delayed_start(needs_delay):
    m = needs_delay
    plan = plan_mission(m)
    assert plan.solved and plan.stage == "cr-dst"
    assert plan.metrics["iterations"]["global"] == m.planner.iterations  # never feasible globally
    assert "cr-iiw" not in plan.metrics["iterations"]
    assert plan.trajectories["a"].t_start == 0.0 and plan.trajectories["b"].t_start > 1.0
    assert plan.metrics["vehicle_stage"] == {"a": "global", "b": "cr-dst"}
    assert all(len(t.segments) == 1 for t in plan.trajectories.values())
    check_plan(plan)


def test_global_stage_alone_reports_the_unsolved_plan(needs_delay):
    """The paper's global-only experiment: no CR stage runs, the plan says it is unsolved."""
    m = needs_delay
    plan = plan_mission(m, stages=("global",))
    assert not plan.solved and plan.stage == "global"
    assert set(plan.metrics["iterations"]) == {"global"}
    assert len(plan.metrics["global_cost_history"]) == m.planner.iterations + 1
    with pytest.raises(ValueError, match="stages"):
        plan_mission(m, stages=("cr-dst",))


def test_a_pair_only_waypoints_can_separate_goes_to_cr_iiw_at_once(needs_waypoint):
    """The head-on pair is known unsolvable for the global stage and CR-DST: the global stage
    stops as soon as the rest is solved (patience, not IterMax), CR-DST does not try it."""
    m = needs_waypoint
    plan = plan_mission(m)
    assert plan.solved and plan.stage == "cr-iiw"
    it = plan.metrics["iterations"]
    assert it["global"] < m.planner.iterations and it["cr-dst"] == 0 and it["cr-iiw"] > 0
    moved = [vid for vid, s in plan.metrics["vehicle_stage"].items() if s == "cr-iiw"]
    assert len(moved) == 1
    tr = plan.trajectories[moved[0]]
    assert len(tr.segments) >= 2  # a waypoint was inserted
    assert np.max(np.abs(tr.waypoints[1:-1, 1:] - 10.0)) > 1.0  # and it leaves the line
    check_plan(plan)


def test_same_seed_same_plan_bytes_other_seed_other_plan(needs_waypoint):
    m = load_mission(MISSIONS / "swap-8uav.yaml")
    a = canonical_json(plan_to_dict(plan_mission(m, seed=5)))
    b = canonical_json(plan_to_dict(plan_mission(m, seed=5)))
    c = canonical_json(plan_to_dict(plan_mission(m, seed=6)))
    assert a == b and a != c
    w1 = canonical_json(plan_to_dict(plan_mission(needs_waypoint)))
    w2 = canonical_json(plan_to_dict(plan_mission(needs_waypoint)))
    assert w1 == w2


@pytest.mark.parametrize("strategy", ["tau-g", "tau-j"])
def test_other_tau_laws(strategy):
    m = load_mission(MISSIONS / "swap-8uav.yaml")
    plan = plan_mission(m, strategy=strategy, iterations=80)
    assert plan.strategy == strategy and plan.solved
    assert {s.law for tr in plan.trajectories.values() for s in tr.segments} == {strategy}
    assert all(max(s.k) < 0.5 for tr in plan.trajectories.values() for s in tr.segments)
    check_plan(plan)


def test_oaat_flies_straight_lines_with_delays_then_waypoints(needs_delay, needs_waypoint):
    plan = plan_mission(needs_delay, strategy="oaat")
    assert plan.solved and plan.stage == "global"  # the global OAAT stage optimises the delays
    assert "cr-dst" not in plan.metrics["iterations"]
    for tr in plan.trajectories.values():
        assert all(s.k[0] == s.k[1] == s.k[2] for s in tr.segments)
    assert max(tr.t_start for tr in plan.trajectories.values()) > 0.0
    check_plan(plan)
    swap = plan_mission(needs_waypoint, strategy="oaat")
    assert swap.solved and swap.stage == "cr-iiw"
    assert all(s.k[0] == s.k[1] == s.k[2] for tr in swap.trajectories.values() for s in tr.segments)


def test_progress_reports_stages_in_order(needs_delay, needs_waypoint):
    for mission, expected in ((needs_delay, ["global", "cr-dst"]), (needs_waypoint, ["global", "cr-iiw"])):
        seen = []
        plan_mission(mission, progress=lambda stage, it, cost, conf, seen=seen: seen.append((stage, it, cost, conf)))
        stages = list(dict.fromkeys(s for s, *_ in seen))
        assert stages == expected  # the head-on pair skips CR-DST: no delay can separate it
        assert seen[0][1] == 0 and seen[0][3] >= 1 and seen[-1][3] == 0


def test_build_trajectory_joins_exactly():
    times = np.array([0.1, 0.1 + 1 / 3, 7.7, 30.0])
    pts = np.arange(12.0).reshape(4, 3)
    tr = build_trajectory("tau-h", pts, times, np.full((3, 3), 0.7))
    assert tr.t_end == 30.0 and abs(tr.t_start - 0.1) <= TIME_QUANTUM and tr.t_start % TIME_QUANTUM == 0.0
    assert all(a.t1 == b.t0 for a, b in itertools.pairwise(tr.segments))


def test_single_vehicle_and_a_hovering_obstacle_in_ned(case):
    solo = case(20.0, [{"id": "solo", "start": [0, 0, 0], "goal": [10, 5, -3]}], frame="ned")
    plan = plan_mission(solo)
    assert plan.solved and plan.metrics["min_separation"]["value"] is None
    # a vehicle that stays put (start == goal) is an obstacle the other must fly around (on ties
    # the CR stages replan the first vehicle in mission order: m)
    hover = case(
        20.0,
        [{"id": "m", "start": [0, 0, 0], "goal": [20, 0, 0]}, {"id": "h", "start": [10, 0, 0], "goal": [10, 0, 0]}],
        paz={"diameter": 3.0, "height": 2.0},
    )
    plan = plan_mission(hover)
    assert plan.solved and plan.stage == "cr-iiw" and plan.metrics["vehicle_stage"]["m"] == "cr-iiw"
    assert plan.trajectories["h"].length() == 0.0
    check_plan(plan)


# --------------------------------------------------------------------------- via_mode: pass, arrival_time: auto


@pytest.fixture(scope="module")
def paper_pass_tight():
    """missions/paper-5uav.yaml flying through the slots at 11 s: no stop plan exists (the
    timing pre-check's bound with stops is 13.6 s)."""
    from gcs_tau.core.mission import with_arrival_time, with_via_mode

    m = with_arrival_time(with_via_mode(load_mission(MISSIONS / "paper-5uav.yaml"), "pass"), 11.0)
    return m, plan_mission(m)


def test_pass_mode_flies_the_paper_case_faster_than_any_stop_plan(paper_pass_tight):
    from gcs_tau.core.errors import InputError
    from gcs_tau.core.mission import with_via_mode

    m, plan = paper_pass_tight
    assert plan.solved and verify_plan(plan).ok
    with pytest.raises(InputError, match="too short"):
        plan_mission(with_via_mode(m, "stop"))
    for v in m.vehicles:
        tr = plan.trajectories[v.id]
        assert tr.via_mode == "pass" and tr.overlapping
        (ps,) = tr.passes()
        assert ps.distance <= m.via_tolerance
        assert np.all(tr.peak_velocity() <= m.limits.vmax * (1 + 1e-9))
        assert np.all(tr.peak_acceleration() <= m.limits.amax * (1 + 1e-9))
        # it does not stop at its slot: the speed at the closest pass is well above 0
        assert np.linalg.norm(tr.state([ps.t])[1][0]) > 1.0
    assert set(plan.metrics["via_passes"]) == set(m.ids)


def test_a_mixed_fleet_plans_each_vehicle_in_its_own_mode(case):
    m = case(30.0, [
        {"id": "a", "start": [0, 0, 5], "via": [[10, 5, 5]], "goal": [20, 0, 5], "via_mode": "pass"},
        {"id": "b", "start": [0, 20, 5], "via": [[10, 15, 5]], "goal": [20, 20, 5]},
    ])  # fmt: skip
    plan = plan_mission(m)
    assert plan.solved
    assert plan.trajectories["a"].via_mode == "pass" and plan.trajectories["b"].via_mode == "stop"
    assert np.array_equal(plan.trajectories["b"].state([plan.trajectories["b"].segments[0].t1])[0][0], [10, 15, 5])


def test_stop_fields_at_their_defaults_change_nothing(needs_waypoint):
    """A mission that spells out via_mode: stop and the default tolerance plans byte for byte as one without them."""
    from dataclasses import replace

    explicit = replace(needs_waypoint, via_mode="stop", via_tolerance=1.0)
    assert canonical_json(plan_to_dict(plan_mission(explicit))) == canonical_json(plan_to_dict(plan_mission(needs_waypoint)))
    assert plan_to_dict(plan_mission(needs_waypoint))["version"] == 1


@pytest.fixture(scope="module")
def auto_plan():
    """A two-vehicle crossing with arrival_time: auto and slack 1 (small swarm)."""
    from gcs_tau.core.missionfile import mission_from_dict

    data = {
        "name": "auto", "arrival_time": "auto", "arrival_slack": 1.0,
        "limits": {"vmax": 5.0, "amax": 2.0}, "paz": {"diameter": 3.0, "height": 3.0}, "safe_distance": 1.0,
        "planner": {"particles": 16, "iterations": 40, "seed": 2},
        "vehicles": [{"id": "a", "start": [0, 0, 5], "goal": [20, 0, 5]},
                     {"id": "b", "start": [10, -10, 5], "goal": [10, 10, 5]}],
    }  # fmt: skip
    m = mission_from_dict(data)
    return m, plan_mission(m)


def test_auto_arrival_is_the_shortest_verified_time_it_tried(auto_plan):
    from gcs_tau.planning.planner import AUTO_RESOLUTION, AUTO_STEP
    from gcs_tau.planning.timing import arrival_bound

    m, plan = auto_plan
    s = plan.metrics["arrival_search"]
    assert plan.solved and s["chosen"] == s["minimum"] == plan.mission.arrival_time
    assert not plan.mission.auto_arrival
    assert s["bound"] == arrival_bound(m, "tau-h") <= s["minimum"]
    tries = dict((t, ok) for t, ok in s["plannings"])
    assert tries[s["minimum"]] is True
    # bracketed: a time within the resolution below the minimum failed (or the bound itself was it)
    failed = [t for t, ok in tries.items() if not ok and t < s["minimum"]]
    assert s["minimum"] <= round(np.ceil(s["bound"] / AUTO_STEP - 1e-9) * AUTO_STEP, 6) or (
        failed and s["minimum"] - max(failed) <= max(AUTO_STEP, AUTO_RESOLUTION * s["minimum"]) + 1e-9)
    assert all(t >= s["bound"] for t in tries)


def test_auto_arrival_is_deterministic_and_applies_the_slack(auto_plan):
    from dataclasses import replace

    m, plan = auto_plan
    again = plan_mission(m)
    assert canonical_json(plan_to_dict(again)) == canonical_json(plan_to_dict(plan))
    slack = plan_mission(replace(m, arrival_slack=1.2))
    s = slack.metrics["arrival_search"]
    assert s["minimum"] == plan.metrics["arrival_search"]["minimum"]
    assert slack.solved and slack.mission.arrival_time == s["chosen"] >= round(1.2 * s["minimum"], 2) - 1e-9


def test_a_single_vehicle_over_its_limits_goes_through_the_cr_stages(make_mission):
    """Nothing to avoid: the CR stages replan it against no other vehicle (arrival_time: auto
    tries such times on one-vehicle missions)."""
    m = make_mission(arrival_time=13.74, planner={"particles": 8, "iterations": 5, "seed": 1},
                     vehicles=[{"id": "a", "start": [0, 0, 0], "via": [[15, 0, 0]], "goal": [30, 0, 0]}])
    plan = plan_mission(m)
    assert plan.stage == "cr-iiw" and set(plan.metrics["iterations"]) == {"global", "cr-dst", "cr-iiw"}


def test_stagnation_exit_hands_a_hopeless_global_stage_to_cr_dst_early(needs_delay):
    """The global stage cannot delay b: with IterMax 150 it gives up when nothing improves."""
    plan = plan_mission(needs_delay, iterations=150)
    assert plan.solved and plan.stage == "cr-dst"
    assert plan.metrics["iterations"]["global"] < 150


def test_global_budget_shrinks_only_for_fleets_beyond_the_papers():
    t = Tuning()
    # IterMax x (10 / N)^2 above 10 vehicles, at least 5 (issue 27: the CR stages remove a large
    # fleet's conflicts several times more cheaply than more global iterations)
    assert [global_iterations(t, 150, n) for n in (2, 10, 11, 20, 30, 50, 500)] == [150, 150, 124, 38, 17, 6, 5]
    assert global_iterations(t, 20, 11) == 17 and global_iterations(t, 3, 100) == 3  # never more than asked


def test_forced_pairs_are_exactly_the_ones_that_must_meet_on_a_line():
    def forced(*routes):
        return forced_pairs([np.asarray(r, float) for r in routes], all_pairs(len(routes))).tolist()

    swap = ([[0, 0, 0], [10, 0, 0]], [[10, 0.5, 0], [0, 0.5, 0]])  # head-on on x, 0.5 PAZ units across
    assert forced(*swap) == [True]
    assert forced([[0, 0, 0], [10, 0, 0]], [[10, 1.5, 0], [0, 1.5, 0]]) == [False]  # lines too far apart
    assert forced([[0, 0, 0], [10, 0, 0]], [[2, 0, 0], [12, 0, 0]]) == [False]  # same direction: may keep order
    assert forced([[0, 0, 0], [10, 0, 0]], [[5, 0, 0], [5, 0, 0]]) == [True]  # parked on the line
    assert forced([[0, 0, 0], [10, 0, 0]], [[10, 0, 0], [0, 0, 3]]) == [False]  # b moves on two axes: can bend
    assert forced([[0, 0, 0], [10, 0, 0]], [[5, -5, 0], [5, 5, 0]]) == [False]  # crossing lines: timing helps
    # a route with a via point stays on its line
    assert forced([[0, 0, 0], [4, 0, 0], [10, 0, 0]], [[10, 0, 0], [0, 0, 0]], [[0, 9, 0], [9, 9, 0]]) == [
        True, False, False,
    ]


@pytest.mark.parametrize("T", [7000.0, 1.0e6])
def test_long_missions_solve_the_grid_follows_the_motion(make_mission, T):
    """Three vehicles 10 m apart, side by side: a long mission is as easy as a short one."""
    vehicles = [{"id": f"v{i}", "start": [0, 10 * i, 5], "goal": [100, 10 * i, 5]} for i in range(3)]
    m = make_mission(arrival_time=T, vehicles=vehicles, planner={"particles": 10, "iterations": 20})
    prob = problem_for(m, "tau-h", Tuning(), None)
    assert prob.t.size == Tuning().max_samples + 1  # the grid is capped: coarse for such a mission
    assert prob.threshold > 2.0  # at the limits its margin would be far beyond the PAZ ...
    slow = pair_thresholds(prob, np.full(1, 1e-9), np.full(1, 1e-9))
    assert slow[0] == pytest.approx(1.0 + Tuning().margin)  # ... but these vehicles barely accelerate
    plan = plan_mission(m)
    assert plan.solved and plan.stage == "global" and plan.metrics["conflicts_left"] == 0
    assert plan.metrics["min_separation"]["value"] == pytest.approx(10.0, abs=1e-6)


def test_short_missions_keep_the_fixed_threshold(make_mission):
    prob = problem_for(make_mission(), "tau-h", Tuning(), None)
    assert prob.t.size < Tuning().max_samples
    assert np.all(pair_thresholds(prob, np.array([0.0, 1e-3, 50.0]), np.zeros(3)) == prob.threshold)


def test_a_via_point_equal_to_the_start_is_a_plan(make_mission):
    m = make_mission(vehicles=[
        {"id": "a", "start": [0, 0, 5], "via": [[0, 0, 5]], "goal": [10, 0, 5]},
        {"id": "b", "start": [0, 10, 5], "via": [[10, 10, 5]], "goal": [10, 10, 5]},
    ])  # fmt: skip
    plan = plan_mission(m, iterations=20)
    assert plan.solved
    for tr in plan.trajectories.values():
        assert len(tr.segments) == 2 and all(s.duration > 0.0 for s in tr.segments)
    check_plan(plan)


def test_an_arrival_time_beyond_the_limit_is_an_input_error(make_mission):
    """The mission's magnitude limit (1e9 s) also keeps the plan's joint times exact."""
    with pytest.raises(InputError, match="arrival_time: Input should be less than or equal to 1000000000"):
        make_mission(arrival_time=1e308)


def test_an_auto_arrival_beyond_the_longest_mission_is_an_input_error(make_mission):
    """arrival_time: auto tries no time a mission file could not hold (1e9 s)."""
    from dataclasses import replace

    from gcs_tau.core.mission import DEFAULT_ARRIVAL_SLACK

    m = make_mission(limits={"vmax": 1e-6, "amax": 1e-6}, vehicles=[
        {"id": "a", "start": [0, 0, 5], "goal": [1e8, 0, 5]},
        {"id": "b", "start": [0, 10, 5], "goal": [1e8, 10, 5]},
    ])  # fmt: skip
    with pytest.raises(InputError, match="arrival_time: auto: even the fastest motion within the limits needs 2e\\+14 s"):
        plan_mission(replace(m, arrival_time=float("inf"), arrival_slack=DEFAULT_ARRIVAL_SLACK))
