"""Faults: link loss mid-flight, a vehicle refusing to arm, EKF origins away from the mission origin, a stalled ground station.

The flights abort at the mission's own tracking tolerance: the simulated fleet is lock-stepped to the
ground station's stream (``gcs_tau.mavlink.lockstep``), so a GCS starved on a loaded machine costs no tracking."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from flyhelp import (
    FLY_SPEEDUP,
    ROOT,
    as_terminal_job,
    assert_log_complete,
    event_names,
    plan_copy,
    sim_track,
    summary,
    true_positions,
)

from gcs_tau.core import geo
from gcs_tau.flight.log import read_csv_columns, read_events
from gcs_tau.flight.options import ABORT_ATTEMPTS, FlyOptions
from gcs_tau.flight.simflight import fly_sim
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.modes import HOLD_MODE, LAND_MODE
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.sim import spawns_for_plan


def flown(tmp_path, abort="hold", spawn_changes=None, speedup=FLY_SPEEDUP, **kw):
    """The 5-vehicle plan flown on the simulated fleet, ``spawn_changes`` ``{id: {VehicleSpawn field: value}}``
    injecting each vehicle's fault (``drop_link_at``, ``refuse_arm``, ...)."""
    plan, text, verdict = prepare_plan(plan_copy(tmp_path))
    log = tmp_path / "log"
    spawns = [replace(s, **(spawn_changes or {}).get(s.name, {})) for s in spawns_for_plan(plan)]
    r = fly_sim(plan, FlyOptions(speedup=speedup, abort_action=abort), log, plan_text=text,
                verdict=verdict, spawns=spawns, **kw)
    return r, log, plan


@pytest.mark.parametrize("abort", ["hold", "land"])
def test_link_loss_mid_flight_aborts_every_vehicle(abort, tmp_path):
    # uav3 falls silent (and deaf) 35 sim seconds after the fleet started: in the air
    r, log, _ = flown(tmp_path, abort=abort, spawn_changes={"uav3": {"drop_link_at": 35.0}})
    s = summary(log)
    assert r.status == "aborted" and r.exit_code == 1
    assert s["abort_reason"].startswith("link lost: uav3 silent")
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        if vid == "uav3":  # unreachable: commanded, retried, reported
            assert ab["action"] == abort and not ab["acknowledged"] and ab["attempts"] == ABORT_ATTEMPTS
            continue
        ap = v["autopilot"]
        assert ab["action"] == abort and ab["accepted"] and ab["confirmed"], vid
        want = (HOLD_MODE if abort == "hold" else LAND_MODE)[ap]
        assert ab["mode"] == want and want in set(sim_track(log, vid)["mode"]), vid
    names = event_names(log)
    assert names.count("abort result") == 5 and "takeoff" in names
    assert_log_complete(log, list(s["vehicles"]))
    # an honest summary: tracking measured up to the abort (the link loss), not against the plan
    # up to T while the vehicles held where they braked; no arrival figures for a flight that did not arrive
    assert 0.0 < s["abort_mission_time"] < s["arrival_time"]
    for vid, v in s["vehicles"].items():
        assert v["peak_tracking_error"] <= s["tracking_limit"], vid
        assert v["position_error_at_arrival"] is None and v["arrival_time_error"] is None, vid
    # the vehicles were flying when it happened
    assert all(sim_track(log, v)["alt"].max() > 488.0 + 1.5 for v in s["vehicles"])


def test_a_vehicle_refusing_to_arm_keeps_every_vehicle_on_the_ground(tmp_path):
    r, log, _ = flown(tmp_path, spawn_changes={"uav4": {"refuse_arm": True}})
    s = summary(log)
    assert r.status == "refused" and r.exit_code == 1
    assert "arming refused" in s["reason"] and "uav4" in s["reason"]
    names = event_names(log)
    assert "arm refused" in names and "takeoff" not in names
    for vid in s["vehicles"]:
        tr = sim_track(log, vid)
        assert tr["alt"].max() - tr["alt"][0] < 0.05, vid   # nobody left the ground
        assert tr["armed"][-1] == 0, vid                     # and nobody stays armed
    assert_log_complete(log, list(s["vehicles"]))


