"""The setpoint rate and the telemetry a plan needs (:mod:`gcs_tau.flight.rate`,
:mod:`gcs_tau.flight.streamrates`) and the link budget that follows them (:mod:`gcs_tau.flight.budget`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.budget import VEHICLE_HEARTBEAT_HZ, packet_bytes, predict
from gcs_tau.flight.rate import ERROR_SHARE, LADDER_HZ, between_setpoints_error, choose_rate, held_setpoint_lag
from gcs_tau.flight.streamrates import CHECK_RATES_HZ, POSITION, TelemetryPlan, position_rate, telemetry_plan
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.port import TIMESYNC_FLIGHT_PERIOD
from gcs_tau.planning.planfile import load_plan

AP, PX4 = AUTOPILOTS["ardupilot"], AUTOPILOTS["px4"]
PAPER_PLAN = Path(__file__).parent / "data" / "plan-v1-paper-5uav.json"


def straight(distance: float, duration: float) -> Trajectory:
    """One tau-H leg of ``distance`` m along x in ``duration`` s."""
    return Trajectory((Segment.straight("tau-h", 0.0, duration, (0.0, 0.0, 3.0), (distance, 0.0, 3.0), 0.4),))


SLOW = [straight(10.0, 30.0)]
"""10 m in 30 s: gentle."""
BRISK = [straight(12.0, 3.0)]
"""12 m in 3 s: high jerk."""


def test_a_slow_plan_gets_the_lowest_rate_and_a_high_jerk_plan_a_higher_one():
    slow = choose_rate(SLOW, 0.5, {"a": AP})
    brisk = choose_rate(BRISK, 0.5, {"a": AP})
    assert slow.rate_hz == LADDER_HZ[0] == AP.min_setpoint_hz and slow.source == "plan"
    assert brisk.rate_hz > slow.rate_hz
    # the rule: the chosen rate keeps the error within 20 % of the tolerance, the rung below it does not
    assert brisk.error_m <= ERROR_SHARE * 0.5 == brisk.limit_m
    below = LADDER_HZ[LADDER_HZ.index(brisk.rate_hz) - 1]
    assert between_setpoints_error(BRISK, below, extrapolates=True) > brisk.limit_m
    # a tighter tolerance asks for more
    assert choose_rate(BRISK, 0.1, {"a": AP}).rate_hz > brisk.rate_hz


def test_the_arducopter_error_is_the_jerk_term_px4s_the_held_setpoints_lag_the_monitors_the_acceleration_term():
    tr = BRISK[0]
    t = np.linspace(0.0, 3.0, 3001)
    _, v, a = tr.state(t)
    jerk = np.abs(np.gradient(a[:, 0], t)).max()
    dt = 1.0 / 5.0
    assert between_setpoints_error(BRISK, 5.0, extrapolates=True) == pytest.approx(jerk * dt**3 / 6, rel=0.35)
    assert between_setpoints_error(BRISK, 5.0, extrapolates=False) == pytest.approx(np.abs(a).max() * dt**2 / 2, rel=0.35)
    assert held_setpoint_lag(BRISK, 5.0) == pytest.approx(np.abs(v).max() * dt / 2, rel=0.1)
    # PX4, holding, needs more than ArduPilot, extrapolating, on the same plan
    assert choose_rate(BRISK, 2.0, {"a": PX4}).rate_hz > choose_rate(BRISK, 2.0, {"a": AP}).rate_hz


def test_px4_never_streams_at_2_hz_or_less_and_a_fleet_gets_the_rate_its_most_demanding_vehicle_needs():
    for plan in (SLOW, BRISK):
        assert choose_rate(plan, 5.0, {"a": PX4}).rate_hz > 2.0
    assert choose_rate(SLOW, 5.0, {"a": PX4}).rate_hz == PX4.min_setpoint_hz == 4.0
    mixed = choose_rate(BRISK, 0.5, {"a": AP, "b": PX4})
    assert mixed.rate_hz == max(choose_rate(BRISK, 0.5, {"a": AP}).rate_hz, choose_rate(BRISK, 0.5, {"b": PX4}).rate_hz)
    # an autopilot not known before connecting counts as the one that needs most
    assert choose_rate(SLOW, 0.5, {"a": AP, "b": None}).rate_hz == choose_rate(SLOW, 0.5, {"a": PX4}).rate_hz
    assert "PX4" in choose_rate(SLOW, 0.5, {"a": None}).reason()


def test_rate_overrides_the_choice_and_a_plan_beyond_the_ladder_gets_its_top():
    given = choose_rate(SLOW, 0.5, {"a": PX4}, given=3.0)
    assert given.rate_hz == 3.0 and given.source == "--rate" and "(--rate)" in given.reason()
    hopeless = choose_rate(BRISK, 0.001, {"a": PX4})
    assert hopeless.rate_hz == LADDER_HZ[-1] and hopeless.error_m > hopeless.limit_m and "the highest rate" in hopeless.reason()


def test_the_position_stream_follows_the_tolerance_and_the_plans_speed():
    assert position_rate(SLOW, 0.5) == 2.0
    assert position_rate(BRISK, 0.5) > 4.0
    plan = telemetry_plan(SLOW, 0.5)
    assert plan.flight[POSITION] == 2.0 and set(plan.flight) == set(plan.checks) == set(CHECK_RATES_HZ)
    # the checks' streams slow down at arming: what arming changes is what the flight streams differently
    assert plan.changed() == {n: hz for n, hz in plan.flight.items() if hz != CHECK_RATES_HZ[n]}
    assert all(plan.flight[n] <= CHECK_RATES_HZ[n] for n in CHECK_RATES_HZ if n != POSITION)


def test_the_budget_counts_exactly_the_streams_requested_in_flight():
    streams = TelemetryPlan(4.0).flight
    url = "udpin:0.0.0.0:1"
    (need,) = predict({url: ["a"]}, {}, rate_hz=2.0, signed=False, autopilots={"a": AP}, streams=streams)
    requested = sum(hz * packet_bytes(n, False) for n, hz in streams.items())
    assert AP.unrequested_hz == {}  # ArduCopter sends nothing unasked but its HEARTBEAT
    timesync = packet_bytes("TIMESYNC", False) / TIMESYNC_FLIGHT_PERIOD
    assert need.down == pytest.approx(requested + VEHICLE_HEARTBEAT_HZ * packet_bytes("HEARTBEAT", False) + timesync)
    assert need.up == pytest.approx(2.0 * 65 + packet_bytes("HEARTBEAT", False) + timesync)
    # a faster position stream costs its packets, nothing else
    (faster,) = predict({url: ["a"]}, {}, rate_hz=2.0, signed=False, autopilots={"a": AP}, streams=TelemetryPlan(10.0).flight)
    assert faster.down - need.down == pytest.approx(6.0 * packet_bytes(POSITION, False))


def test_at_the_default_settings_a_paper_vehicle_needs_at_most_600_bytes_a_second_and_the_fleet_fits_one_radio():
    plan = load_plan(PAPER_PLAN)
    trajs = list(plan.trajectories.values())
    tol = plan.mission.tracking_tolerance
    ids = list(plan.trajectories)
    aps = dict.fromkeys(ids, AP)
    rate = choose_rate(trajs, tol, aps)
    streams = telemetry_plan(trajs, tol).flight
    own = predict({f"udpin:0.0.0.0:{k}": [vid] for k, vid in enumerate(ids)}, {}, rate_hz=rate.rate_hz, signed=False,
                  autopilots=aps, streams=streams)
    shared = predict({"radio": ids}, {}, rate_hz=rate.rate_hz, signed=False, autopilots=aps, streams=streams)[0]
    assert rate.rate_hz == AP.min_setpoint_hz == 4.0 and streams[POSITION] == 4.0
    assert all(n.total <= 600.0 for n in own), [n.total for n in own]  # 287 up, 286 down (issue 25)
    # the five on one 57600-baud radio: within its 4608 B/s (80 %), under 4000 B/s
    assert shared.total < 4000.0, shared.total
    # PX4 holds its setpoint: this plan's 0.25 m tolerance asks the top of the ladder of it
    assert choose_rate(trajs, tol, dict.fromkeys(ids, PX4)).rate_hz == LADDER_HZ[-1]
