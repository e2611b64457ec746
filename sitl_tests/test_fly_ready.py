"""``fly`` waits for readiness: vehicles still booting when it starts, a PX4 fleet still disarming after its landing.
The fleets are the tests' own, lock-stepped to the flights as ``fly --sim``'s (``lockstep=True`` on both sides): they fly
at the mission's own tracking tolerance."""

from __future__ import annotations

import io
import time

from flyhelp import FLY_SPEEDUP, plan_copy

from gcs_tau.flight.console import Console
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import fly
from gcs_tau.flight.log import read_events
from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan

BOOT = 20.0
"""Sim s until the simulated vehicles are ready (fix, origin, position, pre-arm checks)."""
DISARM_LAND = 20.0
"""Sim s from touchdown to PX4's disarm (COM_DISARM_LAND, 2 s by default): long enough that a `fly`
started right after the last one ended finds the vehicles still armed (10 s was not, once, beside
the real stacks and another simulated flight)."""


def entries(fleet):
    return {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in fleet.vehicles}


def test_fly_waits_for_booting_vehicles_and_says_for_what(sim_fleet, tmp_path):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan, {"uav2": "px4"}), speedup=FLY_SPEEDUP, ready_time=BOOT, lockstep=True)
    out = io.StringIO()
    log = tmp_path / "log"
    r = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP), log, plan_text=text,
            verdict=verdict, console=Console(out, every=0.5), follow_vehicle_clock=True, lockstep=True)
    assert r.status == "completed", r.reason
    assert r.summary["tracking_limit"] == 0.25  # the mission's own tracking_tolerance
    ready = {e["vehicle"]: e["after_s"] for e in read_events(log) if e["event"] == "ready"}
    assert set(ready) == set(plan.trajectories)
    assert all(after * FLY_SPEEDUP >= 0.8 * BOOT for after in ready.values()), ready
    lines = out.getvalue()
    assert "[ready]" in lines and "EKF origin" in lines and "armable" in lines and "every vehicle ready after" in lines


def test_without_waiting_the_checks_say_what_is_missing(sim_fleet, tmp_path):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan), speedup=FLY_SPEEDUP, ready_time=10 * BOOT, lockstep=True)
    r = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP, wait_ready=5.0), tmp_path / "log",
            plan_text=text, verdict=verdict, console=Console(io.StringIO()), follow_vehicle_clock=True, lockstep=True)
    assert r.status == "refused"
    assert "pre-flight checks failed" in r.reason and "EKF origin not set" in r.reason and "armable: pre-arm checks fail" in r.reason
    assert [e for e in read_events(tmp_path / "log") if e["event"] == "not ready"]


def _set_param(url: str, sysid: int, name: str, value: float) -> None:
    """PARAM_SET one REAL32 parameter of a simulated vehicle and wait for its PARAM_VALUE."""
    conn = mavutil.mavlink_connection(url, source_system=250, source_component=190, autoreconnect=False)
    try:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            conn.mav.param_set_send(sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m is not None and str(m.param_id).rstrip("\x00") == name and abs(m.param_value - value) < 1e-6:
                return
        raise AssertionError(f"{url}: {name} not set")
    finally:
        conn.close()


def test_a_px4_fleet_flies_again_at_once_after_its_landing(sim_fleet, tmp_path):
    """`fly` ends once every vehicle reports it is on the ground; PX4 disarms COM_DISARM_LAND later
    and then reports OFFBOARD again (1.15 SIH does, after a landing commanded from it). A `fly`
    started at once waits for the disarm ("disarmed"), puts each vehicle in AUTO.LOITER, where it
    arms, and flies: neither "armed already" nor "pre-arm checks fail"."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan, "px4"), speedup=FLY_SPEEDUP, lockstep=True)
    for v in fleet.vehicles:
        _set_param(v.connection, v.sysid, "COM_DISARM_LAND", DISARM_LAND)
    opts = FlyOptions(speedup=FLY_SPEEDUP, end_action="land")
    first = fly(plan, entries(fleet), opts, tmp_path / "first", plan_text=text, verdict=verdict, console=Console(io.StringIO()),
                follow_vehicle_clock=True, lockstep=True)
    assert first.status == "completed", first.reason
    assert first.summary["tracking_limit"] == 0.25
    assert all(v["armed"] for v in fleet.stats()["vehicles"])  # on the ground, disarming DISARM_LAND s later
    # they stand at their goals now, far from the plan's starts: the second flight only has to get past
    # arming (start tolerance opened), and then gives up climbing (a short climb timeout) and holds
    out = io.StringIO()
    second = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP, start_tolerance=100.0, climb_timeout=3.0),
                 tmp_path / "second", plan_text=text, verdict=verdict, console=Console(out, every=0.2), follow_vehicle_clock=True,
                 lockstep=True)
    assert any(line.startswith("[ready]") and "disarmed" in line for line in out.getvalue().splitlines()), out.getvalue()
    events = read_events(tmp_path / "second")
    ready = {e["vehicle"]: e["after_s"] for e in events if e["event"] == "ready"}
    assert set(ready) == set(plan.trajectories), ready
    switched = {e["vehicle"]: e["mode"] for e in events if e["event"] == "mode for arming"}
    assert switched == dict.fromkeys(plan.trajectories, "OFFBOARD")
    names = [e["event"] for e in events]
    assert "armed" in names and "takeoff" in names and "arm refused" not in names
    assert second.status == "aborted" and second.reason.startswith("timeout: climb")