def test_an_arming_undone_by_the_vehicles_auto_disarm_is_refused_as_such(tmp_path):
    # uav1 disarms itself 2 s after arming (DISARM_DELAY 2) while uav4's arming is retried (TEMPORARILY_REJECTED 3 times)
    r, log, _ = flown(tmp_path, spawn_changes={"uav1": {"params": (("DISARM_DELAY", 2),)},
                                               "uav4": {"autopilot": "px4", "refuse_arm_times": 3}})
    s = summary(log)
    assert r.status == "refused" and s["reason"].startswith("arming refused, no vehicle took off: uav1: arming was accepted but "
                                                            "the vehicle disarmed itself on the ground (auto disarm"), s["reason"]
    assert "ArduPilot DISARM_DELAY" in s["reason"] and "to fly: a faster or less lossy link" in s["reason"]
    assert "uav4" not in s["reason"] and "or a longer DISARM_DELAY" in s["reason"]
    assert "takeoff" not in [e["event"] for e in read_events(log)]


def test_an_arming_temporarily_rejected_is_tried_again_and_the_fleet_flies(tmp_path):
    # a PX4 vehicle answering its first two armings TEMPORARILY_REJECTED (as PX4 SIH once did a minute after booting)
    r, log, _ = flown(tmp_path, spawn_changes={"uav4": {"autopilot": "px4", "refuse_arm_times": 2}})
    s = summary(log)
    assert r.status == "completed", s["reason"]
    retries = [e for e in read_events(log) if e["event"] == "arm retry"]
    assert [e["vehicles"] for e in retries] == [["uav4"], ["uav4"]]
    assert_log_complete(log, list(s["vehicles"]))


def test_vehicles_whose_ekf_origins_differ_from_the_mission_origin_fly_the_right_paths(tmp_path):
    plan, _, _ = prepare_plan(plan_copy(tmp_path))
    m = plan.mission
    o = (m.origin.lat, m.origin.lon, m.origin.alt)
    # every vehicle stands 1.2 m off the point below its start, each in its own direction, and its
    # EKF origin/home is where it stands: the LOCAL_NED offsets differ per vehicle and from the mission's
    changes = {}
    for k, (vid, tr) in enumerate(plan.trajectories.items()):
        a = 2 * math.pi * k / len(plan.trajectories)
        ground = np.array([tr.start[0] + 1.2 * math.cos(a), tr.start[1] + 1.2 * math.sin(a), 0.0])
        lat, lon, alt = geo.local_to_geodetic(ground, o, "enu")
        changes[vid] = {"lat": float(lat), "lon": float(lon), "alt": float(alt)}
    r, log, plan = flown(tmp_path, spawn_changes=changes)
    s = summary(log)
    assert r.status == "completed", s["reason"]
    origins = {vid: (v["ekf_origin"]["lat"], v["ekf_origin"]["lon"]) for vid, v in s["vehicles"].items()}
    assert len(set(origins.values())) == len(origins) and (o[0], o[1]) not in origins.values()
    for vid, tr in plan.trajectories.items():
        # the setpoints sent in the vehicle's own LOCAL_NED differ from the mission-frame plan by its origin offset
        c = read_csv_columns(log / "setpoints" / f"{vid}.csv")
        i = next(j for j, t in enumerate(c["t"]) if float(t) >= 0.0)
        ned = np.array([float(c[k][i]) for k in ("n", "e", "d")])
        eo = s["vehicles"][vid]["ekf_origin"]
        expected = geo.geodetic_to_local(*geo.local_to_geodetic(np.asarray(tr.start), o, "enu"), (eo["lat"], eo["lon"], eo["alt"]), "ned")
        assert np.linalg.norm(ned - expected) < 1e-3
        # and the vehicle really went where the plan says (true state from the simulator)
        final = true_positions(log, vid, o)[-1]
        assert np.linalg.norm(final - np.asarray(tr.goal)) <= float(m.tracking_tolerance), vid
        assert s["vehicles"][vid]["peak_tracking_error"] <= float(m.tracking_tolerance), vid


class _StallOnce:
    """A flight observer that stalls the ground station's one thread for ``seconds`` wall s once, at mission
    time ``at`` (as a GCS starved of the CPU on a loaded machine). ``skipped_by_stall``: the ticks the
    streamer skipped when it woke up from it (counted at the next status, which follows the first tick after it:
    the loop runs the monitor just after a tick), apart from those a loaded machine skips elsewhere in the flight."""

    def __init__(self, at: float, seconds: float) -> None:
        self.at, self.seconds, self.stalled = at, seconds, False
        self._skipped_before: int | None = None
        self.skipped_by_stall: int | None = None

    def status(self, loop, a) -> None:
        if self._skipped_before is not None and self.skipped_by_stall is None:
            self.skipped_by_stall = loop.s.streamer.skipped - self._skipped_before
        if not self.stalled and loop.s.clock.fixed and a.t >= self.at:
            self.stalled = True
            self._skipped_before = loop.s.streamer.skipped
            time.sleep(self.seconds)

    def event(self, name, vehicle, mission_time, detail) -> None:
        pass


