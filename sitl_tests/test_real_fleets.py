"""Real flight stacks: fleets of ArduCopter 4.6 SITL and PX4 1.15 SIH vehicles fly crossing paths,
together (mixed), a saved plan again (replay), and abort on a real deviation (wind).

The fleets are booted while the rest of the suite runs (``sitl_tests/conftest.py``); every test
starts with its vehicles on the ground, disarmed, and builds its mission from where they stand
(``realfleet.RealFleet.mission``: each to the antipode of its ring position, every path through
the centre). Each test asserts on its flight log and keeps its figures for the session summary.

The order matters: each flight moves its vehicles half way round the ring, and the ArduCopter
and PX4 vehicles stand 60 deg apart only while both fleets have flown as many times (an even
difference): the mixed fleet flies after one crossing of each, the tests of one fleet alone after it.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from flyhelp import assert_log_complete, event_names, fly_cli
from realfleet import AC_RMS, PX4_RMS, PX4_SPREAD
from realflight import flight_figures, fly_real

from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_csv_columns, read_events, read_summary, read_track
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sitl.probe import Probe, sih_sensors_failing
from gcs_tau.sitl.ring import AC_TOLERANCE, ORIGIN, PX4_TOLERANCE, crossing_mission, ring_mission

AC_PASS_RMS = 0.3
"""m: what ArduCopter SITL keeps flying the pass mission (its peaks are near the limits)."""

pytestmark = [pytest.mark.timeout(420), pytest.mark.xdist_group("real-stacks")]

def fly_crossing(fleet, vehicles, tmp_path, name, tolerance, *extra, prepare=None):
    """A crossing of ``vehicles`` from where they stand, landed at the goals; flown again once if a
    stack starved (:func:`realflight.fly_real`); ``prepare()`` before each flight. Returns ``(exit code, log)``."""
    def fly(folder, log):
        if prepare is not None:
            prepare()
        mission = ring_mission(folder / f"{name}.yaml", name, vehicles, tolerance=tolerance)
        return fly_cli("fly", str(mission), *fleet.connect_args(vehicles), "--yes", "--end", "land", "--log", str(log), *extra)

    return fly_real(fleet, vehicles, tmp_path, fly)


def assert_nominal(log, fig, *, rms, tolerance, spread=0.5):
    """A nominal flight: completed, every vehicle on track and arrived together (the summary's
    arrival spread below ``spread`` s: issue 10's 0.5 s, :data:`PX4_SPREAD` for PX4 SIH with its
    defaults), separation kept."""
    s = read_summary(log)
    assert fig["status"] == "completed", fig["reason"]
    for vid, v in fig["vehicles"].items():
        assert v["rms"] <= rms, (vid, v)
        assert v["max"] <= tolerance, (vid, v)
        assert v["end_error"] <= tolerance, (vid, v)
    assert fig["arrival_spread"] < spread, fig
    # the flown separation keeps the margin the plan reserved for the tracking tolerance
    assert fig["flown_separation"] >= s["safe_distance"]
    assert fig["flown_separation"] >= fig["planned_separation"] - 2 * tolerance
    assert "landed" in event_names(log)
    assert_log_complete(log, list(fig["vehicles"]))


def test_three_ardupilot_sitl_vehicles_fly_crossing_paths(ardupilot_fleet, tmp_path, real_figures):
    code, log = fly_crossing(ardupilot_fleet, ardupilot_fleet.vehicles, tmp_path, "ac-cross", AC_TOLERANCE)
    fig = flight_figures(log)
    real_figures("3 ArduCopter SITL, crossing", fig)
    assert code == 0
    assert_nominal(log, fig, rms=AC_RMS, tolerance=AC_TOLERANCE)
    assert {v["autopilot"] for v in fig["vehicles"].values()} == {"ardupilot"}
    # each vehicle followed the plan in GUIDED
    for vid in fig["vehicles"]:
        assert "GUIDED" in set(read_track(log / "track" / f"{vid}.csv").mode)


def test_three_px4_sih_vehicles_fly_crossing_paths(px4_fleet, tmp_path, real_figures):
    code, log = fly_crossing(px4_fleet, px4_fleet.vehicles, tmp_path, "px4-cross", PX4_TOLERANCE)
    fig = flight_figures(log)
    real_figures("3 PX4 SIH, crossing", fig)
    assert code == 0
    assert_nominal(log, fig, rms=PX4_RMS, tolerance=PX4_TOLERANCE, spread=PX4_SPREAD)
    events = read_events(log)
    # the airframe drag given with --drag-feed-forward was fed forward
    drag = {e["vehicle"]: e["drag_per_s"] for e in events if e["event"] == "drag feed-forward"}
    assert set(drag) == set(fig["vehicles"]) and all(d > 0 for d in drag.values())
    for vid in fig["vehicles"]:
        assert "OFFBOARD" in set(read_track(log / "track" / f"{vid}.csv").mode)


def test_a_mixed_fleet_of_two_ardupilot_and_two_px4_vehicles_flies_one_plan(ardupilot_fleet, px4_fleet, tmp_path, real_figures):
    ac, px = ardupilot_fleet.pick("ac1", "ac2"), px4_fleet.pick("px1", "px2")
    vehicles = [ac[0], px[0], ac[1], px[1]]
    code, log = fly_crossing(ardupilot_fleet, vehicles, tmp_path, "mixed", PX4_TOLERANCE)
    fig = flight_figures(log)
    real_figures("2 ArduCopter + 2 PX4, one plan", fig)
    assert code == 0
    assert {vid: v["autopilot"] for vid, v in fig["vehicles"].items()} == {"ac1": "ardupilot", "px1": "px4", "ac2": "ardupilot", "px2": "px4"}
    assert_nominal(log, fig, rms=PX4_RMS, tolerance=PX4_TOLERANCE, spread=PX4_SPREAD)


def test_a_saved_plan_replays_on_real_vehicles(ardupilot_fleet, tmp_path, real_figures):
    from gcs_tau.cli import main

    vehicles = ardupilot_fleet.vehicles
    mission = ring_mission(tmp_path / "replay.yaml", "replay", vehicles, tolerance=AC_TOLERANCE)
    plan = tmp_path / "plan.json"
    assert main(["plan", str(mission), "-o", str(plan)]) == 0
    log = tmp_path / "log"
    code = fly_cli("replay", str(plan), *ardupilot_fleet.connect_args(vehicles), "--yes", "--end", "land", "--log", str(log))
    fig = flight_figures(log)
    real_figures("replay of a saved plan, 3 ArduCopter", fig)
    assert code == 0
    s = read_summary(log)
    assert s["command"] == "replay" and (log / "plan.json").read_bytes() == plan.read_bytes()
    assert_nominal(log, fig, rms=AC_RMS, tolerance=AC_TOLERANCE)
    # the setpoints sent are the saved plan's, at its mission times
    saved = load_plan(plan)
    for vid in fig["vehicles"]:
        c = read_csv_columns(log / "setpoints" / f"{vid}.csv")
        rows = [i for i, t in enumerate(c["t"]) if 0.0 <= float(t) <= saved.mission.arrival_time]
        t = np.array([float(c["t"][i]) for i in rows])
        sent = np.array([[float(c[k][i]) for k in ("x", "y", "z")] for i in rows])
        assert len(rows) > 0.95 * saved.mission.arrival_time * float(s["options"]["rate"])  # the rate the flight chose
        assert np.allclose(sent, saved.trajectories[vid].state(t)[0], atol=1e-6)


def test_three_ardupilot_sitl_vehicles_fly_through_their_via_points_at_speed(ardupilot_fleet, tmp_path, real_figures):
    """``via_mode: pass`` on real ArduCopter: each vehicle to its antipode through a via point 3 m to
    the left of the centre (two 8.5 m legs, a 41 deg turn) in 8.5 s, shorter than any plan that
    stops there allows (10.03 s bound, 10.1 s the shortest verified; a pass plan verifies from
    7.2 s): every vehicle flies through its via point, at 2.4-3.8 m/s as planned."""
    vehicles = ardupilot_fleet.vehicles
    mission_path = crossing_mission(tmp_path / "ac-pass.yaml", "ac-pass", [(v.id, v.ground) for v in vehicles],
                                    tolerance=AC_TOLERANCE, arrival_time=8.5, via_offset=3.0)
    log = tmp_path / "log"
    code = fly_cli("fly", str(mission_path), *ardupilot_fleet.connect_args(vehicles), "--yes", "--end", "land", "--log", str(log))
    fig = flight_figures(log)
    real_figures("3 ArduCopter SITL, through their via points (pass)", fig)
    assert code == 0
    # faster than the crossing (3-3.8 m/s, 1.6-1.8 m/s^2 peaks): 0.17-0.22 m RMS measured, max 0.24-0.36 m
    assert_nominal(log, fig, rms=AC_PASS_RMS, tolerance=AC_TOLERANCE)
    mission = load_mission(mission_path)
    plan = load_plan(log / "plan.json")
    for vs in mission.vehicles:
        (ps,) = plan.trajectories[vs.id].passes()
        assert ps.distance <= mission.via_tolerance, vs.id
        tr = read_track(log / "track" / f"{vs.id}.csv")
        d = np.linalg.norm(tr.pos - np.asarray(vs.via[0]), axis=1)
        k = int(np.argmin(d))
        # the vehicle itself went by its via point within the tolerance plus its tracking error, when
        # planned, and without stopping (a plan that stops there is at 0 m/s; this one at >= 2.4 m/s)
        assert d[k] <= mission.via_tolerance + fig["vehicles"][vs.id]["max"], (vs.id, d[k])
        assert abs(tr.t[k] - ps.t) < 0.5, (vs.id, tr.t[k], ps.t)
        assert np.linalg.norm(tr.vel[k]) > 1.5, (vs.id, tr.vel[k])


def test_wind_blowing_one_vehicle_off_its_path_aborts_the_flight(ardupilot_fleet, tmp_path, real_figures):
    """A real deviation: a 15 m/s wind on ac2's simulation (ArduCopter SITL's SIM_WIND_SPD, set over its
    second MAVLink port while gcs-tau flies; SIM_WIND_T 1, the same wind at every height: SITL's default
    profile scales it by sqrt(height / 60 m), a fifth at 3 m, which ArduCopter holds within 0.2 m)
    pushes it off its plan; the flight aborts on its tracking error and every vehicle holds (BRAKE).
    The wind stops once the abort is logged."""
    vehicles = ardupilot_fleet.vehicles
    mission = ring_mission(tmp_path / "wind.yaml", "wind", vehicles, tolerance=AC_TOLERANCE)
    log = tmp_path / "log"
    target = ardupilot_fleet.pick("ac2")[0]
    done = threading.Event()
    blew: list[float] = []

    def logged(event: str) -> bool:
        return (log / "events.jsonl").exists() and f'"{event}"' in (log / "events.jsonl").read_text()

    def blow() -> None:
        deadline = time.monotonic() + 240
        while not done.is_set() and time.monotonic() < deadline and not logged("mission start"):
            time.sleep(0.1)
        if done.is_set() or time.monotonic() >= deadline:
            return
        time.sleep(3.0)
        with Probe(target.stack, ORIGIN, port="serial1") as p:
            p.set_param_if("SIM_WIND_T", 1.0)  # no height profile
            p.set_param_if("SIM_WIND_DIR", 90.0)  # from the east
            p.set_param_if("SIM_WIND_SPD", 15.0)
            blew.append(time.monotonic())
            while not done.is_set() and time.monotonic() < deadline and not logged("abort"):
                p.heartbeat()
                time.sleep(0.05)
            p.set_param_if("SIM_WIND_SPD", 0.0)

    th = threading.Thread(target=blow, daemon=True)
    th.start()
    try:
        code = fly_cli("fly", str(mission), *ardupilot_fleet.connect_args(vehicles), "--yes", "--log", str(log))
    finally:
        done.set()
        th.join(10)
    fig = flight_figures(log)
    real_figures("wind on ac2 mid-flight (abort expected)", fig)
    s = read_summary(log)
    assert blew and code == 1 and s["status"] == "aborted"
    assert s["abort_reason"].startswith("tracking error of ac2"), s["abort_reason"]
    for vid, v in s["vehicles"].items():
        assert v["abort_action"]["action"] == "hold" and v["abort_action"]["confirmed"], vid
        assert v["abort_action"]["mode"] == "BRAKE", vid


def test_px4_sih_with_the_px4_sih_profile_tracks_within_0_2_m(px4_fleet, tmp_path, real_figures):
    """The opt-in set-up step (``gcs-tau tune --profile px4-sih``): EKF2 told SIH's real IMU noise and
    tighter position gains; the same crossing then tracks within 0.2 m RMS. PX4's defaults are
    written back afterwards (the fleet is shared)."""
    from gcs_tau.cli import main

    args = px4_fleet.connect_args(drag=False)

    def tune() -> None:  # again before a second flight: a vehicle power-cycled for it boots with PX4's defaults
        assert main(["tune", "--profile", "px4-sih", *args]) == 0

    try:
        code, log = fly_crossing(px4_fleet, px4_fleet.vehicles, tmp_path, "px4-tuned", PX4_TOLERANCE, prepare=tune)
        fig = flight_figures(log)
        real_figures("3 PX4 SIH, crossing, after gcs-tau tune --profile px4-sih", fig)
    finally:
        assert main(["tune", "--profile", "px4-defaults", *args]) == 0
    assert code == 0
    # arrived together: arrival spread 0.01-0.08 s measured
    assert_nominal(log, fig, rms=0.2, tolerance=PX4_TOLERANCE)


def test_a_px4_whose_simulated_barometer_stopped_is_refused_saying_so_and_flies_again_once_power_cycled(px4_fleet, tmp_path):
    """PX4 SIH's simulated sensors can stop (:data:`realfleet.SIH_SENSORS`: seen once after a landing,
    by itself); here px2's ``sensor_baro_sim`` is stopped on purpose. PX4 then says "BARO #0 failed:
    TIMEOUT!" once and fails its pre-arm checks without a reason a later ground station sees: ``fly``
    names the sensor from SYS_STATUS and arms nothing, and the fixtures' ``settle`` power-cycles the
    vehicle, which is then armable again."""
    px = px4_fleet.pick("px2")[0]
    done = px4_fleet.stacks.px4_command(px.stack, "sensor_baro_sim", "stop")
    assert done.returncode == 0, done.stdout + done.stderr
    with Probe(px.stack, ORIGIN) as p:  # PX4 marks its barometer unhealthy ~3 s after the last sample (measured)
        p.wait("SYS_STATUS", lambda m: "barometer" in sih_sensors_failing(m), 20.0)
    # px2 alone: the others have just landed, and PX4 fails its checks for a while after a landing
    # ("Preflight Fail: horizontal velocity unstable", beside two CPU hogs: longer than 3 s)
    mission = ring_mission(tmp_path / "stalled.yaml", "stalled", [px], tolerance=PX4_TOLERANCE)
    log = tmp_path / "log"
    code = fly_cli("fly", str(mission), *px4_fleet.connect_args([px]), "--yes", "--wait-ready", "3", "--log", str(log))
    assert code == 1 and read_summary(log)["status"] == "refused"
    failed = {(e["vehicle"], e["check"]): e["detail"] for e in read_events(log) if e["event"] == "check" and not e["ok"]}
    assert list(failed) == [("px2", "armable")], failed
    assert "SYS_STATUS reports barometer unhealthy" in failed["px2", "armable"]
    assert "arm" not in event_names(log)
    before = len(px4_fleet.restarted)
    px4_fleet.settle()
    assert px4_fleet.restarted[before:] == ["px2: its simulated sensors stopped (SYS_STATUS: barometer unhealthy)"]
    with Probe(px.stack, ORIGIN) as p:  # a fresh boot: every simulated sensor healthy, the pre-arm checks pass
        m = p.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK, 10.0)
        assert sih_sensors_failing(m) == []
