"""Several vehicles on one link (a WiFi swarm on one UDP port) and the byte budget per link,
against the simulated fleet with every vehicle on one shared port (``--sim-shared-port``)."""

from __future__ import annotations

import socket
import threading
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from flyhelp import (
    FLY_SPEEDUP,
    PAPER5,
    assert_refused_by_the_link_budget,
    event_names,
    fly_cli,
    plan_copy,
    sim_track,
    summary,
)

from gcs_tau.commands.report import format_summary
from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_events, read_track
from gcs_tau.flight.options import ABORT_ATTEMPTS, FlyOptions
from gcs_tau.flight.simflight import fly_sim
from gcs_tau.flight.streamrates import CHECK_RATES_HZ
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import HOLD_MODE
from gcs_tau.mavlink.tlog import tlog_messages
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sim import spawns_for_plan

PREDICTION_WITHIN = 0.25
"""The budget's prediction of a link's mission traffic is within this fraction of what was counted."""
LOST_AT = 20.0
"""Sim s after the fleet started when uav3 is lost: in the air, ~12 s into the 40 s mission (measured: the
abort at mission time 13.5-14.2 s, a --link-timeout later)."""


def tlog_traffic(path: Path) -> tuple[Counter[int], Counter[object], Counter[int]]:
    """(packets by source system, GCS packets by target system (None: no target), HEARTBEATs by source) of a tlog."""
    sources: Counter[int] = Counter()
    targets: Counter[object] = Counter()
    heartbeats: Counter[int] = Counter()
    for m in tlog_messages(path):
        sources[m.get_srcSystem()] += 1
        if m.get_srcSystem() == 255:
            targets[getattr(m, "target_system", None)] += 1
        elif m.get_type() == "HEARTBEAT":
            heartbeats[m.get_srcSystem()] += 1
    return sources, targets, heartbeats


