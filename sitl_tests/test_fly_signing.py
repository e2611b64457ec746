"""MAVLink 2 signing: a signed flight works; a wrong key or an unsigned vehicle is refused before anything arms."""

from __future__ import annotations

import os

import pytest
from flyhelp import (
    FLY_SPEEDUP,
    PAPER5,
    assert_log_complete,
    event_names,
    fly_cli,
    plan_copy,
    sim_track,
    summary,
    target_args,
)

from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import fly
from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.mavlink.signing import signing_key_bytes
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan


@pytest.mark.parametrize("target", ["sim", "sitl"])
def test_signed_flight_works(target, tmp_path):
    log = tmp_path / "log"
    args = target_args(target)
    passphrase = "correct horse battery staple"
    if target == "sitl":
        passphrase = os.environ.get("GCS_TAU_SITL_SIGNING_KEY", "")
        if not passphrase:
            pytest.skip("GCS_TAU_SITL_SIGNING_KEY is not set: the passphrase the SITL vehicles sign with")
    key = tmp_path / "key.txt"
    key.write_text(passphrase + "\n")
    assert fly_cli("fly", str(PAPER5), *args, "--signing-key-file", str(key), "--yes", "--log", str(log)) == 0
    s = summary(log)
    assert s["status"] == "completed" and s["signing"] is True
    for vid, v in s["vehicles"].items():
        assert v["signing"]["good"] > 0 and v["signing"]["bad_signature"] == 0 and v["signing"]["unsigned"] == 0, vid
        assert v["position_error_at_arrival"] <= 0.5
    assert_log_complete(log, list(s["vehicles"]))
    # every packet in both directions of the tlog carries a valid signature with this key
    tl = mavutil.mavlink_connection(str(log / "uav1.tlog"))
    tl.setup_signing(signing_key_bytes(passphrase), sign_outgoing=False, initial_timestamp=0)
    n = signed = 0
    while (m := tl.recv_match()) is not None and n < 3000:
        if m.get_type() != "BAD_DATA":
            n += 1
            signed += bool(m.get_signed())
    tl.close()
    assert n > 100 and signed == n


def refused(sim_fleet, tmp_path, gcs_key, vehicle_key):
    """The plan flown with ``gcs_key`` against simulated vehicles signing with ``vehicle_key`` (None: not signing)."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    log = tmp_path / "log"
    fleet = sim_fleet(spawns_for_plan(plan), speedup=FLY_SPEEDUP, signing_key=vehicle_key, record_dir=str(log / "sim"))
    entries = {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in fleet.vehicles}
    r = fly(plan, entries, FlyOptions(speedup=FLY_SPEEDUP), log, signing_key=signing_key_bytes(gcs_key), plan_text=text, verdict=verdict,
            follow_vehicle_clock=True)
    fleet.close()  # the simulator writes its record of the vehicles' true state
    assert r.status == "refused" and r.exit_code == 1
    names = event_names(log)
    assert "arm" not in names and "armed" not in names and "takeoff" not in names
    for vid in plan.trajectories:
        assert sim_track(log, vid)["armed"].max() == 0, vid
    return summary(log)


def test_a_wrong_key_is_refused_before_anything_arms(sim_fleet, tmp_path):
    s = refused(sim_fleet, tmp_path, "fleet key", "another key")
    assert "wrong signing key" in s["reason"]
    assert all(v in s["reason"] for v in ("uav1", "uav5"))


def test_a_vehicle_without_signing_is_reported_not_flown_unsigned(sim_fleet, tmp_path):
    s = refused(sim_fleet, tmp_path, "fleet key", None)
    assert "signing is not set up on the vehicle" in s["reason"]
