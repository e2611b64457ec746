"""The --fleet file and the --connect / --autopilot options."""

from __future__ import annotations

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.flight.fleetfile import (
    FleetEntry,
    load_fleet,
    match_fleet,
    parse_autopilot_args,
    parse_connect_args,
    parse_drag_args,
    parse_fleet,
)


def test_short_and_long_forms(tmp_path):
    f = tmp_path / "fleet.yaml"
    f.write_text("vehicles:\n  uav1: udpin:0.0.0.0:14550\n  uav2: {connect: 'tcp:10.0.0.2:5760', autopilot: px4, sysid: 2}\n"
                 "  uav3: {connect: /dev/ttyUSB0, baud: 57600}\n")
    fleet = load_fleet(f)
    assert fleet["uav1"] == FleetEntry("uav1", "udpin:0.0.0.0:14550")
    assert fleet["uav2"] == FleetEntry("uav2", "tcp:10.0.0.2:5760", "px4", 2)
    assert fleet["uav3"].baud == 57600 and fleet["uav3"].autopilot is None


@pytest.mark.parametrize("data,path", [
    ({"vehicles": {"uav1": {"connect": "udpin:0.0.0.0:14550", "autopilto": "px4"}}}, "vehicles.uav1.autopilto"),
    ({"vehicles": {"uav1": {"connect": "udpin:0.0.0.0:14550", "autopilot": "inav"}}}, "vehicles.uav1.autopilot"),
    ({"vehicles": {"uav1": {"connect": "udpin:0.0.0.0"}}}, "vehicles.uav1.connect"),
    ({"vehicles": {"uav1": {"autopilot": "px4"}}}, "vehicles.uav1.connect"),
    ({"vehicles": {"uav1": {"connect": "udpin:0.0.0.0:1", "sysid": 0}}}, "vehicles.uav1.sysid"),
    ({"vehicle": {}}, "vehicle"),
    ({"vehicles": {}}, "vehicles"),
])
def test_errors_name_the_field_path(data, path):
    with pytest.raises(InputError) as err:
        parse_fleet(data, "fleet.yaml")
    assert f"fleet.yaml: {path}:" in str(err.value)


def test_two_vehicles_on_one_listening_connection_is_an_error():
    with pytest.raises(InputError, match="also used by vehicle uav1"):
        parse_fleet({"vehicles": {"uav1": "udpin:0.0.0.0:14550", "uav2": "udpin:0.0.0.0:14550"}})


def test_yaml_syntax_error_names_the_line(tmp_path):
    f = tmp_path / "fleet.yaml"
    f.write_text("vehicles:\n  uav1: [unclosed\n")
    with pytest.raises(InputError, match=r"line \d+"):
        load_fleet(f)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no such fleet file"):
        load_fleet(tmp_path / "nope.yaml")


def test_connect_arguments():
    fleet = parse_connect_args(["uav1=udpin:0.0.0.0:14550", "uav2=tcp:127.0.0.1:5760"])
    assert fleet["uav2"].connect == "tcp:127.0.0.1:5760"
    for bad in (["uav1"], ["=udpin:0.0.0.0:1"], ["uav1=udpin:0.0.0.0:1", "uav1=udpin:0.0.0.0:2"], ["uav1=bogus"]):
        with pytest.raises(InputError):
            parse_connect_args(bad)


def test_autopilot_arguments_all_and_per_vehicle():
    ids = ["uav1", "uav2", "uav3"]
    assert parse_autopilot_args(["px4"], ids) == {"uav1": "px4", "uav2": "px4", "uav3": "px4"}
    assert parse_autopilot_args(["uav2=px4", "ardupilot"], ids) == {"uav1": "ardupilot", "uav2": "px4", "uav3": "ardupilot"}
    assert parse_autopilot_args(None, ids) == {}
    with pytest.raises(InputError, match="no vehicle 'uav9'"):
        parse_autopilot_args(["uav9=px4"], ids)
    with pytest.raises(InputError, match="ardupilot or px4"):
        parse_autopilot_args(["inav"], ids)


def test_fleet_must_match_the_plan():
    fleet = parse_connect_args(["uav1=udpin:0.0.0.0:14550", "uav7=udpin:0.0.0.0:14551"])
    with pytest.raises(InputError) as err:
        match_fleet(fleet, ["uav1", "uav2"], "--connect")
    assert "no connection for plan vehicle(s) uav2" in str(err.value) and "uav7 not in the plan" in str(err.value)
    match_fleet(parse_connect_args(["uav1=udpin:0.0.0.0:1"]), ["uav1"], "--connect")


def test_drag_feed_forward_is_opt_in_per_vehicle_or_for_all(tmp_path):
    f = tmp_path / "fleet.yaml"
    f.write_text("vehicles:\n  px1: {connect: 'tcp:127.0.0.1:5760', drag_feed_forward: 1.0}\n  ac1: tcp:127.0.0.1:5770\n")
    fleet = load_fleet(f)
    assert fleet["px1"].drag == 1.0 and fleet["ac1"].drag == 0.0  # nothing fed forward unless asked
    assert parse_drag_args(["px1=0.5"], ["px1", "ac1"]) == {"px1": 0.5}
    assert parse_drag_args(["px1=0.5", "2"], ["px1", "ac1"]) == {"px1": 0.5, "ac1": 2.0}
    for bad in (["-1"], ["px1=far"], ["=1"], ["px1=inf"]):
        with pytest.raises(InputError, match="--drag-feed-forward"):
            parse_drag_args(bad, ["px1"])
    with pytest.raises(InputError, match="no vehicle 'px9'"):
        parse_drag_args(["px9=1"], ["px1"])
    f.write_text("vehicles:\n  px1: {connect: 'tcp:127.0.0.1:5760', drag_feed_forward: -1}\n")
    with pytest.raises(InputError, match=r"vehicles\.px1\.drag_feed_forward"):
        load_fleet(f)
