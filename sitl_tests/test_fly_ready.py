"""``fly`` waits for readiness: vehicles still booting when it starts, a PX4 left in OFFBOARD by a landing."""

from __future__ import annotations

import io
import time

from flyhelp import FLY_SPEEDUP, SIM_TRACKING_LIMIT, plan_copy

from gcs_tau.flight.console import Console
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import fly
from gcs_tau.flight.log import read_events
from gcs_tau.flight.options import FlyOptions
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan

BOOT = 20.0
"""Sim s until the simulated vehicles are ready (fix, origin, position, pre-arm checks)."""


def entries(fleet):
    return {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in fleet.vehicles}


def test_fly_waits_for_booting_vehicles_and_says_for_what(sim_fleet, tmp_path):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan, {"uav2": "px4"}), speedup=FLY_SPEEDUP, ready_time=BOOT)
    out = io.StringIO()
    log = tmp_path / "log"
    r = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP, follow_vehicle_clock=True, max_tracking_error=SIM_TRACKING_LIMIT), log, plan_text=text,
            verdict=verdict, console=Console(out, every=0.5))
    assert r.status == "completed", r.reason
    ready = {e["vehicle"]: e["after_s"] for e in read_events(log) if e["event"] == "ready"}
    assert set(ready) == set(plan.trajectories)
    assert all(after * FLY_SPEEDUP >= 0.8 * BOOT for after in ready.values()), ready
    lines = out.getvalue()
    assert "[ready]" in lines and "EKF origin" in lines and "armable" in lines and "every vehicle ready after" in lines


def test_without_waiting_the_checks_say_what_is_missing(sim_fleet, tmp_path):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan), speedup=FLY_SPEEDUP, ready_time=10 * BOOT)
    r = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP, wait_ready=5.0, follow_vehicle_clock=True), tmp_path / "log",
            plan_text=text, verdict=verdict, console=Console(io.StringIO()))
    assert r.status == "refused"
    assert "pre-flight checks failed" in r.reason and "EKF origin not set" in r.reason and "armable: pre-arm checks fail" in r.reason
    assert [e for e in read_events(tmp_path / "log") if e["event"] == "not ready"]


def test_a_px4_vehicle_left_in_offboard_by_its_landing_flies_again(sim_fleet, tmp_path):
    """PX4 reports OFFBOARD again once disarmed after a landing commanded from it (1.15 SIH does):
    the next flight puts it in AUTO.LOITER, where it arms, instead of being refused."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    fleet = sim_fleet(spawns_for_plan(plan, "px4"), speedup=FLY_SPEEDUP)
    opts = FlyOptions(speedup=FLY_SPEEDUP, end_action="land", follow_vehicle_clock=True, max_tracking_error=SIM_TRACKING_LIMIT)
    first = fly(plan, entries(fleet), opts, tmp_path / "first", plan_text=text, verdict=verdict, console=Console(io.StringIO()))
    assert first.status == "completed", first.reason
    deadline = time.monotonic() + 10.0  # on the ground: disarmed COM_DISARM_LAND (2 s) later
    while any(v["armed"] for v in fleet.stats()["vehicles"]) and time.monotonic() < deadline:
        time.sleep(0.1)
    stats = fleet.stats()
    assert all(v["mode"] == "OFFBOARD" and not v["armed"] for v in stats["vehicles"]), stats["vehicles"]
    # they stand at their goals now, far from the plan's starts: the second flight only has to get past
    # arming (start tolerance opened), and then gives up climbing (a short climb timeout) and holds
    second = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP, start_tolerance=100.0, climb_timeout=3.0,
                                                  follow_vehicle_clock=True),
                 tmp_path / "second", plan_text=text, verdict=verdict, console=Console(io.StringIO()))
    events = read_events(tmp_path / "second")
    switched = [e["vehicle"] for e in events if e["event"] == "mode for arming"]
    assert sorted(switched) == sorted(plan.trajectories)
    names = [e["event"] for e in events]
    assert "armed" in names and "takeoff" in names and "arm refused" not in names
    assert second.status == "aborted" and second.reason.startswith("timeout: climb")