def test_a_ground_station_stalled_mid_mission_is_waited_for_and_the_flight_holds_its_tolerance(tmp_path):
    stall = _StallOnce(at=15.0, seconds=1.0)  # mid-mission, the vehicles at cruise speed; 5 vehicle s at speedup 5
    r, log, plan = flown(tmp_path, speedup=5.0, observer=stall)
    s = summary(log)
    assert stall.stalled and r.status == "completed", s["reason"]
    timing = s["setpoint_timing"]
    # the fleet's clock stood at the stream's horizon (2.5 setpoint periods after the last setpoint: 0.125 s at
    # 4 Hz and speedup 5) while the GCS stalled: the GCS went on with the tick due where the fleet stood (the
    # stall's 20 ticks not skipped; at most the 2 it flew past on the horizon's margin), its mission clock moved
    # on by the fleet's wait, as long as the fleet waited. A loaded machine skips a late tick elsewhere in the
    # flight now and then (a tick is 0.05 wall s here: skipped, never sent in a burst): those are not the stall's
    assert stall.skipped_by_stall is not None and stall.skipped_by_stall <= 2, stall.skipped_by_stall
    assert timing["skipped_ticks"] >= stall.skipped_by_stall and timing["lockstep_waits"] >= 1 and timing["lockstep_wait_s"] >= 0.8
    clock = json.loads((log / "sim" / "clock.json").read_text())
    # the fleet's own reckoning of its wait agrees within two setpoint periods (0.1 wall s here); the loop follows the rest
    assert clock["dropped_horizons"] == 0 and abs(clock["held"] - timing["lockstep_wait_s"]) <= 0.1, (clock, timing)
    tolerance = float(plan.mission.tracking_tolerance)
    for vid, v in s["vehicles"].items():
        assert v["peak_tracking_error"] <= tolerance, vid
        assert abs(v["arrival_time_error"]) <= 0.1, vid


def test_ctrl_c_in_a_terminal_mid_mission_aborts_every_vehicle(tmp_path):
    """Ctrl-C as a terminal sends it: SIGINT to the whole foreground job (``gcs-tau fly`` and every
    process it started), whose output goes through ``| tee``, which dies of the same Ctrl-C. The
    simulated fleet outlives it, every vehicle gets and confirms the abort, and the events reach
    the log although nobody reads the output any more. Only the job's own process group is
    signalled, never the test runner."""
    log = tmp_path / "log"
    cmd = [sys.executable, "-m", "gcs_tau", "fly", str(plan_copy(tmp_path)), "--sim", "--speedup", str(FLY_SPEEDUP),
           "--yes", "--log", str(log)]
    job = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True, cwd=ROOT,
                           preexec_fn=as_terminal_job)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and job.poll() is None:
            events = log / "events.jsonl"
            if events.exists() and '"mission start"' in events.read_text():
                break
            time.sleep(0.05)
        assert job.poll() is None, "the flight ended before the mission started"
        time.sleep(1.0)
        job.stdout.close()  # the reader (| tee) is gone: every write of gcs-tau now fails
        os.killpg(job.pid, signal.SIGINT)
        code = job.wait(timeout=120)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
            job.wait()
    s = summary(log)
    assert code == 1 and s["status"] == "aborted" and s["abort_reason"] == "operator interrupt (Ctrl-C)"
    for vid, v in s["vehicles"].items():
        assert v["abort_action"]["action"] == "hold" and v["abort_action"]["confirmed"], vid
        assert v["abort_action"]["mode"] == HOLD_MODE[v["autopilot"]]
        assert HOLD_MODE[v["autopilot"]] in set(sim_track(log, vid)["mode"]), vid  # the simulator saw it too
    assert event_names(log).count("abort result") == 5
    assert_log_complete(log, list(s["vehicles"]))


