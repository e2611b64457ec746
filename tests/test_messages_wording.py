"""Every refusal and abort message names the vehicle, what failed in the user's words, the figure
against its limit and what to do (issue 26, item 3): one test per message class, each building the
message from the function that produces it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_fly_logic import good_state as ready_state

from gcs_tau.flight.budget import predict, refusal
from gcs_tau.flight.checks import CHECK_REMEDIES, failure_text, preflight_checks
from gcs_tau.flight.holdwatch import HoldWatch, cannot_hold_reason, limit_origin, timeout_reason
from gcs_tau.flight.monitor import Sample, assess
from gcs_tau.flight.options import FlightLimits, FlyOptions
from gcs_tau.flight.streamrates import TelemetryPlan
from gcs_tau.flight.wording import (
    arming_failure,
    disarmed_in_flight,
    end_not_performed,
    landing_timeout,
    left_mode,
    mode_not_shown,
    mode_refused,
    offboard_refused,
    takeoff_refused,
)
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.planning.flyable import FlightRefused, prepare_plan

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def four_parts(text: str, *, vehicles: list[str], failed: str, figures: list[str], remedy: str) -> None:
    """The message has all four: every vehicle, the thing that failed, each figure and limit, a remedy."""
    assert "\n" not in text, text
    for v in vehicles:
        assert v in text, (v, text)
    assert failed in text, (failed, text)
    for f in figures:
        assert f in text, (f, text)
    assert remedy in text, (remedy, text)


def command(cmd: int = ARM, *, result: int | None, attempts: int = 3, by_state: bool = False) -> PendingCommand:
    return PendingCommand(cmd, (1.0,), timeout=1.5, attempts_max=3, attempts=attempts, result=result, done=True, by_state=by_state)


# ---------------------------------------------------------------- pre-flight checks


@pytest.mark.parametrize("state,position,rx_age,check,figures,remedy", [
    ({}, (0.5, 0.5, 0.0), 5.0, "link", ["5.0 s", "limit 2 s: --link-timeout"], "--link-timeout"),
    ({"autopilot": None, "heartbeat_autopilot": 0}, (0.5, 0.5, 0.0), 0.1, "autopilot", ["autopilot=0"], "--autopilot uav7=ardupilot|px4"),
    ({"gps_fix_type": 2}, (0.5, 0.5, 0.0), 0.1, "position estimate", ["GPS fix type 2 (< 3D)"], "3D GPS fix"),
    ({"battery_remaining": 20}, (0.5, 0.5, 0.0), 0.1, "battery", ["20%", "minimum 30%: --min-battery"], "charge or swap"),
    ({"sensors_present": mavlink.MAV_SYS_STATUS_PREARM_CHECK, "sensors_health": 0, "statustexts": ["PreArm: Need Position Estimate"]},
     (0.5, 0.5, 0.0), 0.1, "armable", ["PreArm: Need Position Estimate"], "fix what the vehicle reports"),
    ({"base_mode": mavlink.MAV_MODE_FLAG_SAFETY_ARMED}, (0.5, 0.5, 0.0), 0.1, "not armed", ["armed already"], "disarm it"),
    ({}, (3.0, 0.0, 0.0), 0.1, "at start", ["3.00 m", "tolerance 2 m: --start-tolerance"], "put it at its plan start"),
    ({}, (0.0, 0.0, 9.5), 0.1, "start above", ["0.50 m", "at least 1 m"], "plan a higher start"),
])
def test_a_failed_preflight_check_names_vehicle_check_figure_limit_and_remedy(state, position, rx_age, check, figures, remedy):
    res = preflight_checks("uav7", ready_state(**state), start=np.array([0.0, 0.0, 10.0]), frame="enu", position=np.array(position),
                           rx_age=rx_age, opts=FlyOptions())
    failed = [c for c in res if not c.ok]
    assert [c.check for c in failed] == [check]
    text = failure_text(failed[0])
    four_parts(text, vehicles=["uav7"], failed=f"uav7: {check}: ", figures=figures, remedy=remedy)
    assert text.index("; to fly: ") < text.rindex(remedy)


def test_every_check_has_its_remedy():
    res = preflight_checks("uav1", ready_state(), start=np.array([0.0, 0.0, 10.0]), frame="enu", position=np.zeros(3),
                           rx_age=0.1, opts=FlyOptions())
    assert {c.check for c in res} <= set(CHECK_REMEDIES)


# ---------------------------------------------------------------- arming, mode, takeoff, offboard, end


def test_an_arming_accepted_then_auto_disarmed_says_so_with_the_wait_the_tries_the_limit_and_the_link_remedies():
    # the slow-link case: the ACK was lost twice, the vehicle showed it armed, then disarmed itself
    cmd = command(result=mavlink.MAV_RESULT_ACCEPTED, attempts=2, by_state=True)
    text = arming_failure("uav3", cmd, armed=False, statustext="Disarming motors: auto disarm", waited=11.4, ap=AUTOPILOTS["ardupilot"])
    four_parts(text, vehicles=["uav3"], failed="arming was accepted but the vehicle disarmed itself on the ground",
               figures=["11.4 s since arming was sent", "2 of 3 tries", "ArduPilot DISARM_DELAY, 10 s by default"],
               remedy="a faster or less lossy link, fewer vehicles per link, a lower setpoint rate (--rate)")
    assert "--link-capacity" in text and "auto disarm" in text and text.endswith(", or a longer DISARM_DELAY")
    px4 = arming_failure("uav4", cmd, armed=False, statustext=None, waited=10.2, ap=AUTOPILOTS["px4"])
    assert "PX4 COM_DISARM_PRFLT, 10 s by default" in px4 and "(it said" not in px4 and px4.endswith("a longer COM_DISARM_PRFLT")


def test_an_arming_denied_or_unanswered_names_the_answer_its_tries_and_the_remedy():
    denied = arming_failure("uav2", command(result=mavlink.MAV_RESULT_DENIED, attempts=1), armed=False,
                            statustext="PreArm: Throttle below failsafe", waited=0.4, ap=AUTOPILOTS["ardupilot"])
    four_parts(denied, vehicles=["uav2"], failed="arming denied after 1 try", figures=[], remedy="to fly: fix what the vehicle reports")
    assert "(it said: PreArm: Throttle below failsafe)" in denied
    silent = arming_failure("uav2", command(result=None), armed=False, statustext=None, waited=6.0, ap=None)
    four_parts(silent, vehicles=["uav2"], failed="arming no answer (COMMAND_ACK)", figures=["3 of 3 tries", "1.5 s each"],
               remedy="a faster or less lossy link")


def test_a_mode_change_refused_or_not_shown_names_the_mode_the_answer_and_the_remedy():
    text = mode_refused("ac1", "GUIDED", command(mavlink.MAV_CMD_DO_SET_MODE, result=mavlink.MAV_RESULT_FAILED, attempts=1))
    four_parts(text, vehicles=["ac1"], failed="mode change to GUIDED failed", figures=["after 1 try"], remedy="to fly: ")
    text = mode_not_shown("ac1", "GUIDED", "STABILIZE", 3.2)
    four_parts(text, vehicles=["ac1"], failed="accepted but still in STABILIZE", figures=["3.2 s"], remedy="to fly: ")


def test_a_takeoff_refused_names_the_altitude_the_answer_and_the_remedy():
    text = takeoff_refused("ac2", command(mavlink.MAV_CMD_NAV_TAKEOFF, result=mavlink.MAV_RESULT_DENIED, attempts=1), 498.25)
    four_parts(text, vehicles=["ac2"], failed="takeoff to 498.2 m AMSL denied", figures=["after 1 try"], remedy="to fly: fix what")


def test_an_offboard_refusal_names_the_mode_the_setpoints_streamed_and_the_remedy():
    text = offboard_refused("px1", "OFFBOARD", command(mavlink.MAV_CMD_DO_SET_MODE, result=mavlink.MAV_RESULT_DENIED, attempts=1), 1.04)
    four_parts(text, vehicles=["px1"], failed="switch to OFFBOARD (following the plan's setpoints) denied",
               figures=["after 1 try", "after 1.0 s of setpoints"], remedy="to fly: ")


def test_an_end_action_not_performed_names_the_mode_wanted_and_shown_and_what_to_do():
    text = end_not_performed("uav5", "land", "LAND", command(mavlink.MAV_CMD_DO_SET_MODE, result=None, attempts=3), "GUIDED")
    four_parts(text, vehicles=["uav5"], failed="end action land (mode LAND) no answer", figures=["3 of 3 tries", "1.5 s each", "in GUIDED"],
               remedy="take control of it")


def test_a_landing_timeout_names_the_vehicles_still_in_the_air_the_timeout_and_what_to_do():
    text = landing_timeout(60.0, {"uav2": "LAND", "uav4": "LOITER"})
    four_parts(text, vehicles=["uav2", "uav4"], failed="timeout: landing not done", figures=["within 60 s", "(mode LOITER)"],
               remedy="take control of them")


# ---------------------------------------------------------------- the live monitor


def _samples(**pos: list[float]) -> dict[str, Sample]:
    return {k: Sample(1.0, np.asarray(p, float), np.zeros(3)) for k, p in pos.items()}


KW = dict(safe_distance=1.0, tracking_limit=0.5, link_timeout=2.0)


def test_link_lost_names_the_silent_vehicles_their_silence_the_timeout_and_the_remedy():
    s = _samples(a=[0, 0, 0], b=[5, 0, 0])
    text = assess(1.0, s, {}, silent_for={"a": 0.1, "b": 3.04}, mode_problems={}, **KW).abort
    four_parts(text, vehicles=["b"], failed="link lost: b silent", figures=["3.0 s", "timeout 2 s: --link-timeout"],
               remedy="to fly: bring the vehicles within range")


def test_left_mode_and_disarmed_in_flight_name_the_vehicle_the_mode_and_what_to_do():
    s = _samples(a=[0, 0, 0], b=[5, 0, 0])
    text = assess(1.0, s, {}, silent_for={}, mode_problems={"b": left_mode("OFFBOARD", "LOITER")}, **KW).abort
    four_parts(text, vehicles=["b"], failed="b left OFFBOARD (now LOITER)", figures=["OFFBOARD required"], remedy="read its messages in the log")
    text = assess(1.0, s, {}, silent_for={}, mode_problems={"a": disarmed_in_flight("LAND")}, **KW).abort
    four_parts(text, vehicles=["a"], failed="a disarmed in flight (now LAND", figures=["armed required"], remedy="inspect the vehicle")


def test_separation_names_the_pair_the_distance_the_limit_its_origin_and_the_remedy():
    close = _samples(a=[0, 0, 0], b=[0.6, 0, 0])
    text = assess(1.0, close, {}, silent_for={}, mode_problems={}, **KW).abort
    four_parts(text, vehicles=["a", "b"], failed="separation 0.60 m between a and b",
               figures=["below safe_distance 1 m (the mission's safe_distance)"], remedy="`gcs-tau tune`")


def test_tracking_error_names_the_vehicle_the_error_the_limit_its_origin_and_the_remedy():
    s = _samples(a=[0, 0, 0], b=[5, 0, 0])
    limits = FlightLimits.of(FlyOptions(), 0.5)
    text = assess(1.0, s, {"a": 0.1, "b": 0.83}, silent_for={}, mode_problems={}, **KW, tracking_from=limits.tracking_from).abort
    four_parts(text, vehicles=["b"], failed="tracking error of b is 0.83 m",
               figures=["limit 0.5 m: the mission's tracking_tolerance"], remedy="a larger tracking_tolerance")
    given = FlightLimits.of(FlyOptions(max_tracking_error=0.7), 0.5)
    text = assess(1.0, s, {"b": 0.83}, silent_for={}, mode_problems={}, safe_distance=1.0, tracking_limit=given.tracking, link_timeout=2.0,
                  tracking_from=given.tracking_from).abort
    assert "limit 0.7 m: --max-tracking-error" in text


# ---------------------------------------------------------------- hold and climb (holdwatch)


def test_hold_cannot_pass_and_climb_timeout_name_vehicles_errors_limit_origin_and_remedies():
    w = HoldWatch(0.125, 1.0)
    for k in range(130):
        w.add("fp1", k * 0.1, 0.31)
        w.add("fp2", k * 0.1, 0.05)
    origin = limit_origin(max_tracking_error=None, tracking_tolerance=0.25)
    text = cannot_hold_reason(w.failing(12.9), 0.125, 1.0, origin, {"px4-sih": ["fp1"]})
    four_parts(text, vehicles=["fp1"], failed="cannot hold still at its start", figures=["0.31 m", "0.125 m", "tracking_tolerance 0.25 m"],
               remedy="gcs-tau tune --profile px4-sih")
    text = timeout_reason(90.0, w, 12.9, {}, origin, {"px4-sih": ["fp1"]})
    four_parts(text, vehicles=["fp1"], failed="timeout: climb to the start points and hold there", figures=["90 s", "0.31 m", "0.125 m"],
               remedy="To fly: ")


# ---------------------------------------------------------------- link budget


def test_link_budget_names_the_link_its_vehicles_need_and_capacity_and_the_remedy():
    text = refusal(predict({"serial:/dev/ttyUSB0": ["a", "b", "c"]}, {"serial:/dev/ttyUSB0": 5760.0}, rate_hz=20.0, signed=False,
                           streams=TelemetryPlan(4.0).flight))
    assert text is not None
    four_parts(text, vehicles=["a", "b", "c"], failed="link budget: serial:/dev/ttyUSB0 (a, b, c) needs ",
               figures=["80% of its 5760 B/s is 4608 B/s", "at 20 Hz setpoints"], remedy="to fly: setpoints at")
    assert "--link-capacity" in text


# ---------------------------------------------------------------- plan refusals


def test_an_edited_plan_is_refused_naming_what_changed_and_the_remedy(tmp_path: Path):
    doc = json.loads((Path(__file__).resolve().parent / "data" / "plan-v1-paper-5uav.json").read_text())
    doc["vehicles"][0]["segments"][0]["goal"][0] += 0.5  # the operator edits the plan file
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FlightRefused) as err:
        prepare_plan(path)
    four_parts(str(err.value), vehicles=[], failed="the plan was edited", figures=["edited.json"],
               remedy="to fly: plan the mission again (`gcs-tau plan`)")


def test_a_mission_the_planner_cannot_solve_is_refused_with_the_conflicts_left_and_what_to_do(tmp_path):
    from test_cli_plan import UNSOLVABLE

    from gcs_tau.planning.flyable import FlightRefused, prepare_plan

    mission = tmp_path / "corridor.yaml"
    mission.write_text(UNSOLVABLE)
    with pytest.raises(FlightRefused) as refused:
        prepare_plan(mission)
    text = str(refused.value)
    assert "\n" not in text and "no collision-free plan" in text
    assert "conflicting pair(s) left after stage " in text and "a flyable plan has 0" in text  # the figure and its limit
    assert "to fly: give the mission more room" in text
