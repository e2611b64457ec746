"""On-board playback on real ArduCopter 4.6 SITL (issue 30 item 6): an upload that does not match is
refused before arming (d); the 3-vehicle crossing flown streamed and then on board, in the same test (a);
a vehicle whose link is cut for 10 s flies its plan on with ``--on-link-loss continue`` and holds with
``hold`` (b); a mixed fleet, two ArduCopter playing on board and one PX4 1.15 SIH streamed (c).

One fleet of its own serves the module, in file order, as its own xdist group ("real-onboard"): another
worker flies it beside the session fleets' group. Three ArduCopter (oa1-oa3; ``SCR_ENABLE 1`` at boot,
:data:`gcs_tau.sitl.stacks.ARDUCOPTER_EXTRA_PARAMS`) on the ring at 0/120/240 deg; one PX4 SIH (op1, at
60 deg: where oa3 stands after an odd number of crossings, so that oa1 and oa2 and op1 stand 120 deg
apart then) is started when the link-cut flight begins (it boots meanwhile) and stopped after the
mixed flight, which is the only one it flies. A test run on its own starts what it needs itself.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from cutrelay import CutRelay, cut_after_mission_start
from flyhelp import event_names, fly_cli
from realfleet import AC_RMS, PX4_RMS, PX4_SPREAD
from realflight import flight_figures, fly_real
from test_real_fleets import assert_nominal, fly_crossing

from gcs_tau.flight import onboard_upload as upload_module
from gcs_tau.flight.log import read_csv_columns, read_events, read_summary, read_track
from gcs_tau.mavlink.ftp import FtpClient
from gcs_tau.mavlink.modes import HOLD_MODE
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sitl.fleet import RealFleet, RealVehicle
from gcs_tau.sitl.ring import AC_TOLERANCE, APART, PX4_TOLERANCE, ring_mission, start_ring
from gcs_tau.sitl.stacks import StackFleet

pytestmark = [pytest.mark.timeout(600), pytest.mark.xdist_group("real-onboard")]  # its own fleet: beside the real-stack group

AC_LAYOUT = [("oa1", "arducopter", 0.0), ("oa2", "arducopter", 120.0), ("oa3", "arducopter", 240.0)]
PX4_LAYOUT = [("op1", "px4", 60.0)]

START_SPREAD_MS = 50.0
"""The start spread this test holds (issue 30's target is 20 ms, reported in docs/benchmarks.md: 0.4-7.4 ms
in this file's flights, up to 20 ms in earlier runs): an ArduCopter SITL starved on a loaded machine stalls its clock and then runs to catch up
(its offset to the GCS moved -10..+12 ms within seconds, measured), which a real vehicle's clock does not."""
RMS_MARGIN = 0.03
"""m: the on-board crossing's mean RMS may exceed the streamed one's by this much: 0.016-0.019 m more in five
runs against setpoints streamed at 4 Hz, all of it the fastest vehicle's (equal against 20 Hz; docs/benchmarks.md)."""
ONBOARD_UP_BPS = 100.0
"""B/s up to an on-board vehicle during the mission: the GCS HEARTBEAT and TIMESYNC only (27 measured;
67-73 before the hold stream and TIMESYNC were slowed for big fleets)."""
STREAMED_OVER_ONBOARD = 4.0
"""A streamed vehicle's B/s up in the mission over an on-board one's, at least: 287 against 27 measured for an
ArduCopter streamed at 4 Hz (the rate `fly` chooses for the ArduCopter crossing), 349 for a PX4 SIH at 5 Hz."""
CUT_AT, CUT_FOR = 6.0, 10.0
"""Mission s, s: the link-cut flights drop every byte of the cut vehicle's link from CUT_AT for CUT_FOR."""
CUT_ID = "oa2"


class OnboardFleet:
    """The module's fleet: the three ArduCopter started at once (each boots on its first client), the
    PX4 SIH by :meth:`boot_px4`."""

    def __init__(self, stacks: StackFleet, ready_fleet) -> None:
        self.stacks = stacks
        self._ready = ready_fleet
        self.ac = start_ring(stacks, AC_LAYOUT, hold=False)
        self.px: RealFleet | None = None
        self._px_boot: threading.Thread | None = None
        self._px_error: BaseException | None = None

    def ready(self) -> RealFleet:
        """The ArduCopter fleet settled and spread out (the ``ready_fleet`` fixture)."""
        return self._ready(self.ac)

    def boot_px4(self) -> None:
        """Start the PX4 SIH in the background (not waited for)."""
        if self.px is not None or self._px_boot is not None:
            return

        def boot() -> None:
            try:
                self.px = start_ring(self.stacks, PX4_LAYOUT)
            except BaseException as err:  # raised by px4()
                self._px_error = err

        self._px_boot = threading.Thread(target=boot, name="boot-op1", daemon=True)
        self._px_boot.start()

    def px4(self) -> RealVehicle:
        """The PX4 SIH started (:meth:`boot_px4`), settled."""
        self.boot_px4()
        assert self._px_boot is not None
        self._px_boot.join(120.0)
        if self._px_error is not None:
            raise self._px_error
        assert self.px is not None, "the PX4 SIH did not start within 120 s"
        return self._ready(self.px).vehicles[0]

    def stop_px4(self) -> None:
        if self.px is not None:
            for v in self.px.vehicles:
                self.stacks.remove(v.stack)
            self.px = None
        self._px_boot = None


@pytest.fixture(scope="module")
def fleet(module_stacks, ready_fleet):
    return OnboardFleet(module_stacks, ready_fleet)


def _figures(log):
    fig = flight_figures(log)
    s = read_summary(log)
    for vid, v in fig["vehicles"].items():
        v["mission_up_Bps"] = ((s["vehicles"][vid]["traffic"] or {}).get("mission") or {}).get("up_Bps")
    fig["onboard"] = s.get("onboard")
    return fig, s


def assert_played_on_board(log, s, vids) -> None:
    """Every vehicle of ``vids`` played its plan on board: its player reported the start on its own clock and
    the plan's hash, no setpoint went up in the mission, only a GCS's HEARTBEAT and TIMESYNC."""
    onboard = s["onboard"]
    assert sorted(onboard["vehicles"]) == sorted(vids), onboard
    assert onboard["start_spread_ms"] < START_SPREAD_MS, onboard
    for vid in vids:
        ob = onboard["vehicles"][vid]
        assert f"tau: start at {ob['start_ms']} ms, hash {ob['legs_hash']}" in ob["reports"], (vid, ob)
        assert s["vehicles"][vid]["traffic"]["mission"]["up_Bps"] < ONBOARD_UP_BPS, (vid, s["vehicles"][vid]["traffic"])
        sp = read_csv_columns(log / "setpoints" / f"{vid}.csv")
        assert max(float(t) for t in sp["t"]) < 0.0, vid  # the hold before the start only


def test_an_upload_that_does_not_match_is_refused_before_arming(fleet, tmp_path, monkeypatch):
    """Nothing is armed, so the fleet stays where it stands for the next flight."""
    ac = fleet.ready()
    write = FtpClient.write_file

    def corrupting(self, path, data):  # what reaches the vehicle differs from what the GCS meant to write
        if path.endswith("tau_legs.txt"):
            data = data.replace(b"legs ", b"legs  ", 1)
        write(self, path, data)

    monkeypatch.setattr(FtpClient, "write_file", corrupting)

    def refused(name, why):
        (tmp_path / name).mkdir()
        code, log = fly_crossing(ac, ac.vehicles[:1], tmp_path / name, f"oa-{name}", AC_TOLERANCE, "--playback", "onboard")
        s = read_summary(log)
        assert code != 0 and s["status"] == "refused" and why in s["reason"], s["reason"]
        assert "armed" not in event_names(log)

    # the vehicle's CRC-32 of what it stored (or, on a server without CalcFileCRC32, the file read back)
    refused("readback", "does not match what was written")
    # that check not made: the player on the vehicle refuses the file by its own hash
    monkeypatch.setattr(upload_module, "_verify", lambda *a: None)
    refused("player", "the player refused its legs: tau legs: hash does not match")


def test_the_crossing_flown_on_board_tracks_as_well_as_streamed(fleet, tmp_path, real_figures):
    """Issue 30 item 6 a: streamed, then (readied where they landed) the mirrored crossing on board."""
    ac = fleet.ready()
    (tmp_path / "stream").mkdir()
    code_s, log_s = fly_crossing(ac, ac.vehicles, tmp_path / "stream", "oa-stream", AC_TOLERANCE)
    fig_s, s_s = _figures(log_s)
    real_figures("on-board group: 3 ArduCopter SITL, crossing streamed", fig_s)
    assert code_s == 0
    assert_nominal(log_s, fig_s, rms=AC_RMS, tolerance=AC_TOLERANCE)
    (tmp_path / "onboard").mkdir()
    code_o, log_o = fly_crossing(ac, ac.vehicles, tmp_path / "onboard", "oa-onboard", AC_TOLERANCE,
                                 "--playback", "onboard", prepare=fleet.ready)
    fig_o, s_o = _figures(log_o)
    real_figures("on-board group: 3 ArduCopter SITL, crossing on board", fig_o)
    assert code_o == 0
    assert_nominal(log_o, fig_o, rms=AC_RMS, tolerance=AC_TOLERANCE, spread=0.1)
    mean = {k: sum(v["rms"] for v in f["vehicles"].values()) / len(f["vehicles"]) for k, f in (("s", fig_s), ("o", fig_o))}
    assert mean["o"] <= mean["s"] + RMS_MARGIN, mean
    assert_played_on_board(log_o, s_o, list(fig_o["vehicles"]))
    onboard_up = max(s_o["vehicles"][vid]["traffic"]["mission"]["up_Bps"] for vid in fig_o["vehicles"])
    for vid in fig_s["vehicles"]:  # streamed: its setpoints all through the mission
        assert s_s["vehicles"][vid]["traffic"]["mission"]["up_Bps"] > STREAMED_OVER_ONBOARD * onboard_up, (vid, onboard_up)


def _fly_cut(fleet: OnboardFleet, tmp_path: Path, policy: str) -> tuple[int, Path, CutRelay]:
    """The crossing of the ArduCopter fleet on board, ``--on-link-loss policy``, with oa2's link (a relay keeping
    both TCP ends open) dropping every byte from mission time CUT_AT s for CUT_FOR s."""
    ac = fleet.ready()
    vehicles = ac.vehicles
    relays: list[CutRelay] = []

    def fly(folder, log):
        relay = CutRelay(ac.pick(CUT_ID)[0].stack.ports["mavlink"])
        relays.append(relay)
        mission = ring_mission(folder / f"oa-cut-{policy}.yaml", f"oa-cut-{policy}", vehicles, tolerance=AC_TOLERANCE)
        args = []
        for v in vehicles:
            args += ["--connect", f"{v.id}={relay.url}" if v.id == CUT_ID else v.connect_arg]
        cut_after_mission_start(relay, log, CUT_AT, CUT_FOR)
        try:
            return fly_cli("fly", str(mission), *args, "--yes", "--end", "land", "--log", str(log),
                           "--playback", "onboard", "--on-link-loss", policy)
        finally:
            relay.close()

    code, log = fly_real(ac, vehicles, tmp_path, fly)
    return code, log, relays[-1]


def _lost_and_back(log) -> tuple[list[float], list[float]]:
    events = read_events(log)
    lost = [e["mission_time"] for e in events if e["event"] == "link lost" and e["vehicle"] == CUT_ID]
    back = [e["mission_time"] for e in events if e["event"] == "link back" and e["vehicle"] == CUT_ID]
    return lost, back


def test_a_vehicle_whose_link_is_cut_for_10_s_flies_its_plan_to_the_goal(fleet, tmp_path, real_figures):
    """Issue 30 item 6 b, ``--on-link-loss continue``: oa2 arrives on time at its goal, the others are unaffected."""
    fleet.boot_px4()  # for the mixed flight next: it boots while this one flies
    code, log, relay = _fly_cut(fleet, tmp_path, "continue")
    fig, s = _figures(log)
    fig["dropped_bytes"] = relay.dropped
    real_figures(f"on-board group: 3 ArduCopter SITL on board, {CUT_ID}'s link cut 10 s, continue", fig)
    assert code == 0, s["reason"]
    assert relay.dropped > 2_000  # 10 s of a link carrying ~350 B/s both ways (docs/benchmarks.md, bytes per link)
    lost, back = _lost_and_back(log)
    assert len(lost) == 1 and CUT_AT < lost[0] < CUT_AT + 4.0 and len(back) == 1 and CUT_AT + CUT_FOR < back[0] < 20.0, (lost, back)
    # what it said while cut ("no GCS for ... flying the plan on") was dropped with the rest; once heard again:
    assert "tau: GCS seen again" in s["onboard"]["vehicles"][CUT_ID]["reports"]
    for vid, v in fig["vehicles"].items():
        assert v["end_error"] <= AC_TOLERANCE, (vid, v)
        assert abs(s["vehicles"][vid]["arrival_time_error"]) < 0.5, vid
        if vid != CUT_ID:
            assert v["max"] <= AC_TOLERANCE and v["rms"] <= AC_RMS, (vid, v)
    assert "landed" in event_names(log)


def _mixed_vehicles(fleet: OnboardFleet) -> list[RealVehicle]:
    """Two ArduCopter standing at least :data:`APART` m from the PX4 SIH (else power-cycled at their home
    points, 8 m or more from it), and the PX4 SIH, all settled."""
    px = fleet.px4()
    ac = fleet.ready()

    def far() -> list[RealVehicle]:
        return [v for v in ac.vehicles if float(np.hypot(*(v.ground - px.ground)[:2])) >= APART]

    for v in ac.vehicles[::-1]:
        if len(far()) >= 2:
            break
        if v not in far():
            d = float(np.hypot(*(v.ground - px.ground)[:2]))
            v.ground = v.home.copy()
            ac.restart(v, f"stood {d:.2f} m from {px.id} (less than {APART:g} m): restarted at its home point")
            ac.settle([v])
    chosen = far()[:2]
    assert len(chosen) == 2, [(v.id, v.ground) for v in ac.vehicles]
    return [*chosen, px]


def test_a_mixed_fleet_two_ardupilot_on_board_and_one_px4_streamed(fleet, tmp_path, real_figures):
    """Issue 30 item 6 c: one ``fly --playback onboard``; the PX4 SIH has no on-board player and is
    streamed (with its drag fed forward), the two ArduCopter play on board, one epoch for all three."""
    vehicles = _mixed_vehicles(fleet)
    try:
        ac_ids = [v.id for v in vehicles if v.stack.kind == "arducopter"]
        px_id = next(v.id for v in vehicles if v.stack.kind == "px4")
        code, log = fly_crossing(fleet.ac, vehicles, tmp_path, "oa-mixed", PX4_TOLERANCE, "--playback", "onboard")
        fig, s = _figures(log)
        real_figures("on-board group: 2 ArduCopter on board + 1 PX4 SIH streamed", fig)
        assert code == 0, s["reason"]
        assert {vid: v["autopilot"] for vid, v in fig["vehicles"].items()} == {**dict.fromkeys(ac_ids, "ardupilot"), px_id: "px4"}
        assert_nominal(log, fig, rms=PX4_RMS, tolerance=PX4_TOLERANCE, spread=PX4_SPREAD)
        for vid in ac_ids:  # on board, each ArduCopter keeps what it keeps alone
            v = fig["vehicles"][vid]
            assert v["rms"] <= AC_RMS and v["max"] <= AC_TOLERANCE and v["end_error"] <= AC_TOLERANCE, (vid, v)
        assert_played_on_board(log, s, ac_ids)
        assert [e["vehicle"] for e in read_events(log) if e["event"] == "playback streamed"] == [px_id]
        # the PX4 streamed all through the mission, at the flight's rate
        sp = read_csv_columns(log / "setpoints" / f"{px_id}.csv")
        arrival = load_plan(log / "plan.json").mission.arrival_time
        sent = [float(t) for t in sp["t"] if 0.0 <= float(t) <= arrival]
        assert len(sent) > 0.9 * arrival * float(s["options"]["rate"]), (len(sent), s["options"]["rate"])
        onboard_up = max(s["vehicles"][vid]["traffic"]["mission"]["up_Bps"] for vid in ac_ids)
        assert s["vehicles"][px_id]["traffic"]["mission"]["up_Bps"] > STREAMED_OVER_ONBOARD * onboard_up, s["vehicles"][px_id]["traffic"]
        assert "OFFBOARD" in set(read_track(log / "track" / f"{px_id}.csv").mode)
    finally:
        fleet.stop_px4()  # its only flight: its CPU back to the rest of the suite


def test_a_vehicle_whose_link_is_cut_for_10_s_with_hold_holds(fleet, tmp_path, real_figures):
    """Issue 30 item 6 b, ``--on-link-loss hold``: oa2's player, hearing no GCS for 3 s, holds the plan's position
    of that moment; once heard again it stands there, off its plan, and the ground station aborts the fleet
    (every vehicle to its hold mode, confirmed)."""
    code, log, relay = _fly_cut(fleet, tmp_path, "hold")
    fig, s = _figures(log)
    fig["dropped_bytes"] = relay.dropped
    real_figures(f"on-board group: 3 ArduCopter SITL on board, {CUT_ID}'s link cut 10 s, hold (abort expected)", fig)
    assert code == 1 and s["status"] == "aborted", (code, s["status"], s["reason"])
    # off its plan: its tracking error, or (standing where the plan had flown it on) a separation from a vehicle passing it
    reason = s["abort_reason"]
    assert reason.startswith(f"tracking error of {CUT_ID} is ") or (reason.startswith("separation ") and CUT_ID in reason), reason
    assert relay.dropped > 2_000
    lost, back = _lost_and_back(log)
    assert len(lost) == 1 and CUT_AT < lost[0] < CUT_AT + 4.0 and len(back) <= 1, (lost, back)
    tr = read_track(log / "track" / f"{CUT_ID}.csv")
    traj = load_plan(log / "plan.json").trajectories[CUT_ID]
    heard = tr.t >= CUT_AT + CUT_FOR
    assert heard.any(), "nothing heard of it after the cut"
    first = tr.pos[heard][0]
    # where it held: the plan's position within the 5 s after the cut began (the player notices after 3 s)
    window = traj.state(np.linspace(CUT_AT, CUT_AT + 5.0, 251))[0]
    assert np.linalg.norm(window - first, axis=1).min() <= AC_TOLERANCE, (first, window[[0, -1]])
    assert np.linalg.norm(first - traj.state(np.array([tr.t[heard][0]]))[0][0]) > AC_TOLERANCE  # not flown on
    assert np.linalg.norm(tr.vel[heard][0]) < 0.3, tr.vel[heard][0]  # at rest
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        assert ab["accepted"] and ab["confirmed"] and ab["mode"] == HOLD_MODE[v["autopilot"]], (vid, ab)
