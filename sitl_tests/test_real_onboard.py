"""On-board playback on real ArduCopter 4.6 SITL (issue 30 item 6 a, b, d): the session's ArduCopter
fleet boots with ``SCR_ENABLE 1`` (:data:`gcs_tau.sitl.stacks.ARDUCOPTER_EXTRA_PARAMS`); the
3-vehicle crossing is flown streamed and then on board in the same test; an upload that does not
match is refused before arming (by the read-back, and by the player itself); a vehicle whose link
is cut for 10 s flies its plan on (``--on-link-loss continue``)."""

from __future__ import annotations

import pytest
from cutrelay import CutRelay, cut_after_mission_start
from flyhelp import BEYOND_SUITE, event_names, fly_cli
from realfleet import AC_RMS
from realflight import flight_figures, fly_real
from test_real_fleets import assert_nominal, fly_crossing

from gcs_tau.flight import onboard_upload as upload_module
from gcs_tau.flight.log import read_events, read_summary
from gcs_tau.mavlink.ftp import FtpClient
from gcs_tau.sitl.ring import AC_TOLERANCE, ring_mission

pytestmark = [pytest.mark.timeout(600), pytest.mark.xdist_group("real-stacks"), BEYOND_SUITE]

START_SPREAD_MS = 50.0
"""The start spread this test holds (issue 30's target is 20 ms, reported in docs/benchmarks.md: 3-20 ms
measured): an ArduCopter SITL starved on a loaded machine stalls its clock and then runs to catch up
(its offset to the GCS moved -10..+12 ms within seconds, measured), which a real vehicle's clock does not."""
RMS_MARGIN = 0.03
"""m: the on-board crossing's mean RMS may exceed the streamed one's by this much (one run's noise)."""


def _figures(log):
    fig = flight_figures(log)
    s = read_summary(log)
    for vid, v in fig["vehicles"].items():
        v["mission_up_Bps"] = s["vehicles"][vid]["traffic"]["mission"]["up_Bps"]
    return fig, s


STREAMED = "3 ArduCopter SITL, crossing"
"""The streamed crossing ``test_real_fleets.py`` flies (and keeps the figures of) in the same session."""


def test_the_crossing_flown_on_board_tracks_as_well_as_streamed(ardupilot_fleet, ready_fleet, tmp_path, real_figures, flown_figures):
    """Against the streamed crossing the session flew before (``test_real_fleets.py``), or one flown here."""
    kept = flown_figures(STREAMED)
    if kept is not None and kept[0]["status"] == "completed":
        fig_s = kept[0]
        prepare = None  # the fixture readied the fleet after that flight
    else:
        (tmp_path / "stream").mkdir()
        code_s, log_s = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles, tmp_path / "stream", "ac-stream", AC_TOLERANCE)
        fig_s, _ = _figures(log_s)
        real_figures(STREAMED, fig_s)
        assert code_s == 0
        prepare = lambda: ready_fleet(ardupilot_fleet)
    (tmp_path / "onboard").mkdir()
    code_o, log_o = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles, tmp_path / "onboard", "ac-onboard", AC_TOLERANCE,
                                 "--playback", "onboard", prepare=prepare)
    fig_o, s_o = _figures(log_o)
    fig_o["onboard"] = s_o.get("onboard")
    real_figures("3 ArduCopter SITL, crossing on board", fig_o)
    assert code_o == 0
    assert_nominal(log_o, fig_o, rms=AC_RMS, tolerance=AC_TOLERANCE, spread=0.1)
    mean = {k: sum(v["rms"] for v in f["vehicles"].values()) / len(f["vehicles"]) for k, f in (("s", fig_s), ("o", fig_o))}
    assert mean["o"] <= mean["s"] + RMS_MARGIN, mean
    onboard = s_o["onboard"]
    assert sorted(onboard["vehicles"]) == sorted(fig_o["vehicles"])
    assert onboard["start_spread_ms"] < START_SPREAD_MS, onboard
    for vid, v in fig_o["vehicles"].items():
        ob = onboard["vehicles"][vid]
        assert f"tau: start at {ob['start_ms']} ms, hash {ob['legs_hash']}" in ob["reports"], (vid, ob)
        assert v["mission_up_Bps"] < 100.0, (vid, v)  # HEARTBEAT and TIMESYNC: no setpoints


