"""Plan files: exact round trip, integrity hashes, precise errors, atomic and reproducible bytes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.core.missionfile import load_mission
from gcs_tau.planning.planfile import (
    integrity_problems,
    load_plan,
    mission_problems,
    plan_to_dict,
    read_plan_file,
    save_plan,
    sha256_of,
)
from gcs_tau.planning.planner import plan_mission

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def integrity_of(path: Path) -> list[str]:
    _, data = read_plan_file(path)
    return integrity_problems(data, str(path))


@pytest.fixture(scope="module")
def plan():
    return plan_mission(load_mission(MISSIONS / "paper-5uav.yaml"), iterations=40)


def test_round_trip_rebuilds_bit_identical_trajectories(plan, tmp_path):
    path = tmp_path / "p.json"
    save_plan(plan, path)
    back = load_plan(path)
    assert back.mission == plan.mission and back.strategy == plan.strategy and back.seed == plan.seed
    assert back.solved == plan.solved and back.stage == plan.stage
    assert list(back.trajectories) == list(plan.trajectories)
    t = np.linspace(-1.0, plan.mission.arrival_time + 1.0, 777)
    for vid, tr in plan.trajectories.items():
        assert back.trajectories[vid] == tr
        for x, y in zip(back.trajectories[vid].state(t), tr.state(t), strict=True):
            assert np.array_equal(x, y)
    assert integrity_of(path) == []
    # saving the loaded plan again gives the same bytes
    path2 = tmp_path / "q.json"
    save_plan(back, path2)
    assert path2.read_bytes() == path.read_bytes()


def test_document_layout(plan):
    doc = plan_to_dict(plan)
    assert doc["format"] == "gcs-tau-plan" and doc["version"] == 1
    assert doc["mission_sha256"] == sha256_of(doc["mission"])
    seg = doc["vehicles"][0]["segments"][0]
    assert set(seg) == {"law", "t0", "duration", "start", "goal", "k"}
    last = doc["vehicles"][0]["segments"][-1]
    assert last["t0"] + last["duration"] == plan.mission.arrival_time
    met = doc["metrics"]
    for key in ("min_separation", "length", "peak_velocity", "peak_acceleration", "iterations", "global_cost_history"):
        assert key in met
    assert set(met["min_separation"]) == {"value", "t", "pair"}
    assert "wall_time_s" not in met  # run facts, not plan facts: keeps the file reproducible
    assert "wall_time_s" in plan_to_dict(plan, include_timings=True)["metrics"]


def test_edited_mission_or_plan_is_detected(plan, tmp_path):
    path = tmp_path / "p.json"
    save_plan(plan, path)
    doc = json.loads(path.read_text())
    doc["mission"]["limits"]["vmax"] = 9.0
    path.write_text(json.dumps(doc))
    probs = integrity_of(path)
    assert any("mission_sha256" in p and "mission was edited" in p for p in probs)
    doc = plan_to_dict(plan)
    doc["vehicles"][1]["segments"][0]["k"][0] = 0.5
    (tmp_path / "e.json").write_text(json.dumps(doc))
    probs = integrity_of(tmp_path / "e.json")
    assert probs == [f"{tmp_path / 'e.json'}: plan_sha256 does not match the file: the plan was edited after planning"]
    # re-indenting is not an edit
    (tmp_path / "r.json").write_text(json.dumps(plan_to_dict(plan), indent=4))
    assert integrity_of(tmp_path / "r.json") == []


def test_mission_problems_compares_with_a_mission_file(plan):
    assert mission_problems(plan, plan.mission) == []
    other = replace(plan.mission, arrival_time=41.0)
    (msg,) = mission_problems(plan, other)
    assert "arrival_time" in msg
    # planner settings (e.g. a --seed override) say how the plan was searched, not what to fly
    reseeded = replace(plan.mission, planner=replace(plan.mission.planner, seed=99, strategy="oaat"))
    assert mission_problems(plan, reseeded) == []


@pytest.mark.parametrize(
    "edit,expected",
    [
        (lambda d: d.pop("format"), "format: required field is missing"),
        (lambda d: d.update(format="other"), "format: expected 'gcs-tau-plan'"),
        (lambda d: d.update(version=7), "version: this gcs-tau reads plan versions 1, 2, the file has 7"),
        (lambda d: d["vehicles"][0]["segments"][0].update(k=[0.5, 2.0, 0.5]), "vehicles[0].segments[0]: tau-h: coupling"),
        (lambda d: d["vehicles"][1]["segments"][0].update(start=[1, 2]), "vehicles[1].segments[0].start: expected 3"),
        (lambda d: d["vehicles"][0]["segments"][0].update(duration="x"), "vehicles[0].segments[0].duration: expected a number"),
        (lambda d: d["vehicles"][0]["segments"][1].update(t0=3.0), "vehicles[0].segments: segment 1 starts at t=3"),
        (lambda d: d["vehicles"][0]["segments"][0].update(speed=1), "vehicles[0].segments[0]: unknown key(s) speed"),
        (lambda d: d["vehicles"][2].update(id="uav1"), "vehicles[2].id: duplicate vehicle id 'uav1'"),
        (lambda d: d["mission"]["vehicles"][0].update(goal=[1, 2]), "mission: invalid mission"),
        (lambda d: d.update(stage="magic"), "stage: expected global, cr-dst or cr-iiw"),
        (lambda d: d.update(solved="yes"), "solved: expected true or false"),
        (lambda d: d.update(seed=-1), "seed: expected an integer 0 to 9223372036854775807, got -1"),
        (lambda d: d.update(seed=2**63), "seed: expected an integer 0 to 9223372036854775807, got 9223372036854775808"),
    ],
)
def test_malformed_plans_name_the_field(plan, tmp_path, edit, expected):
    assert expected in load_error(plan, edit, tmp_path)


def test_a_plan_of_the_largest_seed_loads_and_verifies(plan, tmp_path):
    """Any seed ``--seed`` and the mission accept (up to 2**63 - 1) gives a plan file ``check`` and ``fly`` read."""
    p = tmp_path / "p.json"
    save_plan(replace(plan, seed=2**63 - 1), p)
    assert load_plan(p).seed == 2**63 - 1 and integrity_of(p) == []


def load_error(plan, edit, tmp_path) -> str:
    """The InputError message of loading ``plan``'s document after ``edit``."""
    doc = json.loads(json.dumps(plan_to_dict(plan)))
    edit(doc)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        load_plan(p)
    return str(exc.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such plan file"):
        load_plan(tmp_path / "nope.json")
    (tmp_path / "x.json").write_text('{"format": "gcs-tau-plan",\n "version": 1,,}')
    with pytest.raises(InputError, match="not valid JSON at line 2"):
        load_plan(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        load_plan(tmp_path / "y.json")
    # Python's JSON parser reads NaN and Infinity; a plan file is JSON, whose numbers are finite
    (tmp_path / "n.json").write_text('{"format": "gcs-tau-plan", "seed": NaN}')
    with pytest.raises(InputError, match="NaN is not a JSON number"):
        read_plan_file(tmp_path / "n.json")


def test_save_is_atomic_and_leaves_no_temp_files(plan, tmp_path):
    path = tmp_path / "sub" / "p.json"
    save_plan(plan, path)
    save_plan(plan, path)
    assert sorted(x.name for x in path.parent.iterdir()) == ["p.json"]


# --------------------------------------------------------------------------- version 2 (via_mode) and version 1 files

V1_FILE = Path(__file__).resolve().parent / "data" / "plan-v1-paper-5uav.json"


@pytest.fixture(scope="module")
def pass_plan():
    from gcs_tau.core.mission import with_arrival_time, with_via_mode

    m = with_arrival_time(with_via_mode(load_mission(MISSIONS / "paper-5uav.yaml"), "pass"), 12.0)
    return plan_mission(m, iterations=60)


def test_a_pass_plan_is_version_2_and_round_trips_bit_identically(pass_plan, tmp_path):
    assert pass_plan.solved
    doc = plan_to_dict(pass_plan)
    assert doc["version"] == 2 and doc["mission"]["via_mode"] == "pass"
    assert [v["via_mode"] for v in doc["vehicles"]] == ["pass"] * 5
    assert list(doc["vehicles"][0]) == ["id", "via_mode", "segments"]
    seg0, seg1 = doc["vehicles"][0]["segments"]
    assert seg1["t0"] < seg0["t0"] + seg0["duration"]  # the legs overlap
    path = tmp_path / "p.json"
    save_plan(pass_plan, path)
    back = load_plan(path)
    t = np.linspace(-1.0, 13.0, 999)
    for vid, tr in pass_plan.trajectories.items():
        assert back.trajectories[vid] == tr and back.trajectories[vid].via_mode == "pass"
        for x, y in zip(back.trajectories[vid].state(t), tr.state(t), strict=True):
            assert np.array_equal(x, y)
    save_plan(back, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()
    assert integrity_of(path) == []


def test_a_version_1_file_loads_verifies_and_saves_byte_for_byte(tmp_path):
    """tests/data/plan-v1-paper-5uav.json was written by gcs-tau before plan version 2."""
    from gcs_tau.planning.verify import verify_plan

    plan = load_plan(V1_FILE)
    assert integrity_of(V1_FILE) == []
    assert all(tr.via_mode == "stop" for tr in plan.trajectories.values())
    assert verify_plan(plan).ok
    save_plan(plan, tmp_path / "re.json")
    assert (tmp_path / "re.json").read_bytes() == V1_FILE.read_bytes()
    # the chain: every segment's own state, at rest at every joint
    for tr in plan.trajectories.values():
        for s in tr.segments:
            t = np.linspace(s.t0, s.t1, 101)[:-1]
            for x, y in zip(tr.state(t), s.state(t), strict=True):
                assert np.array_equal(x, y)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d["vehicles"][0].pop("via_mode"), "vehicles[0].via_mode: required field is missing"),
        (lambda d: d["vehicles"][0].update(via_mode="glide"), "vehicles[0].via_mode: expected one of stop, pass"),
        (lambda d: d["vehicles"][1].update(speed=1), "vehicles[1]: unknown key(s) speed (plan version 2)"),
        (lambda d: d.update(version=1), "vehicles[0]: unknown key(s) via_mode (plan version 1)"),
        (lambda d: d["vehicles"][0]["segments"][1].update(duration=0.5), "vehicles[0].segments: segment 1 ends at"),
        (lambda d: d["mission"].update(arrival_time="auto"), "mission.arrival_time: a plan's mission holds the arrival"),
    ],
)
def test_malformed_version_2_plans_name_the_field(pass_plan, tmp_path, edit, expected):
    assert expected in load_error(pass_plan, edit, tmp_path)


