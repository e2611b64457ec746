"""The mission model: its geometric pre-checks (run whenever a mission is read) and planner overrides."""

from __future__ import annotations

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import geometry_problems, law_of, with_planner
from gcs_tau.core.missionfile import mission_from_dict


def error_of(data, source="m.yaml") -> str:
    with pytest.raises(InputError) as exc:
        mission_from_dict(data, source)
    return str(exc.value)


def test_a_sound_mission_has_no_problem(make_mission):
    assert geometry_problems(make_mission()) == []


def test_precheck_duplicate_ids(mission_data):
    d = mission_data()
    d["vehicles"][1]["id"] = "a"
    assert "vehicles[1].id: duplicate id 'a' (already used by vehicles[0].id)" in error_of(d)


def test_precheck_starts_and_goals_inside_the_paz_use_the_ellipsoid(mission_data):
    # D = 4 (horizontal radius 2), L = 2 (vertical half-height 1): Eq. 13 is anisotropic
    d = mission_data(paz={"diameter": 4.0, "height": 2.0})
    d["vehicles"][1]["start"] = [0.0, 0.0, 6.5]  # 1.5 m above: outside (1.5 > L/2)
    d["vehicles"][1]["goal"] = [11.5, 0.0, 5.0]  # 1.5 m aside: inside (1.5 < D/2)
    msg = error_of(d)
    assert "vehicles[0].goal and vehicles[1].goal" in msg and "1.5 m apart" in msg
    assert "start" not in msg


def test_precheck_two_starts_inside_the_paz(mission_data):
    d = mission_data()
    d["vehicles"][1]["start"] = [1.0, 0.5, 5.5]
    msg = error_of(d)
    assert "vehicles[0].start and vehicles[1].start: 'a' and 'b' are 1.22 m apart, inside each other's PAZ" in msg


def test_precheck_points_outside_the_geofence(mission_data):
    d = mission_data(geofence={"min": [0, -1, 0], "max": [10, 11, 20]})
    d["vehicles"][0]["via"] = [[5.0, -3.0, 5.0]]
    d["vehicles"][1]["goal"] = [10.0, 10.0, 25.0]
    msg = error_of(d)
    assert "vehicles[0].via[0]: [5, -3, 5] is outside the geofence" in msg and "y=-3 < -1" in msg
    assert "vehicles[1].goal: [10, 10, 25] is outside the geofence" in msg and "z=25 > 20" in msg


def test_tracking_tolerance_defaults_to_what_the_paz_leaves_and_must_fit_in_it(mission_data):
    m = mission_from_dict(mission_data())  # PAZ 3 m: plans 1.5 m apart, safe_distance 1 m
    assert m.tracking_tolerance == pytest.approx(0.25) and m.separation_margin == pytest.approx(1.5)
    m = mission_from_dict(mission_data(paz={"diameter": 7.0, "height": 6.0}, tracking_tolerance=1.0))
    assert m.tracking_tolerance == 1.0 and m.separation_margin == 3.0
    msg = error_of(mission_data(tracking_tolerance=0.5))
    assert "tracking_tolerance: 0.5 m needs plans 2 m apart" in msg and "paz.height >= 4 m" in msg and "at most 0.25 m" in msg
    # a PAZ that only holds the safe distance leaves no tolerance: planned fine, never flown (flyable.prepare_plan)
    assert mission_from_dict(mission_data(paz={"diameter": 2.0, "height": 2.0})).tracking_tolerance == 0.0
    assert "tracking_tolerance: Input should be greater than or equal to 0" in error_of(mission_data(tracking_tolerance=-1.0))


def test_precheck_safe_distance_must_fit_in_the_paz(mission_data):
    msg = error_of(mission_data(safe_distance=1.6))
    assert "safe_distance: 1.6 m is larger than the PAZ half-size" in msg


def test_planner_overrides_and_the_law_of_each_strategy(make_mission):
    m = make_mission()
    assert with_planner(m, strategy=None, seed=None) is m
    again = with_planner(m, strategy="oaat", seed=7, particles=None)
    assert (again.planner.strategy, again.planner.seed, again.planner.particles) == ("oaat", 7, m.planner.particles)
    assert [law_of(s) for s in ("tau-h", "tau-g", "tau-j", "oaat")] == ["tau-h", "tau-g", "tau-j", "tau-h"]
    with pytest.raises(ValueError, match="unknown strategy"):
        law_of("magic")
