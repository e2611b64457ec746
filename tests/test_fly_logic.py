"""The pure logic of a flight: mission clock, tick schedule, checks, live monitor, timing, timeline."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.flight.checks import TERMINATED, preflight_checks, waiting_for
from gcs_tau.flight.clock import MissionClock, VehicleClockMap
from gcs_tau.flight.monitor import Sample, assess, closest_pair, predicted
from gcs_tau.flight.options import FlightLimits, FlyOptions
from gcs_tau.flight.streaming import TickScheduler
from gcs_tau.flight.summary import longest_gap_ms, timing_stats
from gcs_tau.flight.table import TickGrid
from gcs_tau.flight.timeline import timeline
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import mode_name, mode_number
from gcs_tau.mavlink.state import GeoPoint, Position, VehicleState


class FakeTime:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_mission_clock_runs_speedup_times_faster():
    now = FakeTime()
    c = MissionClock(4.0, now)
    now.t += 2.5
    assert c.mission_time() == pytest.approx(10.0)
    assert c.wall_at(10.0) == pytest.approx(now.t)
    c.fix(now.t + 1.0)
    assert c.mission_time() == pytest.approx(-4.0) and c.fixed


def test_ticks_are_on_the_grid_and_late_ticks_are_skipped_not_burst():
    now = FakeTime(0.0)
    clock = MissionClock(1.0, now)
    s = TickScheduler(clock, TickGrid(20.0))
    assert s.due(0.0) == (0, 0.0)
    assert s.due(0.01) is None
    assert s.due(0.05)[0] == 1
    # the caller oversleeps by three periods: one tick, the latest, and three skipped
    k, deadline = s.due(0.2 + 1e-4)
    assert k == 4 and deadline == pytest.approx(0.2) and s.skipped == 2
    assert s.due(0.2 + 2e-4) is None
    assert s.deadline() == pytest.approx(0.25)
    # many small sleeps never drift: deadlines stay at k / rate
    for k in range(5, 2000):
        got = s.due(k / 20.0 + 3e-4)
        assert got[0] == k and got[1] == pytest.approx(k / 20.0, abs=1e-9)


def test_shifting_the_epoch_keeps_the_grid():
    now = FakeTime(0.0)
    clock = MissionClock(2.0, now)
    s = TickScheduler(clock, TickGrid(10.0))
    assert s.due(0.0) == (0, 0.0)
    before = s.deadline()  # tick 1, 0.05 wall s (0.1 mission s) after the epoch
    s.shift_epoch(37)
    # mission time 0 is now 37 ticks (3.7 mission s, 1.85 wall s) later ...
    assert clock.mission_time(0.0) == pytest.approx(-3.7)
    assert clock.wall_at(0.0) == pytest.approx(1.85)
    # ... and the wall-clock grid stays where it was: the next tick keeps its deadline, numbered 37 lower
    assert s.due(before + 1e-6) == (-36, pytest.approx(before))
    assert s.due(before + 0.05 + 1e-6) == (-35, pytest.approx(before + 0.05)) and s.skipped == 0
    assert s.deadline(0) == pytest.approx(1.85)


PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def good_state(**kw) -> VehicleState:
    st = VehicleState(sysid=1, compid=1, autopilot="ardupilot", heartbeat_autopilot=3, last_heartbeat=1.0, last_rx=1.0, heartbeats=3,
                      position=Position(47.0, 8.0, 488.0, 0.0, 0, 0, 0, 1.0, 1.0), gps_fix_type=3, gps_satellites=10,
                      battery_remaining=90, origin=GeoPoint(47.0, 8.0, 488.0), home=GeoPoint(47.0, 8.0, 488.0))
    for k, v in kw.items():
        setattr(st, k, v)
    return st


def checks(state, position=(0.5, 0.5, 0.0), start=(0.0, 0.0, 10.0), rx_age=0.1, forced_autopilot=None, **opts):
    res = preflight_checks("uav1", state, start=np.array(start), frame="enu", position=None if position is None else np.array(position),
                           rx_age=rx_age, opts=FlyOptions(**opts), forced_autopilot=forced_autopilot)
    return {c.check: c for c in res}


def test_a_good_vehicle_passes_every_check():
    res = checks(good_state())
    assert all(c.ok for c in res.values()), [c for c in res.values() if not c.ok]
    assert set(res) == {"link", "autopilot", "position estimate", "battery", "armable", "not armed", "at start", "start above"}


@pytest.mark.parametrize("change,check,text", [
    (dict(rx_age=5.0), "link", "5.0 s"),
    (dict(state=dict(autopilot=None, heartbeat_autopilot=0)), "autopilot", "neither ArduPilot nor PX4"),
    (dict(state=dict(gps_fix_type=2)), "position estimate", "GPS fix type 2"),
    (dict(state=dict(origin=None)), "position estimate", "EKF origin not set"),
    (dict(state=dict(sensors_present=mavlink.MAV_SYS_STATUS_SENSOR_GPS, sensors_enabled=mavlink.MAV_SYS_STATUS_SENSOR_GPS, sensors_health=0)), "position estimate", "unhealthy"),
    (dict(state=dict(battery_remaining=20)), "battery", "20%"),
    (dict(state=dict(battery_remaining=-1)), "battery", "unknown"),
    (dict(state=dict(base_mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED)), "not armed", "armed already"),
    (dict(state=dict(sensors_present=PREARM, sensors_health=0, statustexts=["PreArm: Need Position Estimate", "EKF3 IMU0 origin set"])),
     "armable", "pre-arm checks fail: PreArm: Need Position Estimate"),
    (dict(position=(3.0, 0.0, 0.0)), "at start", "3.00 m"),
    (dict(position=None), "at start", "unknown"),
    (dict(position=(0.0, 0.0, 9.5)), "start above", "0.50 m"),
])
def test_each_failing_check_is_reported_with_its_reason(change, check, text):
    state = good_state(**change.pop("state", {}))
    res = checks(state, **change)
    failed = [c for c in res.values() if not c.ok]
    assert [c.check for c in failed] == [check]
    assert text in failed[0].detail and failed[0].vehicle == "uav1"


def test_a_vehicle_reporting_its_prearm_checks_passing_is_armable():
    assert checks(good_state(sensors_present=PREARM, sensors_health=PREARM))["armable"].detail == "pre-arm checks pass"
    assert checks(good_state())["armable"].detail == "pre-arm checks not reported"


def test_a_px4_vehicle_is_armable_only_when_its_prearm_health_bit_says_so():
    # PX4 1.15 SIH never sets the PREARM_CHECK present bit, only the health bit once its arming checks pass
    assert not checks(good_state(autopilot="px4", heartbeat_autopilot=12))["armable"].ok
    assert checks(good_state(autopilot="px4", heartbeat_autopilot=12, sensors_health=PREARM))["armable"].ok
    assert "armable" in waits(good_state(autopilot="px4", heartbeat_autopilot=12))


def test_a_px4_whose_prearm_checks_fail_silently_is_told_by_the_sensors_its_sys_status_reports_unhealthy():
    # SYS_STATUS of a real PX4 1.15 SIH, healthy, then after its simulated barometer stopped (measured):
    # PX4 said "BARO #0 failed: TIMEOUT!" once, before this GCS connected, and no refusal since
    px4 = dict(autopilot="px4", heartbeat_autopilot=12)
    healthy = good_state(**px4, sensors_present=0x220002D, sensors_enabled=0x221002D, sensors_health=0x3220803F)
    assert healthy.unhealthy_sensors == [] and checks(healthy)["armable"].detail == "pre-arm checks pass"
    stalled = good_state(**px4, sensors_present=0x200029, sensors_enabled=0x21002D, sensors_health=0x22208033 & ~PREARM)
    assert checks(stalled)["armable"].detail == "pre-arm checks fail: SYS_STATUS reports barometer unhealthy"
    stalled.statustexts.append("Preflight Fail: Compass Sensor 0 missing")
    assert checks(stalled)["armable"].detail == ("pre-arm checks fail: Preflight Fail: Compass Sensor 0 missing; "
                                                 "SYS_STATUS reports barometer unhealthy")
    assert checks(good_state(**px4))["armable"].detail == "pre-arm checks fail (no reason sent)"


def waits(state, position_age=0.1, local_age=0.1, min_battery=30.0):
    return waiting_for(state, position_age=position_age, local_age=local_age, link_timeout=2.0, min_battery=min_battery)


def test_readiness_names_what_each_vehicle_still_waits_for():
    assert waits(good_state(sensors_present=PREARM, sensors_health=PREARM)) == []
    # ArduCopter SITL ~20 s after boot: GPS fix, its attitude-only GLOBAL_POSITION_INT, no EKF origin, no
    # LOCAL_POSITION_NED yet (EKF3 not using GPS), pre-arm failing
    booting = good_state(origin=None, home=None, sensors_present=PREARM, sensors_health=0, battery_remaining=None)
    assert waits(booting, local_age=float("inf")) == ["EKF origin", "home", "position estimate", "battery", "armable"]
    assert waits(booting, local_age=float("inf"), min_battery=0) == ["EKF origin", "home", "position estimate", "armable"]
    # a stale position (older than the link timeout) is no estimate; no heartbeat, no fix
    assert waits(good_state(gps_fix_type=2, heartbeats=0), position_age=5.0) == ["heartbeat", "GPS fix", "position estimate"]


def test_a_vehicle_still_armed_after_its_landing_is_waited_for_until_it_disarms():
    # `fly` ends once every vehicle reports MAV_LANDED_STATE_ON_GROUND; PX4 disarms ~2 s later
    # (COM_DISARM_LAND): a `fly` started at once waits for that instead of refusing "armed already"
    ready = dict(sensors_present=PREARM, sensors_health=PREARM)
    armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert waits(good_state(base_mode=armed, landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND, **ready)) == ["disarmed"]
    assert waits(good_state(base_mode=0, landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND, **ready)) == []
    # armed, and no EXTENDED_SYS_STATE yet (`fly` looks first 0.05 s after connecting): waited for too
    assert waits(good_state(base_mode=armed, **ready)) == ["disarmed"]
    # armed in the air (or not saying): not waited for, the pre-flight checks refuse it
    in_air = good_state(base_mode=armed, landed_state=mavlink.MAV_LANDED_STATE_IN_AIR, **ready)
    assert waits(in_air) == [] and not checks(in_air)["not armed"].ok


def test_a_vehicle_in_flight_termination_is_not_ready_and_not_armable():
    # PX4 flight termination: main mode 10, HEARTBEAT custom_mode 655360, system_status MAV_STATE_FLIGHT_TERMINATION
    px4 = dict(autopilot="px4", heartbeat_autopilot=12, sensors_health=PREARM)
    assert mode_name("px4", 655360) == "TERMINATION"
    terminated = good_state(custom_mode=655360, **px4)
    assert waits(terminated) == [TERMINATED]
    armable = checks(terminated)["armable"]
    assert not armable.ok and "flight termination (mode TERMINATION)" in armable.detail
    # MAV_STATE_FLIGHT_TERMINATION says the same for any autopilot
    assert waits(good_state(system_status=mavlink.MAV_STATE_FLIGHT_TERMINATION)) == [TERMINATED]
    assert waits(good_state(custom_mode=mode_number("px4", "LOITER"), **px4)) == []


def test_battery_check_can_be_disabled():
    assert checks(good_state(battery_remaining=-1), min_battery=0)["battery"].ok


def test_autopilot_option_must_agree_with_the_heartbeat():
    # the HEARTBEAT says ArduPilot (autopilot=3), --autopilot uav1=px4 says otherwise: refused
    wrong = checks(good_state(), forced_autopilot="px4")["autopilot"]
    assert not wrong.ok and wrong.detail == "HEARTBEAT says ardupilot but --autopilot says px4"
    assert checks(good_state(), forced_autopilot="ardupilot")["autopilot"].ok
    # a HEARTBEAT that does not tell (MAV_AUTOPILOT_GENERIC): the link takes --autopilot, the check accepts it
    assert checks(good_state(autopilot="px4", heartbeat_autopilot=mavlink.MAV_AUTOPILOT_GENERIC), forced_autopilot="px4")["autopilot"].ok


def test_the_tracking_limit_is_the_missions_tolerance_unless_given():
    assert FlightLimits.of(FlyOptions(), 0.75).tracking == 0.75
    assert FlightLimits.of(FlyOptions(max_tracking_error=1.5), 0.75).tracking == 1.5


def test_every_vehicle_holds_within_half_the_tracking_limit_before_the_start():
    # it starts with at least half the error the monitor aborts on in hand
    assert FlightLimits.of(FlyOptions(), 1.5).hold == 0.75
    assert FlightLimits.of(FlyOptions(max_tracking_error=0.5), 1.5).hold == 0.25


def samples(**pos):
    return {k: Sample(1.0, np.asarray(p, float), np.zeros(3)) for k, p in pos.items()}


def off_plan(samples_, targets):
    """The tracking error of each sample against a plan standing at ``targets``."""
    return {v: float(np.linalg.norm(samples_[v].pos - np.asarray(p, float))) for v, p in targets.items()}


KW = dict(safe_distance=1.0, tracking_limit=1.0, link_timeout=2.0)


def test_monitor_quiet_flight():
    s = samples(a=[0, 0, 0], b=[5, 0, 0])
    a = assess(1.0, s, off_plan(s, {"a": [0, 0.2, 0], "b": [5, 0, 0]}), silent_for={"a": 0.1, "b": 0.1}, mode_problems={}, **KW)
    assert a.abort is None and a.on_track == 2 and a.worst[0] == "a" and a.worst[1] == pytest.approx(0.2)
    assert a.min_sep == (pytest.approx(5.0), ("a", "b"))


def test_monitor_counts_vehicles_on_track():
    # a is 0.7 m off its plan: within the limit (no abort) but not within half of it (not on track)
    s = samples(a=[0, 0, 0], b=[5, 0, 0])
    a = assess(1.0, s, off_plan(s, {"a": [0, 0.7, 0], "b": [5, 0.1, 0]}), silent_for={}, mode_problems={}, **KW)
    assert a.abort is None and a.on_track == 1 and a.worst == ("a", pytest.approx(0.7))


def test_monitor_abort_reasons():
    s = samples(a=[0, 0, 0], b=[5, 0, 0])
    plan = off_plan(s, {"a": [0, 0, 0], "b": [5, 0, 0]})
    assert "link lost: b silent for 3.0 s" in assess(1.0, s, plan, silent_for={"a": 0.1, "b": 3.0}, mode_problems={}, **KW).abort
    assert "b left GUIDED" in assess(1.0, s, plan, silent_for={}, mode_problems={"b": "left GUIDED (now RTL)"}, **KW).abort
    close = samples(a=[0, 0, 0], b=[0.6, 0, 0])
    assert "separation 0.60 m between a and b" in assess(1.0, close, off_plan(close, {"a": [0, 0, 0], "b": [0.6, 0, 0]}), silent_for={}, mode_problems={}, **KW).abort
    assert "tracking error of b is 1.50 m" in assess(1.0, s, off_plan(s, {"a": [0, 0, 0], "b": [5, 1.5, 0]}), silent_for={}, mode_problems={}, **KW).abort
    # before the mission there is no plan position: no tracking abort
    assert assess(1.0, s, {}, silent_for={}, mode_problems={}, **KW).abort is None


def test_a_vehicle_speaking_without_positions_is_lost_and_the_others_are_not():
    # on a shared link b still sends HEARTBEATs (not silent) but no position for 3 s: it cannot be
    # monitored, so it is lost as a silent one is; a is judged by its own reports and not named
    s = samples(a=[0, 0, 0], b=[5, 0, 0])
    plan = off_plan(s, {"a": [0, 0, 0], "b": [5, 0, 0]})
    a = assess(1.0, s, plan, silent_for={"a": 0.1, "b": 0.4}, unreported_for={"a": 0.1, "b": 3.0}, mode_problems={}, **KW)
    assert a.abort.startswith("link lost: b reports no position for 3.0 s (it still speaks) (timeout 2 s: --link-timeout); ")
    assert "GLOBAL_POSITION_INT" in a.abort and "a " not in a.abort.split(";")[0]
    # silent and unreported: named once, as silent; the reports of a vehicle within the timeout are no abort
    both = assess(1.0, s, plan, silent_for={"a": 0.1, "b": 3.0}, unreported_for={"a": 1.9, "b": 3.0}, mode_problems={}, **KW)
    assert both.abort.startswith("link lost: b silent for 3.0 s (timeout 2 s") and "reports no position" not in both.abort
    assert assess(1.0, s, plan, silent_for={"a": 0.1}, unreported_for={"a": 1.9}, mode_problems={}, **KW).abort is None


def test_separation_uses_positions_extrapolated_to_now():
    s = {"a": Sample(0.0, np.zeros(3), np.array([5.0, 0, 0])), "b": Sample(0.0, np.array([4.0, 0, 0]), np.zeros(3))}
    a = assess(0.3, s, {}, silent_for={}, mode_problems={}, **KW)
    assert a.min_sep[0] == pytest.approx(2.5)
    assert closest_pair({"x": np.zeros(3)}) is None


def test_extrapolation_is_limited_to_the_horizon_and_never_goes_back():
    s = {"a": Sample(1.0, np.zeros(3), np.array([2.0, 0, 0]))}
    assert predicted(s, 1.25)["a"] == pytest.approx([0.5, 0, 0])
    assert predicted(s, 9.0)["a"] == pytest.approx([1.0, 0, 0])          # 0.5 s at most
    assert predicted(s, 9.0, horizon=2.0)["a"] == pytest.approx([4.0, 0, 0])
    assert predicted(s, 0.0)["a"] == pytest.approx([0.0, 0, 0])          # not before the sample


def test_timing_stats():
    d = np.arange(100) * 0.05
    sent = d + 0.001
    sent[50] += 0.004
    st = timing_stats(d, sent, 0.05)
    assert st["count"] == 100 and st["late_max_ms"] == pytest.approx(5.0) and st["late_p50_ms"] == pytest.approx(1.0)
    assert st["jitter_max_ms"] == pytest.approx(4.0) and st["jitter_p50_ms"] == pytest.approx(0.0, abs=1e-9)
    # the setpoint sent 4 ms late: 54 ms after the one before; one stream's end to another's start is no gap
    assert longest_gap_ms([sent]) == pytest.approx(54.0) and longest_gap_ms([sent[60:], sent[:60]]) == pytest.approx(54.0)
    assert longest_gap_ms([sent[:1]]) is None


def test_a_skipped_tick_is_not_jitter():
    d = np.array([0, 1, 2, 4, 5, 6, 9, 10], float) * 0.05  # ticks 3, 7 and 8 skipped
    sent = d + 0.002
    st = timing_stats(d, sent, 0.05)
    assert st["count"] == 8 and st["late_max_ms"] == pytest.approx(2.0)
    assert st["jitter_max_ms"] == pytest.approx(0.0, abs=1e-9)  # only the 4 consecutive pairs count
    assert "jitter_max_ms" not in timing_stats(d[[0, 2, 4]], sent[[0, 2, 4]], 0.05)  # no consecutive pair at all


def test_vehicle_clock_map_removes_receive_jitter_and_follows_a_stall():
    m = VehicleClockMap(speedup=2.0, window=2.0)  # window: 2 vehicle s = 1 wall s
    rng = np.random.default_rng(1)
    boot = np.arange(0, 20, 0.05)
    out = [m.update(b, 50.0 + b / 2.0 + 0.001 + d) for b, d in zip(boot, rng.exponential(0.004, len(boot)), strict=True)]
    assert abs(out[-1] - (50.0 + boot[-1] / 2.0 + 0.001)) < 0.002
    # the vehicle's clock stops for 0.1 s of wall time (a starved simulator) and goes on from there
    later = [m.update(b, 50.1 + b / 2.0 + 0.001) for b in np.arange(20, 24, 0.05)]
    assert later[-1] == pytest.approx(50.1 + 23.95 / 2.0 + 0.001, abs=1e-9)
    # a reboot (boot time going back) resets the map at once, within the window of the old messages
    last_rx = 50.1 + 23.95 / 2.0 + 0.001
    assert m.update(0.5, last_rx + 0.1) == pytest.approx(last_rx + 0.1)
    assert m.update(0.6, last_rx + 0.15) == pytest.approx(last_rx + 0.15)


def test_vehicle_clock_map_keeps_its_offset_over_a_gap_in_the_messages():
    # 20 % loss and a GCS read late: no prompt message for longer than the window, then one sent 68 ms late
    # (a simulator catching up after it was not scheduled): it must not move the offset alone
    m = VehicleClockMap(speedup=2.0)  # window 0.5 vehicle s = 0.25 wall s
    for b in np.arange(0.0, 10.0, 0.05):
        m.update(b, 50.0 + b / 2.0 + 0.001)
    assert m.update(10.4, 50.0 + 10.4 / 2.0 + 0.069) == pytest.approx(50.0 + 10.4 / 2.0 + 0.001)
    # ten prompt messages as late say the vehicle clock did fall behind: followed
    later = [m.update(b, 50.0 + b / 2.0 + 0.069) for b in np.arange(10.5, 11.5, 0.05)]
    assert later[-1] == pytest.approx(50.0 + 11.45 / 2.0 + 0.069)


def test_options_are_validated():
    with pytest.raises(InputError, match="--rate"):
        FlyOptions(rate=100)
    with pytest.raises(InputError, match="--abort"):
        FlyOptions(abort_action="explode")
    with pytest.raises(InputError, match="--yaw"):
        FlyOptions(yaw="north")
    with pytest.raises(InputError, match="--climb-timeout: expected a finite number"):
        FlyOptions(climb_timeout=True)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="--start-delay"):
        FlyOptions(start_delay=-1.0)


def test_timeline_lists_delays_via_points_and_arrival(tmp_path):
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.core.trajectory import Trajectory
    from gcs_tau.planning.planfile import Plan

    f = tmp_path / "m.yaml"
    f.write_text("name: t\norigin: {lat: 47.0, lon: 8.0, alt: 400.0}\narrival_time: 20.0\nlimits: {vmax: 5.0, amax: 2.0}\n"
                 "paz: {diameter: 3.0, height: 3.0}\nsafe_distance: 1.0\nvehicles:\n"
                 "  - {id: a, start: [0, 0, 5], via: [[10, 0, 5]], goal: [20, 0, 5]}\n  - {id: b, start: [0, 10, 5], goal: [20, 10, 5]}\n")
    mission = load_mission(f)
    ta = Trajectory.from_points("tau-h", np.array([[0, 0, 5], [10, 0, 5], [15, 2, 5], [20, 0, 5]], float), np.array([0.0, 8.0, 14.0, 20.0]), np.full((3, 3), 0.5))
    tb = Trajectory.from_points("tau-h", np.array([[0, 10, 5], [20, 10, 5]], float), np.array([4.0, 20.0]), np.full((1, 3), 0.5))
    plan = Plan(mission, "tau-h", 0, True, "cr-iiw", {"a": ta, "b": tb})
    text = "\n".join(timeline(plan, FlyOptions()))
    assert "via point (10.00, 0.00, 5.00)" in text and "waypoint (inserted by the planner) (15.00, 2.00, 5.00)" in text
    assert "delayed start: holds at the start until t = 4.00 s" in text
    assert text.count("arrival at the goal") == 2 and "t =  20.00  arrival" in text


def test_row_k_of_the_setpoint_table_is_tick_k_of_the_scheduler():
    from gcs_tau.core.trajectory import Segment, Trajectory
    from gcs_tau.flight import setpoints as sp
    from gcs_tau.flight.table import SetpointTable

    grid = TickGrid(20.0)
    traj = Trajectory((Segment.straight("tau-h", 1.0, 9.0, (0, 0, 5), (10, 0, 5), 0.5),))
    o = (47.0, 8.0, 400.0)
    table = SetpointTable.build(grid, traj, sp.VehicleFrame.build("enu", o, o), t_end=10.03, yaw=0.0, frame="enu")
    assert len(table.plan) == len(table.vehicle) == 202  # ticks 0 .. 201: 201 / 20 Hz = 10.05 s, the first at or after t_end
    assert table.hold_plan.pos[0] == pytest.approx([0, 0, 5]) and table.hold_plan.vel[0] == pytest.approx([0, 0, 0])
    now = FakeTime(0.0)
    clock = MissionClock(2.0, now)
    sched = TickScheduler(clock, grid)
    sent = 0
    for wall in np.arange(0.0, 6.0, 0.02):  # 12 mission s: past the end of the table
        due = sched.due(wall)
        if due is None:
            continue
        k, deadline = due
        t = clock.mission_time(deadline)
        i = table.row(k)
        assert t == pytest.approx(grid.time(k)) and table.plan.t[i] == pytest.approx(min(t, 10.05))
        assert table.plan.pos[i] == pytest.approx(traj.state(np.array([t]))[0][0])  # the plan at the tick's time, the goal after it
        sent += 1
    assert sent == 240 and sched.skipped == 0


class _ShownSession:
    """What :func:`wait_shown` uses of a session: the vehicles' clock and ``wait``, here a fake
    clock where every vehicle sends one HEARTBEAT per second and ``lost`` of them are lost."""

    def __init__(self, vehicles, armed_after: dict[str, int], lost: dict[str, set[int]]) -> None:
        self.t = 0.0
        self.vehicles = vehicles
        self.armed_after = armed_after
        self.lost = lost

    def vehicle_clock(self):
        return lambda: self.t

    def wait(self, condition, vehicle_seconds):
        start = self.t
        while not condition() and self.t - start < vehicle_seconds:
            self.t = round(self.t + 0.1, 6)
            if abs(self.t - round(self.t)) < 1e-9:  # a HEARTBEAT from every vehicle each second
                k = round(self.t)
                for v in self.vehicles:
                    if k not in self.lost.get(v.id, set()):
                        v.link.state.heartbeats += 1
                        v.link.state.armed = k >= self.armed_after.get(v.id, 10**9)
        return condition()


def _vehicle(vid: str):
    from types import SimpleNamespace
    return SimpleNamespace(id=vid, link=SimpleNamespace(state=SimpleNamespace(heartbeats=0, armed=False)))


def test_an_arming_whose_heartbeats_were_lost_is_waited_for_and_one_heartbeats_say_not_armed_is_not():
    """Arming accepted on a 20 % lossy link: the HEARTBEATs of the first 3 s can all be lost
    (a flight was refused so). The wait goes on until HEARTBEATs arrive; a vehicle whose two
    HEARTBEATs since say disarmed is judged not armed after 3 s, not at the 6 s cap."""
    from gcs_tau.flight.phases.climb import SHOWN_WITHIN, SHOWN_WITHIN_MAX, wait_shown

    a, b = _vehicle("a"), _vehicle("b")
    s = _ShownSession([a, b], armed_after={"a": 1, "b": 1}, lost={"a": {1, 2, 3}})
    wait_shown(s, [a, b], lambda v: v.link.state.armed)
    assert a.link.state.armed and b.link.state.armed and SHOWN_WITHIN < s.t < SHOWN_WITHIN_MAX
    c = _vehicle("c")
    s = _ShownSession([c], armed_after={}, lost={})
    wait_shown(s, [c], lambda v: v.link.state.armed)
    assert not c.link.state.armed and s.t == pytest.approx(SHOWN_WITHIN)
    d = _vehicle("d")  # never heard again: the cap ends the wait
    s = _ShownSession([d], armed_after={}, lost={"d": set(range(100))})
    wait_shown(s, [d], lambda v: v.link.state.armed)
    assert not d.link.state.armed and s.t == pytest.approx(SHOWN_WITHIN_MAX)


def test_a_refused_flight_disarms_every_vehicle_that_may_have_armed():
    """After a refused arming the vehicles to disarm are those that show it, accepted it (the HEARTBEAT showing
    it may still be on its way) or never answered it (a try still on its way arms the vehicle when it arrives);
    not one that refused it and shows itself disarmed."""
    from gcs_tau.flight.phases.climb import may_be_armed
    from gcs_tau.mavlink.command import PendingCommand

    def arming(result, by_state=False):
        return PendingCommand(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), 0.5, 8, attempts=8, done=True, result=result,
                              by_state=by_state)

    accepted, failed = arming(mavlink.MAV_RESULT_ACCEPTED), arming(mavlink.MAV_RESULT_FAILED)
    unanswered, shown = arming(None), arming(mavlink.MAV_RESULT_ACCEPTED, by_state=True)
    assert may_be_armed(False, accepted) and may_be_armed(False, unanswered) and may_be_armed(False, shown)
    assert not may_be_armed(False, failed) and not may_be_armed(False, arming(mavlink.MAV_RESULT_TEMPORARILY_REJECTED))
    assert may_be_armed(True, failed)  # refused, yet its HEARTBEAT says armed (an arming of before)