def test_an_upload_that_does_not_match_is_refused_before_arming(ardupilot_fleet, tmp_path, monkeypatch):
    """Nothing is armed, so the fleet stays where it stands for the second flight."""
    write = FtpClient.write_file

    def corrupting(self, path, data):  # what reaches the vehicle differs from what the GCS meant to write
        if path.endswith("tau_legs.txt"):
            data = data.replace(b"legs ", b"legs  ", 1)
        write(self, path, data)

    monkeypatch.setattr(FtpClient, "write_file", corrupting)

    def refused(name, why):
        (tmp_path / name).mkdir()
        code, log = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles[:1], tmp_path / name, f"ac-{name}", AC_TOLERANCE,
                                 "--playback", "onboard")
        s = read_summary(log)
        assert code != 0 and s["status"] == "refused" and why in s["reason"], s["reason"]
        assert "armed" not in event_names(log)

    refused("readback", "read back does not match what was written")
    # the read-back not asked: the player on the vehicle refuses the file by its own hash
    monkeypatch.setattr(upload_module, "_verify", lambda *a: None)
    refused("player", "the player refused its legs: tau legs: hash does not match")


def test_a_vehicle_whose_link_is_cut_for_10_s_flies_its_plan_to_the_goal(ardupilot_fleet, tmp_path, real_figures):
    """Issue 30 item 6 b: ac2's link (a relay keeping both TCP ends open) drops every byte from 6 s to 16 s
    of the mission; ``--on-link-loss continue``: it arrives on time at its goal, the others are unaffected."""
    vehicles = ardupilot_fleet.vehicles
    cut_id = vehicles[1].id
    relay = CutRelay(vehicles[1].stack.ports["mavlink"])
    try:
        def fly(folder, log):
            mission = ring_mission(folder / "ac-cut.yaml", "ac-cut", vehicles, tolerance=AC_TOLERANCE)
            args = []
            for v in vehicles:
                args += ["--connect", f"{v.id}={relay.url}" if v.id == cut_id else v.connect_arg]
            cut_after_mission_start(relay, log, 6.0, 10.0)
            return fly_cli("fly", str(mission), *args, "--yes", "--end", "land", "--log", str(log),
                           "--playback", "onboard", "--on-link-loss", "continue")

        code, log = fly_real(ardupilot_fleet, vehicles, tmp_path, fly)
    finally:
        relay.close()
    fig, s = _figures(log)
    fig["dropped_bytes"] = relay.dropped
    real_figures("3 ArduCopter SITL on board, ac2's link cut 10 s", fig)
    assert code == 0, s["reason"]
    assert relay.dropped > 2_000  # 10 s of a link carrying ~350 B/s both ways (docs/benchmarks.md, bytes per link)
    events = read_events(log)
    lost = [e["mission_time"] for e in events if e["event"] == "link lost" and e["vehicle"] == cut_id]
    back = [e["mission_time"] for e in events if e["event"] == "link back" and e["vehicle"] == cut_id]
    assert len(lost) == 1 and 6.0 < lost[0] < 10.0 and len(back) == 1 and 15.0 < back[0] < 20.0, (lost, back)
    # what it said while cut ("no GCS for ... flying the plan on") was dropped with the rest; once heard again:
    assert "tau: GCS seen again" in s["onboard"]["vehicles"][cut_id]["reports"]
    for vid, v in fig["vehicles"].items():
        assert v["end_error"] <= AC_TOLERANCE, (vid, v)
        assert abs(s["vehicles"][vid]["arrival_time_error"]) < 0.5, vid
        if vid != cut_id:
            assert v["max"] <= AC_TOLERANCE and v["rms"] <= AC_RMS, (vid, v)
