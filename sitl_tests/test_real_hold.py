"""Real PX4 1.15 SIH with PX4's defaults cannot hold within a 0.125 m hold limit: the hold is called early
and explained (issue 26's case: three of them on a mission with a 3 m PAZ, tracking_tolerance 0.25 m)."""

from __future__ import annotations

import pytest
from flyhelp import fly_cli
from realflight import flight_figures, fly_real

from gcs_tau.flight.log import read_events, read_summary
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.sitl.ring import ring_mission

pytestmark = [pytest.mark.timeout(420), pytest.mark.xdist_group("real-stacks")]

CALLED_WITHIN = 20.0
"""s from the fleet's reaching its start altitude to the abort: the issue's target (real vehicles: vehicle time is wall time)."""


def last_position_report(tlog) -> float | None:
    """Unix time of the last GLOBAL_POSITION_INT in ``tlog`` (None: none)."""
    conn = mavutil.mavlink_connection(str(tlog))
    last = None
    try:
        while (m := conn.recv_match(type="GLOBAL_POSITION_INT", blocking=False)) is not None:
            last = m._timestamp
    finally:
        conn.close()
    return last


def test_three_px4_sih_with_their_defaults_are_called_within_20_s_of_their_start_altitude(px4_fleet, tmp_path, real_figures):
    def fly(folder, log):
        mission = ring_mission(folder / "hold.yaml", "hold", px4_fleet.vehicles, tolerance=0.25)  # PAZ 3 m
        return fly_cli("fly", str(mission), *px4_fleet.connect_args(), "--yes", "--log", str(log))

    code, log = fly_real(px4_fleet, px4_fleet.vehicles, tmp_path, fly)
    s = read_summary(log)
    events = read_events(log)
    reached = [e["t"] for e in events if e["event"] == "holding start"]
    aborted = next((e["t"] for e in events if e["event"] == "abort"), None)
    after = None if aborted is None or not reached else aborted - max(reached)
    real_figures(f"3 PX4 SIH, PX4 defaults, hold limit 0.125 m (early call expected): called "
                 f"{'-' if after is None else f'{after:.1f}'} s after the fleet reached its start altitude", flight_figures(log))
    assert code == 1 and s["status"] == "aborted", (code, s["status"], s["reason"])
    called = next((e for e in events if e["event"] == "hold cannot pass"), None)
    assert called is not None, s["reason"]
    names = list(called["figures"])
    assert s["reason"].startswith(", ".join(names) + " cannot hold still"), s["reason"]
    assert all(vid in s["reason"] for vid in called["outside"]), s["reason"]  # outside the limit too, not called yet
    for text in ("the hold limit is 0.125 m (half the mission's tracking_tolerance 0.25 m)", "`gcs-tau tune --profile px4-sih`",
                 "a larger tracking_tolerance", "PAZ large enough"):
        assert text in s["reason"], (text, s["reason"])
    assert after is not None and after <= CALLED_WITHIN, after
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        last = last_position_report(log / f"{vid}.tlog")
        if not ab["acknowledged"] and last is not None and last < aborted - 1.0:
            # its stack hung by itself before the abort (seen once at load 11 on 2 cores: position and attitude
            # streams stopped, heartbeats went on, no command answered): not the ground station's doing
            continue
        assert ab["confirmed"] and ab["mode"] == "LOITER", (vid, ab)


def test_three_px4_sih_tuned_hold_within_the_same_limit_and_are_not_called(px4_fleet, tmp_path, real_figures):
    """After ``gcs-tau tune --profile px4-sih`` (0.07-0.15 m hold) the same 0.125 m hold limit passes: no early call,
    the mission starts (what it tracks afterwards against its 0.25 m tolerance is not this test's). PX4's defaults are
    written back afterwards (the fleet is shared)."""
    from gcs_tau.cli import main

    tune_args = px4_fleet.connect_args(drag=False)  # tune takes the connections only

    def fly(folder, log):
        assert main(["tune", "--profile", "px4-sih", *tune_args]) == 0  # again before a second flight: a power-cycled vehicle has the defaults
        mission = ring_mission(folder / "hold.yaml", "hold", px4_fleet.vehicles, tolerance=0.25)
        return fly_cli("fly", str(mission), *px4_fleet.connect_args(), "--yes", "--end", "land", "--log", str(log))

    try:
        _code, log = fly_real(px4_fleet, px4_fleet.vehicles, tmp_path, fly)
    finally:
        assert main(["tune", "--profile", "px4-defaults", *tune_args]) == 0
    events = read_events(log)
    names = [e["event"] for e in events]
    reached = max(e["t"] for e in events if e["event"] == "holding start")
    held = next((e["t"] for e in events if e["event"] == "all holding"), None)
    real_figures(f"3 PX4 SIH after tune --profile px4-sih, hold limit 0.125 m (no early call expected): every vehicle holding "
                 f"{'-' if held is None else f'{held - reached:.1f}'} s after the fleet reached its start altitude", flight_figures(log))
    assert "hold cannot pass" not in names, read_summary(log)["reason"]
    assert held is not None and "mission start" in names, read_summary(log)["reason"]
