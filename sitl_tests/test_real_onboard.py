"""On-board playback on real ArduCopter 4.6 SITL (issue 30 item 6 a, d): the session's ArduCopter
fleet boots with ``SCR_ENABLE 1`` (:data:`gcs_tau.sitl.stacks.ARDUCOPTER_EXTRA_PARAMS`); the
3-vehicle crossing is flown streamed and then on board in the same test, and an upload that does
not match is refused before arming (by the read-back, and by the player itself)."""

from __future__ import annotations

import pytest
from flyhelp import event_names
from realfleet import AC_RMS
from realflight import flight_figures
from test_real_fleets import assert_nominal, fly_crossing

from gcs_tau.flight.log import read_summary
from gcs_tau.mavlink.ftp import FtpClient
from gcs_tau.onboard import upload as upload_module
from gcs_tau.sitl.ring import AC_TOLERANCE

pytestmark = [pytest.mark.timeout(600), pytest.mark.xdist_group("real-stacks")]

RMS_MARGIN = 0.03
"""m: the on-board crossing's mean RMS may exceed the streamed one's by this much (one run's noise)."""


def _figures(log):
    fig = flight_figures(log)
    s = read_summary(log)
    for vid, v in fig["vehicles"].items():
        v["mission_up_Bps"] = s["vehicles"][vid]["traffic"]["mission"]["up_Bps"]
    return fig, s


def test_the_crossing_flown_on_board_tracks_as_well_as_streamed(ardupilot_fleet, ready_fleet, tmp_path, real_figures):
    (tmp_path / "stream").mkdir()
    (tmp_path / "onboard").mkdir()
    code_s, log_s = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles, tmp_path / "stream", "ac-stream", AC_TOLERANCE)
    fig_s, _ = _figures(log_s)
    real_figures("3 ArduCopter SITL, crossing streamed (vs on board)", fig_s)
    assert code_s == 0
    code_o, log_o = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles, tmp_path / "onboard", "ac-onboard", AC_TOLERANCE,
                                 "--playback", "onboard", prepare=lambda: ready_fleet(ardupilot_fleet))
    fig_o, s_o = _figures(log_o)
    fig_o["onboard"] = s_o.get("onboard")
    real_figures("3 ArduCopter SITL, crossing on board", fig_o)
    assert code_o == 0
    assert_nominal(log_o, fig_o, rms=AC_RMS, tolerance=AC_TOLERANCE, spread=0.1)
    mean = {k: sum(v["rms"] for v in f["vehicles"].values()) / len(f["vehicles"]) for k, f in (("s", fig_s), ("o", fig_o))}
    assert mean["o"] <= mean["s"] + RMS_MARGIN, mean
    onboard = s_o["onboard"]
    assert sorted(onboard["vehicles"]) == sorted(fig_o["vehicles"])
    assert onboard["start_spread_ms"] < 20.0, onboard
    for vid, v in fig_o["vehicles"].items():
        ob = onboard["vehicles"][vid]
        assert f"tau: start at {ob['start_ms']} ms, hash {ob['legs_hash']}" in ob["reports"], (vid, ob)
        assert v["mission_up_Bps"] < 100.0, (vid, v)  # HEARTBEAT and TIMESYNC: no setpoints
        assert fig_s["vehicles"][vid]["mission_up_Bps"] > 500.0


def test_an_upload_that_does_not_match_is_refused_before_arming(ardupilot_fleet, tmp_path, monkeypatch):
    """Nothing is armed, so the fleet stays where it stands for the second flight."""
    write = FtpClient.write_file

    def corrupting(self, path, data):  # what reaches the vehicle differs from what the GCS meant to write
        if path.endswith("tau_legs.txt"):
            data = data.replace(b"legs ", b"legs  ", 1)
        write(self, path, data)

    monkeypatch.setattr(FtpClient, "write_file", corrupting)
    (tmp_path / "readback").mkdir()
    code, log = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles[:1], tmp_path / "readback", "ac-bad", AC_TOLERANCE,
                             "--playback", "onboard")
    s = read_summary(log)
    assert code != 0 and s["status"] == "refused"
    assert "read back does not match what was written" in s["reason"]
    assert "armed" not in event_names(log)
    # the read-back not asked: the player on the vehicle refuses the file by its own hash
    monkeypatch.setattr(upload_module, "_verify", lambda *a: None)
    (tmp_path / "player").mkdir()
    code, log = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles[:1], tmp_path / "player", "ac-bad2", AC_TOLERANCE,
                             "--playback", "onboard")
    s = read_summary(log)
    assert code != 0 and s["status"] == "refused"
    assert "the player refused its legs: tau legs: hash does not match" in s["reason"]
    assert "armed" not in event_names(log)
