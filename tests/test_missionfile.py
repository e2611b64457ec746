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
