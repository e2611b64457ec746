"""A fleet mixing ArduPilot and PX4 vehicles flies one plan together."""

from __future__ import annotations

import pytest
from flyhelp import (
    PAPER5,
    assert_log_complete,
    event_names,
    fly_cli,
    sim_track,
    summary,
    target_args,
)

from gcs_tau.flight.log import read_track


@pytest.mark.parametrize("target", ["sim", "sitl"])
def test_mixed_ardupilot_px4_fleet_lands_at_the_end(target, tmp_path):
    log = tmp_path / "log"
    extra = ["--autopilot", "uav2=px4", "--autopilot", "uav4=px4", "--end", "land"] if target == "sim" else ["--end", "land"]
    assert fly_cli("fly", str(PAPER5), *target_args(target), *extra, "--yes", "--log", str(log)) == 0
    s = summary(log)
    assert s["status"] == "completed"
    if target == "sim":
        assert {v: s["vehicles"][v]["autopilot"] for v in s["vehicles"]} == {
            "uav1": "ardupilot", "uav2": "px4", "uav3": "ardupilot", "uav4": "px4", "uav5": "ardupilot"}
    for vid, v in s["vehicles"].items():
        assert v["position_error_at_arrival"] <= 0.5, vid
        # each autopilot followed the plan in its own offboard mode
        modes = set(read_track(log / "track" / f"{vid}.csv").mode)
        assert ("OFFBOARD" if v["autopilot"] == "px4" else "GUIDED") in modes, (vid, modes)
    assert s["arrival_spread"] < 0.5
    assert_log_complete(log, list(s["vehicles"]))
    assert "landed" in event_names(log)
    if target == "sim":
        for vid in s["vehicles"]:
            tr = sim_track(log, vid)
            assert tr["armed"][-1] == 0 and tr["alt"][-1] - tr["alt"][0] < 0.2, vid  # on the ground, disarmed
        # PX4 got setpoints before it was switched to OFFBOARD (it refuses otherwise)
        assert "OFFBOARD" in set(sim_track(log, "uav2")["mode"])
