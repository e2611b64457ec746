"""On-board playback on the simulated fleet (issue 30 items 1, 2, 5): ``fly --playback onboard``
uploads the player and each vehicle's legs over MAVLink FTP, starts every player on one clock and
sends no setpoints during the mission; an upload that does not read back as written, or a vehicle
without scripting, is refused before arming. (A PX4 vehicle with ``--playback onboard`` stays
streamed: ``tests/test_onboard_upload.py``; a simulated PX4 at speedup 2 on a machine loaded past
~15 was seen to lose OFFBOARD or disarm in the climb, which is not what this tests.) The flights fly at the mission's
own tracking tolerance: the GCS dates each position report on the vehicle's own time-of-plan (``time_boot_ms - start_ms``,
what a real player flies by), so a GCS or simulator starved on a loaded machine reads it late but judges it where it was."""

from __future__ import annotations

import numpy as np
from flyhelp import (
    FLY_SPEEDUP,
    PAPER5,
    event_names,
    fly_cli,
    plan_copy,
    sim_track,
    summary,
    target_args,
    true_positions,
)

from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_csv_columns, read_events
from gcs_tau.flight.options import FlyOptions
from gcs_tau.flight.simflight import fly_sim
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan

ONBOARD_UP_BPS = 200.0
"""Wall B/s up per on-board vehicle during the mission: the GCS HEARTBEAT and TIMESYNC only (~90 measured at
speedup 2; a streamed vehicle gets ~2.4 kB/s there)."""


def test_the_paper_mission_flown_on_board(tmp_path):
    log = tmp_path / "log"
    assert fly_cli("fly", str(PAPER5), *target_args("sim"), "--playback", "onboard", "--yes", "--log", str(log)) == 0
    s = summary(log)
    assert s["status"] == "completed", s["reason"]
    assert s["tracking_limit"] == 0.25  # the mission's own tracking_tolerance: judged on each player's own clock
    onboard = s["onboard"]["vehicles"]
    assert s["onboard"]["start_spread_ms"] < 20.0
    assert sorted(onboard) == ["uav1", "uav2", "uav3", "uav4", "uav5"]
    starts = [v["start_ms"] for v in onboard.values()]
    assert max(starts) - min(starts) <= 20  # one simulated clock: every player starts within one 50 Hz period
    for vid, ob in onboard.items():
        assert ob["folder"] == "scripts"
        assert f"tau: start at {ob['start_ms']} ms, hash {ob['legs_hash']}" in ob["reports"], vid
        assert s["vehicles"][vid]["traffic"]["mission"]["up_Bps"] < ONBOARD_UP_BPS, vid
        sp = read_csv_columns(log / "setpoints" / f"{vid}.csv")
        assert max(float(t) for t in sp["t"]) < 0.0, vid  # the hold before the start only: nothing streamed in the mission
    assert s["arrival_spread"] < 0.1
    mission = load_mission(PAPER5)
    for vid, v in s["vehicles"].items():
        assert v["peak_tracking_error"] <= s["tracking_limit"], vid
        assert abs(v["arrival_time_error"]) < 0.5, vid
    o = mission.origin
    for vs in mission.vehicles:
        final = true_positions(log, vs.id, (o.lat, o.lon, o.alt))[-1]
        assert np.linalg.norm(final - np.asarray(vs.goal)) <= 0.5, vs.id
    names = event_names(log)
    assert names.count("onboard ready") == 5 and names.index("onboard ready") < names.index("armed")
    assert names.count("onboard start") == 5


def _refused(tmp_path, changes):
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    from dataclasses import replace

    spawns = [replace(s, **changes.get(s.name, {})) for s in spawns_for_plan(plan)]
    log = tmp_path / "log"
    r = fly_sim(plan, FlyOptions(speedup=FLY_SPEEDUP, playback="onboard"), log,
                plan_text=text, verdict=verdict, spawns=spawns)
    assert r.status == "refused"
    for v in plan.trajectories:
        assert not sim_track(log, v)["armed"].any(), v  # nothing armed
    return r, log


def test_an_upload_that_does_not_read_back_as_written_is_refused_before_arming(tmp_path):
    r, log = _refused(tmp_path, {"uav3": {"corrupt_ftp": True}})
    assert "vehicle uav3" in r.reason and "on board does not match what was written" in r.reason
    assert "armed" not in event_names(log)


def test_a_vehicle_without_scripting_is_refused_naming_what_to_set(tmp_path):
    r, _ = _refused(tmp_path, {"uav2": {"params": (("SCR_ENABLE", 0),)}})
    assert "vehicle uav2: Lua scripting is off (SCR_ENABLE 0): set SCR_ENABLE 1" in r.reason


def test_a_vehicle_whose_link_is_cut_for_10_s_flies_its_plan_on_and_the_fleet_too(tmp_path):
    """Issue 30 item 4 / 6 b in the simulator: ``--on-link-loss continue``; uav3 silent and deaf from 8 s to 18 s."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    from dataclasses import replace

    spawns = [replace(s, link_cut=(8.0, 10.0)) if s.name == "uav3" else s for s in spawns_for_plan(plan)]
    log = tmp_path / "log"
    r = fly_sim(plan, FlyOptions(speedup=FLY_SPEEDUP, playback="onboard", on_link_loss="continue"), log, plan_text=text,
                verdict=verdict, spawns=spawns)
    assert r.status == "completed", r.reason  # at the mission's own tolerance: each player judged on its own clock
    s = summary(log)
    events = [(e["event"], e.get("vehicle"), e.get("mission_time")) for e in read_events(log)]
    lost = [t for name, vid, t in events if name == "link lost" and vid == "uav3"]
    back = [t for name, vid, t in events if name == "link back" and vid == "uav3"]
    # the GCS notices on the fleet's clock: a simulator stalled on a loaded machine moves both later
    assert len(lost) == 1 and 8.0 < lost[0] < 18.0 and len(back) == 1 and lost[0] < back[0] < 25.0, events
    # what it said while cut ("no GCS for ... flying the plan on") was dropped with the rest; once heard again:
    assert "tau: GCS seen again" in s["onboard"]["vehicles"]["uav3"]["reports"]
    mission = load_mission(PAPER5)
    o = mission.origin
    for vs in mission.vehicles:
        final = true_positions(log, vs.id, (o.lat, o.lon, o.alt))[-1]
        assert np.linalg.norm(final - np.asarray(vs.goal)) <= 0.5, vs.id
    assert s["arrival_spread"] < 0.1

