"""Mission YAML: validation with field paths and lines, unknown keys, every pre-check."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import load_mission, mission_from_dict, mission_to_dict
from gcs_tau.planning.planner import plan_mission
from gcs_tau.planning.timing import precheck_timing

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def base(**over):
    d = {
        "name": "t",
        "arrival_time": 20.0,
        "limits": {"vmax": 5.0, "amax": 2.0},
        "paz": {"diameter": 3.0, "height": 3.0},
        "safe_distance": 1.0,
        "vehicles": [
            {"id": "a", "start": [0.0, 0.0, 5.0], "goal": [10.0, 0.0, 5.0]},
            {"id": "b", "start": [0.0, 10.0, 5.0], "goal": [10.0, 10.0, 5.0]},
        ],
    }
    d.update(over)
    return d


def error_of(data, source="m.yaml") -> str:
    with pytest.raises(InputError) as exc:
        mission_from_dict(data, source)
    return str(exc.value)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", ["paper-5uav.yaml", "swap-8uav.yaml", "arrival-10uav.yaml"])
def test_example_missions_load(name):
    m = load_mission(MISSIONS / name)
    assert isinstance(m, Mission)
    assert m.origin is not None and m.geofence is not None
    assert len(m.vehicles) == {"paper-5uav.yaml": 5, "swap-8uav.yaml": 8, "arrival-10uav.yaml": 10}[name]


def test_paper_mission_goes_through_formation_slots_around_m():
    m = load_mission(MISSIONS / "paper-5uav.yaml")
    slots = [v.via[0] for v in m.vehicles]
    assert all(len(v.via) == 1 for v in m.vehicles)
    import numpy as np

    centre = np.mean(slots, axis=0)
    assert np.allclose(centre, (15.0, 15.0, 15.0), atol=0.05)
    assert np.allclose(np.linalg.norm(np.subtract(slots, centre), axis=1), 4.0, atol=0.05)


def test_defaults_and_round_trip():
    m = mission_from_dict(base())
    assert m.frame == "enu" and m.origin is None and m.geofence is None
    assert (m.planner.strategy, m.planner.particles, m.planner.iterations, m.planner.seed) == ("tau-h", 40, 150, 0)
    assert m.vehicles[0].via == ()
    assert mission_from_dict(mission_to_dict(m)) == m
    m2 = load_mission(MISSIONS / "paper-5uav.yaml")
    assert mission_from_dict(mission_to_dict(m2)) == m2


def test_unknown_keys_are_errors_with_path_and_line(tmp_path):
    text = (MISSIONS / "paper-5uav.yaml").read_text().replace("planner: {strategy", "planner: {stratgy")
    text = text.replace("  - id: uav3\n", "  - id: uav3\n    speed: 3\n")
    with pytest.raises(InputError) as exc:
        load_mission(write(tmp_path, text))
    msg = str(exc.value)
    assert "planner.stratgy: unknown key" in msg
    assert "vehicles[2].speed: unknown key" in msg
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "speed: 3" in t)
    assert f"line {line}: vehicles[2].speed" in msg


def test_wrong_shapes_and_types_name_the_field():
    d = base()
    d["vehicles"][1]["goal"] = [1.0, 2.0]
    d["vehicles"][0]["start"] = [0.0, "x", 5.0]
    d["limits"] = {"vmax": -1.0, "amax": 2.0}
    d["arrival_time"] = True
    msg = error_of(d)
    assert "vehicles[1].goal: expected a point of 3 numbers [x, y, z], got 2 values" in msg
    assert "vehicles[0].start[1]: expected a number, got 'x'" in msg
    assert "limits.vmax" in msg and "greater than 0" in msg
    assert "arrival_time: expected a number, got True" in msg


def test_missing_fields_and_bad_values():
    d = base()
    del d["paz"]
    d["frame"] = "xyz"
    d["planner"] = {"strategy": "magic"}
    d["origin"] = {"lat": 95.0, "lon": 0.0, "alt": 0.0}
    d["vehicles"][0]["goal"] = [1.0, 2.0, float("nan")]
    msg = error_of(d)
    assert "paz: required field is missing" in msg
    assert "frame:" in msg and "'enu'" in msg
    assert "planner.strategy:" in msg and "oaat" in msg
    assert "origin.lat:" in msg and "90" in msg
    assert "vehicles[0].goal[2]:" in msg and "finite" in msg


def test_geofence_must_be_ordered():
    msg = error_of(base(geofence={"min": [0, 0, 0], "max": [10, 0, 10]}))
    assert "geofence:" in msg and "on y" in msg


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = write(tmp_path, "name: t\narrival_time: 20\nvehicles: [a, b\nlimits: {}\n")
    with pytest.raises(InputError) as exc:
        load_mission(p)
    assert "YAML syntax error at line" in str(exc.value)


def test_duplicate_yaml_keys_are_errors(tmp_path):
    p = write(tmp_path, "name: t\narrival_time: 20\narrival_time: 30\n")
    with pytest.raises(InputError) as exc:
        load_mission(p)
    msg = str(exc.value)
    assert "duplicate key 'arrival_time'" in msg and "line 3" in msg and "first at line 2" in msg


def test_empty_missing_and_non_mapping_files(tmp_path):
    with pytest.raises(InputError, match="no such mission file"):
        load_mission(tmp_path / "nope.yaml")
    with pytest.raises(InputError, match="empty"):
        load_mission(write(tmp_path, ""))
    with pytest.raises(InputError, match="mapping"):
        load_mission(write(tmp_path, "- 1\n- 2\n"))


def test_precheck_duplicate_ids():
    d = base()
    d["vehicles"][1]["id"] = "a"
    assert "vehicles[1].id: duplicate id 'a' (already used by vehicles[0].id)" in error_of(d)


def test_precheck_starts_and_goals_inside_the_paz_use_the_ellipsoid():
    # D = 4 (horizontal radius 2), L = 2 (vertical half-height 1): Eq. 13 is anisotropic
    d = base(paz={"diameter": 4.0, "height": 2.0})
    d["vehicles"][1]["start"] = [0.0, 0.0, 6.5]  # 1.5 m above: outside (1.5 > L/2)
    d["vehicles"][1]["goal"] = [11.5, 0.0, 5.0]  # 1.5 m aside: inside (1.5 < D/2)
    msg = error_of(d)
    assert "vehicles[0].goal and vehicles[1].goal" in msg and "1.5 m apart" in msg
    assert "start" not in msg


def test_precheck_two_starts_inside_the_paz():
    d = base()
    d["vehicles"][1]["start"] = [1.0, 0.5, 5.5]
    msg = error_of(d)
    assert "vehicles[0].start and vehicles[1].start: 'a' and 'b' are 1.22 m apart, inside each other's PAZ" in msg


def test_precheck_points_outside_the_geofence():
    d = base(geofence={"min": [0, -1, 0], "max": [10, 11, 20]})
    d["vehicles"][0]["via"] = [[5.0, -3.0, 5.0]]
    d["vehicles"][1]["goal"] = [10.0, 10.0, 25.0]
    msg = error_of(d)
    assert "vehicles[0].via[0]: [5, -3, 5] is outside the geofence" in msg and "y=-3 < -1" in msg
    assert "vehicles[1].goal: [10, 10, 25] is outside the geofence" in msg and "z=25 > 20" in msg


def test_precheck_safe_distance_must_fit_in_the_paz():
    msg = error_of(base(safe_distance=1.6))
    assert "safe_distance: 1.6 m is larger than the PAZ half-size" in msg


def test_precheck_arrival_time_too_short():
    # 40 m in 10 s: tau-H needs peak speed >= 2 * 40 / 10 = 8 m/s on the straight line (> vmax 5)
    m = mission_from_dict(base(arrival_time=10.0, vehicles=[{"id": "a", "start": [0, 0, 0], "goal": [40, 0, 0]}]))
    with pytest.raises(InputError) as exc:
        plan_mission(m)
    msg = str(exc.value)
    assert "vehicles[0] ('a'): arrival_time 10 s is too short" in msg and "vmax=5" in msg
    # a route through a via point stops there: two legs of 15 m need 2 x 6.9 s (amax-bound), one leg of 30 m only 12 s
    m2 = mission_from_dict(
        base(arrival_time=13.0, vehicles=[{"id": "a", "start": [0, 0, 0], "via": [[15, 0, 0]], "goal": [30, 0, 0]}])
    )
    precheck_timing(mission_from_dict(base(arrival_time=13.0, vehicles=[{"id": "a", "start": [0, 0, 0], "goal": [30, 0, 0]}])), "tau-h")
    with pytest.raises(InputError, match="start -> via"):
        precheck_timing(m2, "tau-h")


def test_precheck_timing_passes_when_feasible():
    precheck_timing(mission_from_dict(base()), "tau-h")
    precheck_timing(mission_from_dict(base()), "oaat")
