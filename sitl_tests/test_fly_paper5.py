"""The README's flight: the 5-UAV example mission flown end to end through the CLI."""

from __future__ import annotations

import numpy as np
import pytest
from flyhelp import (
    PAPER5,
    assert_log_complete,
    event_names,
    fly_cli,
    mavlogdump,
    summary,
    target_args,
    true_positions,
)

from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_track
from gcs_tau.flight.summary import compute_summary
from gcs_tau.planning.planfile import load_plan


@pytest.mark.parametrize("target", ["sim", "sitl"])
def test_paper_5uav_mission_end_to_end(target, tmp_path):
    log = tmp_path / "log"
    assert fly_cli("fly", str(PAPER5), *target_args(target), "--yes", "--log", str(log)) == 0
    s = summary(log)
    mission = load_mission(PAPER5)
    assert s["status"] == "completed" and s["reason"] is None
    ids = [v.id for v in mission.vehicles]
    assert sorted(s["vehicles"]) == sorted(ids)
    for vid, v in s["vehicles"].items():
        assert v["position_error_at_arrival"] <= 0.5, vid
        assert abs(v["arrival_time_error"]) < 0.5, vid
        assert v["peak_tracking_error"] <= s["tracking_limit"], vid
    assert s["arrival_spread"] < 0.5
    assert s["min_separation"]["value"] >= mission.safe_distance
    assert_log_complete(log, ids)
    # the summary is what the log's own tracks give (gcs-tau report recomputes it the same way)
    plan = load_plan(log / "plan.json")
    tracks = {v: read_track(log / "track" / f"{v}.csv") for v in ids}
    again = compute_summary(tracks, plan.trajectories, mission.arrival_time, mission.arrival_time)
    for v in ids:
        for key in ("peak_tracking_error", "position_error_at_arrival", "arrival_time_error"):
            assert again["vehicles"][v][key] == pytest.approx(s["vehicles"][v][key], abs=1e-4), (v, key)
    names = event_names(log)
    for e in ("connected", "checks passed", "armed", "takeoff", "all holding", "epoch", "mission start", "mission complete", "end"):
        assert e in names, e
    assert names.index("checks passed") < names.index("armed") < names.index("mission start")
    # the tlog holds the setpoints the GCS sent, as MAVLink
    assert "SET_POSITION_TARGET_LOCAL_NED" in mavlogdump(log / "uav1.tlog", "SET_POSITION_TARGET_LOCAL_NED")
    if target == "sim":
        # at the default settings (setpoint rate and telemetry chosen from the plan) a vehicle needs at most
        # 600 B/s up and down together during the mission (issue 25; 572 predicted; vehicle time: the counts are wall, at the speedup)
        assert s["options"]["rate_choice"]["source"] == "plan"
        for vid in ids:
            m = s["vehicles"][vid]["traffic"]["mission"]
            assert (m["up_Bps"] + m["down_Bps"]) / s["options"]["speedup"] <= 600.0, (vid, m)
        # independent of the GCS's telemetry: the simulator's true state ends at the goals
        o = mission.origin
        for vs in mission.vehicles:
            final = true_positions(log, vs.id, (o.lat, o.lon, o.alt))[-1]
            assert np.linalg.norm(final - np.asarray(vs.goal)) <= 0.5, vs.id
