"""A hold before the start that cannot pass is called early and explained (gcs_tau.flight.holdwatch): a calibrated
simulated PX4 fleet, whose position estimate wanders as PX4 1.15 SIH's with PX4's defaults (0.3-0.5 m), on
paper-5uav (tracking_tolerance 0.25 m: a 0.125 m hold limit). Fleets that hold are not called: every other
flight of the suite passes its hold."""

from __future__ import annotations

import io

import numpy as np
from flyhelp import FLY_SPEEDUP, event_names, plan_copy, sim_track

from gcs_tau.flight.console import Console
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import fly
from gcs_tau.flight.holdwatch import CONVERGE_GRACE, HOLD_WINDOW
from gcs_tau.flight.log import read_events
from gcs_tau.flight.options import FlyOptions
from gcs_tau.flight.phases.climb import CLIMBED_WITHIN
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan

CLOCK_SLACK = 0.25  # s: 11.98 s from OFFBOARD to the hold seen on CI for a 12 s grace + window


def entries(fleet):
    return {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in fleet.vehicles}


def test_a_px4_fleet_whose_estimate_wanders_is_called_within_20_s_of_its_start_altitude_and_told_what_to_do(sim_fleet, tmp_path):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    assert plan.mission.tracking_tolerance == 0.25
    log = tmp_path / "log"
    fleet = sim_fleet(spawns_for_plan(plan, "px4"), speedup=FLY_SPEEDUP, calibrated=True, record_dir=str(log / "sim"))
    out = io.StringIO()
    r = fly(plan, entries(fleet), FlyOptions(speedup=FLY_SPEEDUP), log, plan_text=text, verdict=verdict, follow_vehicle_clock=True,
            console=Console(out))
    fleet.close()  # the simulator writes its record as it stops
    assert r.status == "aborted" and r.exit_code == 1
    called = next(e for e in read_events(log) if e["event"] == "hold cannot pass")
    figures = called["figures"]
    assert figures and all(f["median_m"] > 0.125 and f["longest_within_s"] < 1.0 for f in figures.values()), figures
    # the reason: each vehicle called with its error, the limit and where it comes from, both remedies
    reason = r.reason
    assert reason.startswith(", ".join(figures) + " cannot hold still"), reason
    for vid, f in {**figures, **called["outside"]}.items():  # the vehicles called, and those outside the limit too (not called yet)
        assert f"{vid} {f['median_m']:.2f} m (median; at best {f['min_m']:.2f} m" in reason
    assert "the hold limit is 0.125 m (half the mission's tracking_tolerance 0.25 m)" in reason
    assert "`gcs-tau tune --profile px4-sih`" in reason and "a larger tracking_tolerance" in reason and "PAZ large enough" in reason
    assert f"ABORT: {reason}" in out.getvalue()
    assert "mission start" not in event_names(log)
    # called within 20 vehicle s of the fleet's reaching its start altitude (the simulator's clock), not before its window
    for vid in figures:
        start_alt = plan.mission.origin.alt + float(plan.trajectories[vid].start[2])
        tr = sim_track(log, vid)
        up = tr["t"][np.abs(tr["alt"] - start_alt) <= CLIMBED_WITHIN][0]
        offboard = tr["t"][tr["mode"] == "OFFBOARD"][0]
        held = tr["t"][(tr["mode"] == "LOITER") & (tr["t"] > offboard)][0]  # the abort's hold
        # the watch runs on the ground station's estimate of the vehicle clock (TIMESYNC), within CLOCK_SLACK of the record
        assert held - offboard >= CONVERGE_GRACE + HOLD_WINDOW - CLOCK_SLACK and held - up <= 20.0, (vid, up, offboard, held)
    for vid, v in r.summary["vehicles"].items():
        assert v["abort_action"]["confirmed"] and v["abort_action"]["mode"] == "LOITER", vid