def test_an_auto_mission_file_matches_the_plan_whatever_time_was_chosen(tmp_path):
    from dataclasses import replace

    from gcs_tau.core.mission import with_via_mode

    plan = load_plan(V1_FILE)
    auto = replace(plan.mission, arrival_time=float("inf"), arrival_slack=1.1)
    assert mission_problems(plan, auto) == []
    assert mission_problems(plan, with_via_mode(auto, "pass")) == [
        "the mission differs from the one the plan was made for (fields: via_mode)"
    ]
    assert mission_problems(plan, replace(plan.mission, arrival_time=12.0)) == [
        "the mission differs from the one the plan was made for (fields: arrival_time)"
    ]


@pytest.mark.parametrize("which", ["v1", "v2"])
def test_an_edited_plan_of_either_version_is_refused_as_edited(which, pass_plan, tmp_path):
    """fly/replay/export judge the hashes of a version-1 or -2 plan before reading it: an edit
    that also breaks the trajectory is refused as an edit (exit 1), not as bad input."""
    from gcs_tau.planning.flyable import FlightRefused, prepare_plan

    doc = json.loads(V1_FILE.read_text()) if which == "v1" else plan_to_dict(pass_plan)
    doc["vehicles"][0]["segments"][0]["goal"][0] += 0.5  # no longer where the next leg starts
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FlightRefused, match="plan_sha256 does not match the file: the plan was edited"):
        prepare_plan(path)