class Listener:
    """A tool on a UDP port (``--forward udpout:...``): counts the vehicle HEARTBEATs relayed to it, by sysid."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.heartbeats: Counter[int] = Counter()
        self.stop = threading.Event()
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65535)
            except OSError:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS:
                    self.heartbeats[m.get_srcSystem()] += 1

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.sock.close()


def test_the_paper_fleet_flies_signed_through_one_shared_port_each_tlog_its_own_and_the_budget_holds(tmp_path):
    log = tmp_path / "log"
    tool = Listener()
    try:
        code = fly_cli("fly", str(PAPER5), "--sim", "--sim-shared-port", "--speedup", str(FLY_SPEEDUP),
                       "--forward", f"udpout:127.0.0.1:{tool.port}",
                       "--signing-key", "one key for the swarm", "--yes", "--log", str(log))
    finally:
        tool.close()
    s = summary(log)
    assert code == 0 and s["status"] == "completed", s["reason"]
    mission = load_mission(PAPER5)
    ids = [v.id for v in mission.vehicles]
    for vid in ids:
        assert s["vehicles"][vid]["peak_tracking_error"] <= s["tracking_limit"], vid
    # one physical link carries the fleet
    assert len({s["vehicles"][v]["connection"] for v in ids}) == 1
    (link,) = s["links"].values()
    assert link["vehicles"] == ids
    sysids = {vid: s["vehicles"][vid]["sysid"] for vid in ids}
    assert sorted(sysids.values()) == [1, 2, 3, 4, 5]
    for vid, sysid in sysids.items():
        sources, targets, heartbeats = tlog_traffic(log / f"{vid}.tlog")
        # only this vehicle's traffic: what it sent, and what the GCS sent to it (or to every vehicle on the link)
        assert set(sources) == {sysid, 255}, (vid, sources)
        assert set(targets) <= {sysid, 0, None}, (vid, targets)
        assert targets[sysid] >= s["vehicles"][vid]["setpoints_sent"] > 50, (vid, targets)  # its setpoints and commands
        # --forward relayed each vehicle once: never more of its HEARTBEATs than it sent
        assert 0 < tool.heartbeats[sysid] <= heartbeats[sysid], (vid, tool.heartbeats, heartbeats)
    # signing on the one link: every vehicle's packets checked with the link's key, none rejected
    for vid in ids:
        assert s["vehicles"][vid]["signing"]["good"] > 0 and s["vehicles"][vid]["signing"]["bad_signature"] == 0, vid
    # bytes per vehicle during the mission: both ways, plausible (a signed setpoint is 78 bytes at the rate flown x speedup,
    # less the ticks a starved ground station skipped: one scheduler for the fleet, never sent late in a burst)
    skipped = s["setpoint_timing"]["skipped_ticks"]
    sent = float(np.mean([s["vehicles"][v]["setpoints_sent"] for v in ids]))
    sent_fraction = sent / (sent + skipped)
    rate = s["options"]["rate"]
    assert s["options"]["rate_choice"]["source"] == "plan"
    setpoint_Bps = 78 * rate * FLY_SPEEDUP * sent_fraction
    for vid in ids:
        t = s["vehicles"][vid]["traffic"]
        assert 0.8 * setpoint_Bps <= t["mission"]["up_Bps"] <= 1.5 * setpoint_Bps, (vid, t)
        assert t["mission"]["down_Bps"] > 0.0, (vid, t)  # its telemetry: against the prediction below, per link
        assert t["up"]["peak_Bps"] >= t["mission"]["up_Bps"] * 0.9 and t["up"]["packets"] > 0, (vid, t)
    # the link is the sum of its vehicles (the broadcasts once), and the prediction matches what was counted
    mission_link = link["mission"]
    assert mission_link["up_Bps"] <= sum(s["vehicles"][v]["traffic"]["mission"]["up_Bps"] for v in ids)
    predicted = link["predicted"]
    for way in ("up", "down"):
        counted, said = mission_link[f"{way}_Bps"], predicted[f"{way}_Bps"] * (sent_fraction if way == "up" else 1.0)
        assert abs(said - counted) <= PREDICTION_WITHIN * counted, (way, said, counted)
    # gcs-tau report shows the link's figures
    assert f"link {s['vehicles']['uav1']['connection']} (uav1, uav2, uav3, uav4, uav5): mission " in format_summary(s)


def test_px4s_default_streams_are_turned_down_for_the_flight_and_put_back_and_the_budget_holds(tmp_path):
    """The simulated PX4 streams what PX4 1.15's offboard link does (~14 kB/s a vehicle unasked):
    the flight turns it down to what it reads, predicts that, and puts the defaults back at the end."""
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--autopilot", "px4",
                   "--speedup", str(FLY_SPEEDUP), "--yes", "--log", str(log))
    s = summary(log)
    assert code == 0 and s["status"] == "completed", s["reason"]
    (link,) = s["links"].values()
    for way in ("up", "down"):
        counted, said = link["mission"][f"{way}_Bps"], link["predicted"][f"{way}_Bps"]
        assert abs(said - counted) <= PREDICTION_WITHIN * counted, (way, said, counted)
    events = read_events(log)
    quieted = {e["vehicle"]: e for e in events if e["event"] == "streams quieted"}
    restored = {e["vehicle"]: e for e in events if e["event"] == "streams restored"}
    ids = list(s["vehicles"])
    assert set(quieted) == set(restored) == set(ids)
    for vid in ids:
        assert {"ODOMETRY", "HIGHRES_IMU", "ATTITUDE_QUATERNION"} <= set(quieted[vid]["accepted"]), quieted[vid]
        # what was set is back at the autopilot's defaults (the simulated PX4 refuses the messages it never sends)
        assert set(quieted[vid]["accepted"]) | set(CHECK_RATES_HZ) <= set(restored[vid]["accepted"]), restored[vid]


def test_a_fleet_needing_more_than_its_link_carries_is_refused_before_anything_is_armed(tmp_path):
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--speedup", str(FLY_SPEEDUP),
                   "--link-capacity", "2000", "--yes", "--log", str(log))
    assert_refused_by_the_link_budget(log, code, "2000", "1600")


def test_the_refusal_names_the_setpoint_rate_that_would_fit(tmp_path):
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--speedup", "1", "--rate", "20",
                   "--link-capacity", "4500", "--yes", "--log", str(log))
    s = summary(log)
    assert code == 1 and s["status"] == "refused"
    # 5 vehicles need 7955 B/s at --rate 20 (their telemetry 1428 B/s down); 80 % of 4500 leaves room for 6.6 Hz (at or above ArduCopter's 4 Hz) of setpoints
    assert "needs 7955 B/s (6527 up, 1428 down) at 20 Hz setpoints" in s["reason"]
    assert "setpoints at 6.6 Hz would fit (--rate)" in s["reason"]
    assert s["links"] == {}  # refused before any link was opened


def test_a_vehicle_missing_from_its_shared_link_is_named_with_the_sysids_seen(tmp_path, sim_fleet):
    plan_path = plan_copy(tmp_path)
    spawns = spawns_for_plan(load_plan(plan_path))[:4]  # uav5 never powers on
    fleet = sim_fleet(spawns, speedup=1.0, shared_port=True)  # a fleet file flies real time
    url = fleet.vehicles[0].connection
    assert all(v.connection == url for v in fleet.vehicles)
    lines = ["vehicles:"] + [f"  uav{k}: {{connect: \"{url}\", sysid: {k}}}" for k in range(1, 6)]
    (tmp_path / "fleet.yaml").write_text("\n".join(lines) + "\n")
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_path), "--fleet", str(tmp_path / "fleet.yaml"), "--yes", "--log", str(log))
    s = summary(log)
    assert code == 1 and s["status"] == "refused"
    assert f"uav5: no HEARTBEAT from sysid 5 on the shared link {url}" in s["reason"]
    assert "(sysids seen there: 1, 2, 3, 4)" in s["reason"]
    assert "uav1" not in s["reason"]


@pytest.mark.parametrize("fault", ["silent", "heartbeats only"])
def test_a_shared_link_that_loses_one_vehicle_aborts_naming_it_and_the_others_are_judged_unaffected(fault, tmp_path):
    """Issue 25 test 6(d): five simulated vehicles on one UDP port; in the mission, uav3 falls silent (and deaf), or keeps sending its HEARTBEATs (and hearing) but no
    telemetry: no position, so it cannot be monitored and counts as lost too. The link stays alive
    (the others keep speaking on it) and the monitor judges each vehicle by its own sysid's
    traffic: the flight aborts naming uav3 alone, the others take the abort action and confirm it,
    and their tracking is measured to the abort without a gap. At the mission's own tolerance: the fleet is
    lock-stepped to the stream (a GCS stall once put a vehicle 0.51 m behind before any fault, load 9 on 2 cores)."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    change = {"drop_link_at": LOST_AT} if fault == "silent" else {"mute_streams_at": LOST_AT}
    spawns = [replace(s, **change) if s.name == "uav3" else s for s in spawns_for_plan(plan)]
    log = tmp_path / "log"
    r = fly_sim(plan, FlyOptions(speedup=FLY_SPEEDUP, abort_action="hold"), log,
                plan_text=text, verdict=verdict, spawns=spawns, sim_shared_port=True)
    s = summary(log)
    assert r.status == "aborted" and r.exit_code == 1
    (link,) = s["links"].values()
    ids = list(s["vehicles"])
    assert link["vehicles"] == ids and len({v["connection"] for v in s["vehicles"].values()}) == 1
    # only the lost vehicle is named lost
    lost = s["abort_reason"].split(" (timeout")[0]
    said = "silent for " if fault == "silent" else "reports no position for "
    assert lost.startswith(f"link lost: uav3 {said}") and [v for v in ids if v in lost] == ["uav3"], s["abort_reason"]
    t_abort = s["abort_mission_time"]
    assert 0.0 < t_abort < s["arrival_time"]
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        assert ab["action"] == "hold", vid
        if vid == "uav3" and fault == "silent":  # unreachable: commanded, retried, reported
            assert not ab["acknowledged"] and ab["attempts"] == ABORT_ATTEMPTS
            continue
        # the others (and a uav3 that still hears) heard the abort on the same link and hold
        assert ab["accepted"] and ab["confirmed"] and ab["mode"] == HOLD_MODE[v["autopilot"]], vid
        assert HOLD_MODE[v["autopilot"]] in set(sim_track(log, vid)["mode"]), vid
        if vid != "uav3":  # and were tracked as before, within the limit
            assert v["peak_tracking_error"] <= s["tracking_limit"] and v["rms_tracking_error"] is not None, vid
    for vid in ids:
        t = read_track(log / "track" / f"{vid}.csv").t
        flown = t[(t >= 0.0) & (t <= t_abort)]
        if vid == "uav3":  # its track ends when its reports stopped, a link timeout before the abort
            assert flown[-1] < t_abort - 1.0, (vid, flown[-1], t_abort)
            continue
        # samples to the abort without a gap
        assert flown[-1] > t_abort - 0.5 and np.diff(flown).max() < 0.5, (vid, np.diff(flown).max())
    assert event_names(log).count("abort result") == 5
