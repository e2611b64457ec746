"""The mission file: YAML validated with field paths and lines, unknown keys, duplicate keys, round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import load_mission, mission_from_dict, mission_to_dict

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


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
    centre = np.mean(slots, axis=0)
    assert np.allclose(centre, (15.0, 15.0, 15.0), atol=0.05)
    assert np.allclose(np.linalg.norm(np.subtract(slots, centre), axis=1), 4.0, atol=0.05)


def test_defaults_and_round_trip(mission_data):
    m = mission_from_dict(mission_data())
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


def test_wrong_shapes_and_types_name_the_field(mission_data):
    d = mission_data()
    d["vehicles"][1]["goal"] = [1.0, 2.0]
    d["vehicles"][0]["start"] = [0.0, "x", 5.0]
    d["limits"] = {"vmax": -1.0, "amax": 2.0}
    d["arrival_time"] = True
    msg = error_of(d)
    assert "vehicles[1].goal: expected a point of 3 numbers [x, y, z], got 2 values" in msg
    assert "vehicles[0].start[1]: expected a number, got 'x'" in msg
    assert "limits.vmax" in msg and "greater than 0" in msg
    assert "arrival_time: expected a time in s > 0, or auto (the planner chooses the shortest verified time) (got True)" in msg


def test_missing_fields_and_bad_values(mission_data):
    d = mission_data()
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


def test_geofence_must_be_ordered(mission_data):
    msg = error_of(mission_data(geofence={"min": [0, 0, 0], "max": [10, 0, 10]}))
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


# --------------------------------------------------------------------------- via_mode, via_tolerance, arrival_time: auto

PASS_YAML = """\
name: p
arrival_time: auto
arrival_slack: 1.05
via_mode: pass
via_tolerance: 0.5
limits: {vmax: 5.0, amax: 2.0}
paz: {diameter: 3.0, height: 3.0}
safe_distance: 1.0
vehicles:
  - {id: a, start: [0, 0, 5], via: [[5, 5, 5]], goal: [10, 0, 5]}
  - {id: b, start: [0, 10, 5], via: [[5, 15, 5]], goal: [10, 10, 5], via_mode: stop}
"""


def test_pass_and_auto_fields_load_and_round_trip(tmp_path):
    m = load_mission(write(tmp_path, PASS_YAML))
    assert m.auto_arrival and m.arrival_time == float("inf") and m.arrival_slack == 1.05
    assert (m.via_mode, m.via_tolerance) == ("pass", 0.5)
    assert [v.via_mode for v in m.vehicles] == ["pass", "stop"]  # resolved: the mission's unless overridden
    d = mission_to_dict(m)
    assert (d["arrival_time"], d["arrival_slack"], d["via_mode"], d["via_tolerance"]) == ("auto", 1.05, "pass", 0.5)
    assert "via_mode" not in d["vehicles"][0] and d["vehicles"][1]["via_mode"] == "stop"
    assert mission_from_dict(d) == m
    plain = load_mission(write(tmp_path, PASS_YAML.replace("arrival_slack: 1.05\n", "")))
    assert plain.arrival_slack == 1.1  # the default slack


def test_new_fields_are_left_out_at_their_defaults(mission_data):
    """So a mission that does not use them gives the same data, and plan files, as before they existed."""
    d = mission_to_dict(mission_from_dict(mission_data(via_mode="stop", via_tolerance=1.0)))
    assert list(d) == ["name", "frame", "origin", "arrival_time", "limits", "paz", "safe_distance", "geofence",
                       "planner", "vehicles"]
    assert all(set(v) == {"id", "start", "via", "goal"} for v in d["vehicles"])


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("arrival_time: auto\narrival_slack: 1.05\n", "arrival_time: 12.0\narrival_slack: 1.05\n",
         "line 3: arrival_slack: only with arrival_time: auto (arrival_time is 12.0)"),
        ("arrival_time: auto\n", "arrival_time: soon\n",
         "line 2: arrival_time: expected a time in s > 0, or auto (the planner chooses the shortest verified time) "
         "(got 'soon')"),
        ("arrival_slack: 1.05\n", "arrival_slack: 0.9\n", "line 3: arrival_slack: Input should be greater than or equal to 1"),
        ("via_mode: pass\n", "via_mode: glide\n", "line 4: via_mode: Input should be 'stop' or 'pass' (got 'glide')"),
        ("via_tolerance: 0.5\n", "via_tolerance: 0\n", "line 5: via_tolerance: Input should be greater than 0"),
        ("via_mode: stop}", "via_mode: halt}", "line 11: vehicles[1].via_mode: Input should be 'stop' or 'pass'"),
        ("via_tolerance: 0.5\n", "via_tolerence: 0.5\n", "line 5: via_tolerence: unknown key"),
        ("via_mode: stop}", "via_mod: stop}", "line 11: vehicles[1].via_mod: unknown key"),
    ],
)
def test_errors_in_the_new_fields_name_the_field_and_line(tmp_path, old, new, expected):
    assert old in PASS_YAML
    with pytest.raises(InputError) as exc:
        load_mission(write(tmp_path, PASS_YAML.replace(old, new)))
    assert expected in str(exc.value)