def _rest_positions(fleet, origin, frame: str, wall_s: float) -> dict[str, list[np.ndarray]]:
    """Every simulated vehicle's GLOBAL_POSITION_INT (mission frame, m) for ``wall_s`` wall seconds, read as a
    second ground station would (its own connection per vehicle, heartbeats sent)."""
    conns = {v.name: (v.sysid, mavutil.mavlink_connection(v.connection, source_system=250, source_component=190,
                                                          autoreconnect=False)) for v in fleet.vehicles}
    out: dict[str, list[np.ndarray]] = {name: [] for name in conns}
    try:
        deadline = time.monotonic() + wall_s
        beat = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - beat >= 0.5:
                beat = time.monotonic()
                for _sysid, conn in conns.values():
                    conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            for name, (sysid, conn) in conns.items():
                while (m := conn.recv_match(type="GLOBAL_POSITION_INT", blocking=False)) is not None:
                    if m.get_srcSystem() == sysid:
                        out[name].append(np.asarray(geo.geodetic_to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, origin, frame), float))
            time.sleep(0.02)
    finally:
        for _sysid, conn in conns.values():
            conn.close()
    return out


def test_a_killed_ground_station_leaves_each_ardupilot_following_its_last_setpoint_for_1_s_only(sim_fleet, tmp_path):
    """``fly`` SIGKILLed as the vehicles speed up: ArduCopter moves its GUIDED target on with the last
    setpoint's velocity and acceleration until ``GUID_TIMEOUT``, which ``fly`` set to 1 s for the flight
    (3 s by default: there uav1 would rest ~5 m past where it was, 1 m now). Each vehicle rests within
    what 1 s of its plan's velocity and acceleration takes it from where the plan was at the kill."""
    plan_path = plan_copy(tmp_path)
    plan, _text, _verdict = prepare_plan(plan_path)
    fleet = sim_fleet(spawns_for_plan(plan), speedup=FLY_SPEEDUP, lockstep=True)
    log = tmp_path / "log"
    # fly's own code in its own process (SIGKILLed below), the simulated fleet sped up (the CLI's --speedup is --sim's)
    child = ("import sys, io; from gcs_tau.flight.flight import fly; from gcs_tau.flight.console import Console; "
             "from gcs_tau.flight.fleetfile import FleetEntry; from gcs_tau.flight.options import FlyOptions; "
             "from gcs_tau.planning.flyable import prepare_plan; plan, text, verdict = prepare_plan(sys.argv[1]); "
             "fleet = {a.split('=')[0]: FleetEntry(a.split('=')[0], a.split('=', 1)[1].rsplit('@', 1)[0], None, int(a.rsplit('@', 1)[1])) "
             "for a in sys.argv[4:]}; "
             "fly(plan, fleet, FlyOptions(speedup=float(sys.argv[3])), sys.argv[2], plan_text=text, verdict=verdict, "
             "console=Console(io.StringIO()), follow_vehicle_clock=True, lockstep=True)")
    cmd = [sys.executable, "-c", child, str(plan_path), str(log), str(FLY_SPEEDUP),
           *[f"{v.name}={v.connection}@{v.sysid}" for v in fleet.vehicles]]
    job = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and job.poll() is None:
            if (log / "events.jsonl").exists() and '"mission start"' in (log / "events.jsonl").read_text():
                break
            time.sleep(0.05)
        assert job.poll() is None, "the flight ended before the mission started"
        time.sleep(2.5 / FLY_SPEEDUP)  # mission time ~2.5 s: uav1 at 1 m/s, speeding up at 0.7 m/s^2
        job.kill()
        killed = time.time()
        job.wait(30)
    finally:
        if job.poll() is None:
            job.kill()
            job.wait()
    events = read_events(log)
    timeouts = {e["vehicle"]: (e["was"], e["now"]) for e in events if e["event"] == "setpoint timeout"}
    assert timeouts == dict.fromkeys(plan.trajectories, (3.0, 1.0))
    epoch = next(e["epoch_unix"] for e in events if e["event"] == "epoch")
    t_kill = (killed - epoch) * FLY_SPEEDUP  # mission s: the last setpoint went out at most this late
    o = plan.mission.origin
    rows = _rest_positions(fleet, (o.lat, o.lon, o.alt), plan.mission.frame, 4.0 / FLY_SPEEDUP + 2.0)  # 1 s on, then braked: at rest
    for vid, traj in plan.trajectories.items():
        t = np.linspace(t_kill - 0.5, t_kill, 11)
        pos, vel, acc = traj.state(t)
        reach = float(np.max(np.linalg.norm(vel, axis=1) + 0.5 * np.linalg.norm(acc, axis=1)))  # 1 s of extrapolation
        rest = rows[vid][-1]
        last = np.array(rows[vid][-max(3, len(rows[vid]) // 4):])  # the last half second or so
        assert np.ptp(last, axis=0).max() < 0.1, (vid, last)  # at rest
        moved = float(np.min(np.linalg.norm(pos - rest, axis=1)))
        assert moved <= reach + 0.3, (vid, moved, reach)
