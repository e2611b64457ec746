"""A big fleet on board over one slow radio (issue 30, its second done-when): the clock map of a vehicle
whose TIMESYNC answers queue behind the others', the telemetry scaled to fit the link when every vehicle
there plays on board (and a streamed fleet still refused), the TIMESYNC period of a link of many vehicles,
the hold sent sparsely to on-board vehicles and the start lead grown with the fleet."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from test_onboard_upload import _Msg

from gcs_tau.flight.budget import predict
from gcs_tau.flight.fleetfile import parse_fleet
from gcs_tau.flight.onboard import ClockSync
from gcs_tau.flight.phases.budget import check_link_budget
from gcs_tau.flight.session import Refused
from gcs_tau.flight.streamrates import MIN_POSITION_HZ, SCALED_QUIET, TelemetryPlan
from gcs_tau.mavlink.port import TIMESYNC_PERIOD, timesync_period

RADIO = "/dev/ttyUSB0,57600"


def test_a_vehicle_whose_timesync_answers_queue_is_mapped_by_its_telemetry_too():
    """Truth: the vehicle booted at GCS 100.0 s. Its TIMESYNC answers arrive 0.25 s late (49 answers ahead of it
    on the radio), its position reports now and then after only their airtime (7 ms)."""
    now = [0.0]
    sync = ClockSync(1.0, clock=lambda: now[0])
    boot = 100.0
    for k in range(6):
        sent = 200.0 + 10.0 * k
        now[0] = sent + 0.005 + 0.25  # the request's airtime, then the answer waits 0.25 s
        sync.on_message(None, _Msg("TIMESYNC", tc1=int((sent + 0.005 - boot) * 1e9), ts1=int(sent * 1e9)))
        for j in range(5):  # reports stamped at their sending, queued 7-300 ms
            stamp = sent + 1.0 + j
            now[0] = stamp + (0.007 if j == 2 else 0.3)
            sync.on_message(None, _Msg("GLOBAL_POSITION_INT", time_boot_ms=round((stamp - boot) * 1e3)))
    assert sync.rtt == pytest.approx(0.255)
    assert abs(sync.offset - boot) < 0.01  # half the shortest round trip alone would be 0.125 s off
    assert sync.boot_ms(boot + 300.0) == pytest.approx(300_000, abs=10)


def test_crossed_bounds_fall_back_to_the_shortest_round_trip():
    now = [0.0]
    sync = ClockSync(1.0, clock=lambda: now[0])
    now[0] = 10.0
    sync.on_message(None, _Msg("GLOBAL_POSITION_INT", time_boot_ms=9_000))  # bound from above: boot <= 1.0
    now[0] = 20.2  # a clock that moved: this answer says boot >= 1.1
    sync.on_message(None, _Msg("TIMESYNC", tc1=int(18.9e9), ts1=int(20.0e9)))
    assert sync.bounds[0] > sync.bounds[1]
    assert sync.offset == pytest.approx(0.5 * (20.0 + 20.2) - 18.9)


def _fleet(n: int, playback: str):
    fleet = parse_fleet({"vehicles": {f"uav{i:02d}": {"connect": RADIO, "sysid": i + 1, "autopilot": "ardupilot",
                                                      "playback": playback} for i in range(n)}})
    return {vid: SimpleNamespace(entry=e) for vid, e in fleet.items()}


def _session(position_hz: float = 4.0):
    events = []
    s = SimpleNamespace(streamer=SimpleNamespace(grid=SimpleNamespace(rate=4.0)), signing_key=None, opts=SimpleNamespace(speedup=1.0),
                        streams=TelemetryPlan(position_hz), budget=[], events=events)
    s.event = lambda name, vid=None, say=None, **kw: events.append((name, say, kw))
    return s


def test_fifty_vehicles_on_board_fit_one_57600_baud_radio_with_their_telemetry_scaled():
    planned = _fleet(50, "onboard")
    s = _session()
    check_link_budget(s, planned, on_board=list(planned))
    (need,) = s.budget
    assert need.fits and need.capacity == 5760.0
    assert s.streams.scale < 0.5 and s.streams.quiet == SCALED_QUIET
    assert MIN_POSITION_HZ <= s.streams.flight["GLOBAL_POSITION_INT"] < 1.0
    assert s.streams.report_timeout(2.0) > 2.0  # a slower position counts as streaming for longer
    said = [say for name, say, _ in s.events if name == "telemetry scaled"]
    assert said and "every vehicle there plays on board" in said[0] and "VFR_HUD" in said[0]
    # what it would need unscaled: over the radio, refused as before
    nominal = predict({RADIO: list(planned)}, {RADIO: 5760.0}, rate_hz=4.0, signed=False, streams=TelemetryPlan(4.0).flight,
                      on_board=set(planned))
    assert not nominal[0].fits


def test_the_same_fleet_streamed_is_refused_as_before():
    planned = _fleet(50, "stream")
    with pytest.raises(Refused, match=r"link budget: /dev/ttyUSB0,57600 \(uav00, .*needs"):
        check_link_budget(_session(), planned)


def test_a_link_of_many_vehicles_asks_their_time_less_often():
    assert timesync_period(1) == timesync_period(5) == TIMESYNC_PERIOD
    assert timesync_period(50) == pytest.approx(10.0 * TIMESYNC_PERIOD)



def test_a_vehicle_on_board_is_judged_where_its_plan_is_now_off_it_as_its_last_report():
    import numpy as np

    from gcs_tau.core.trajectory import Segment, Trajectory
    from gcs_tau.flight.loop import on_plan
    from gcs_tau.flight.monitor import Sample

    traj = Trajectory((Segment("tau-h", 0.0, 5.0, (0, 0, 3), (4, 0, 3), (0.5, 0.5, 0.5)),), "stop")
    then = traj.state(np.array([1.0]))[0].reshape(3)
    now, v_now = (x.reshape(3) for x in traj.state(np.array([3.0]))[:2])
    got = on_plan(Sample(1.0, then + np.array([0.0, 0.1, 0.0]), np.zeros(3)), traj, 3.0)
    assert got.t == 3.0 and np.allclose(got.pos, now + np.array([0.0, 0.1, 0.0])) and np.allclose(got.vel, v_now)
