"""Lossy, slow links: loss and latency on the simulated fleet's links, both directions.

A command whose ACK is lost is retried, and the retry judged by what the vehicle does (a
vehicle already climbing refuses a second takeoff); each link's latency is measured
(TIMESYNC) and the setpoints sent that far ahead, so the fleet still flies its plan on time.
"""

from __future__ import annotations

import json

import pytest
from flyhelp import FLY_SPEEDUP, assert_log_complete, fly_cli, plan_copy, sim_track, summary

from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.mavlink.modes import OFFBOARD_MODE


def flown_well(log, latency_ms: float) -> dict:
    s = summary(log)
    assert s["status"] == "completed", s["reason"]
    for vid, v in s["vehicles"].items():
        assert v["position_error_at_arrival"] <= 0.5, vid
        assert v["peak_tracking_error"] <= s["tracking_limit"], vid  # the monitor's measure: never above the limit it flew with
        # the link's one-way latency, measured: the simulated latency plus the processes' own delays
        assert latency_ms * 0.9 <= v["link_latency_ms"] <= latency_ms + 60.0, (vid, v["link_latency_ms"])
        assert OFFBOARD_MODE[v["autopilot"]] in set(sim_track(log, vid)["mode"]), vid
    assert s["arrival_spread"] < 0.5
    assert s["min_separation"]["value"] >= s["safe_distance"]
    assert_log_complete(log, list(s["vehicles"]))
    links = json.loads((log / "sim" / "links.json").read_text())
    assert all(v["link"]["handler_errors"] == 0 for v in links.values()), links  # nothing the vehicles got was dropped unseen
    return s


def test_the_user_guide_lossy_example_completes(tmp_path):
    log = tmp_path / "log"
    # docs/user-guide.md, section 2: speedup 2, 5 % loss, 30 ms latency
    assert fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--speedup", "2", "--sim-loss", "0.05", "--sim-latency", "30", "--yes",
                   "--log", str(log)) == 0
    flown_well(log, 30.0)


@pytest.mark.parametrize("loss,autopilots,speedup", [(0.05, ["--autopilot", "uav2=px4", "--autopilot", "uav4=px4"], 1.0),
                                                      # the plan's 2 Hz for ArduPilot loses a second of setpoints at times
                                                      # at 20 % loss: 1 of 3 flights kept paper-5uav's 0.25 m, at 5 Hz 1 of 2, at 10 Hz 2 of 2;
                                                      # and a 3 s link timeout, as an operator gives a link that loses one packet in
                                                      # five: at 2 s one suite run aborted on a 2.25 s gap in uav1's 4 Hz positions
                                                      # (8 losses in a row; the gaps of 20 reruns ended by 1.5 s)
                                                      (0.20, ["--rate", "10", "--link-timeout", "3"], FLY_SPEEDUP)],
                         ids=["5pct-mixed", "20pct-ardupilot"])
def test_a_fleet_flies_its_plan_over_lossy_links_with_100_ms_latency(tmp_path, loss, autopilots, speedup):
    """The mixed fleet flies in real time: PX4 holds its last setpoint, where ArduPilot follows its
    kinematic path, so a ground station that stalls S wall s leaves a PX4 vehicle behind by S times
    the speedup of vehicle time. Beside two CPU hogs and the real stacks, `fly` stalled 0.2 s at
    speedup 2 (35 ticks skipped): uav4 fell 0.49 m behind at 2.5 m/s against paper-5uav's 0.25 m."""
    log = tmp_path / "log"
    assert fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--speedup", str(speedup), "--sim-loss", str(loss),
                   "--sim-latency", "100", *autopilots, "--yes", "--log", str(log)) == 0
    s = flown_well(log, 100.0)
    if loss >= 0.2:  # the loss was real: commands had to be retried
        assert sum(retries(log / f"{vid}.tlog") for vid in s["vehicles"]) > 0


def retries(tlog) -> int:
    """COMMAND_LONGs the GCS sent again (confirmation > 0) in a tlog."""
    conn = mavutil.mavlink_connection(str(tlog))
    n = 0
    try:
        while (m := conn.recv_match(type="COMMAND_LONG")) is not None:
            n += m.confirmation > 0
    finally:
        conn.close()
    return n
