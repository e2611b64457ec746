"""Lock-step (gcs_tau.mavlink.lockstep): the simulated fleet's clock stands at the GCS's stream's horizon,
runs free without one, and drops a horizon it waited at for LOCKSTEP_WAIT; the GCS's side moves its clocks on by the wait."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from gcs_tau.flight.clock import VehicleClockMap
from gcs_tau.flight.lockstep import FleetLockstep
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.lockstep import HORIZON_MARGIN, LOCKSTEP_WAIT
from gcs_tau.sim import engine as engine_mod
from gcs_tau.sim.autopilot.base import Setpoint
from gcs_tau.sim.engine import SimConfig, SimEngine, VehicleSpawn
from gcs_tau.sim.lockstep import StreamMarks

SPEEDUP = 10.0


def _engine(lockstep: bool = True) -> SimEngine:
    return SimEngine([VehicleSpawn("uav1", 1, 47.397742, 8.545594, 488.0)], SimConfig(speedup=SPEEDUP, lockstep=lockstep))


def _setpoint_packet(time_boot_ms: int) -> bytes:
    """One SET_POSITION_TARGET_LOCAL_NED as the GCS sends it."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mavlink.MAVLink_set_position_target_local_ned_message(time_boot_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0,
                                                                0.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(mav))


def _send_setpoint(eng: SimEngine, time_boot_ms: int) -> None:
    """One setpoint (:func:`_setpoint_packet`) to the vehicle over its UDP socket."""
    t = eng.endpoints[0].transport
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(_setpoint_packet(time_boot_ms), (t.host, t.port))


def _run_for(eng: SimEngine, wall_s: float) -> None:
    end = time.monotonic() + wall_s
    eng.run(lambda: time.monotonic() >= end)


def _streamed(eng: SimEngine) -> None:
    """The vehicle armed and following setpoints (the state a flight's mission has it in)."""
    ap = eng.autopilots[0]
    ap.armed, ap.ctl = True, "track"


def test_the_clock_stands_at_the_horizon_and_runs_free_after_the_wait(monkeypatch):
    monkeypatch.setattr(engine_mod, "LOCKSTEP_WAIT", 0.4)
    eng = _engine()
    try:
        eng.run(lambda: False, duration=0.5)
        _streamed(eng)
        mark = eng.t + 0.2
        _send_setpoint(eng, round((mark - 0.1) * 1000))
        _send_setpoint(eng, round(mark * 1000))  # a stream at 10 Hz (vehicle time): its horizon 2.5 periods on
        horizon = mark + (1 + HORIZON_MARGIN) * 0.1
        _run_for(eng, 0.3)  # 3 vehicle s without a new setpoint: the GCS stalled
        assert eng.endpoints[0].stream.horizon == pytest.approx(horizon)
        assert horizon - eng.dt - 1e-9 <= eng.t <= horizon + 1e-9  # never past the stream's horizon
        assert eng.clock_stats()["holds"] == 1 and eng.clock_stats()["held"] > 0.2
        _run_for(eng, 0.4)  # the wait is over (0.4 wall s): the stream counts as stopped, the clock runs free
        assert eng.t > horizon + 1.0
        assert eng.dropped_horizons == 1 and eng.endpoints[0].stream.horizon is None
    finally:
        eng.close(write_record=False)


def test_a_new_setpoint_releases_the_clock_at_once():
    eng = _engine()
    try:
        eng.run(lambda: False, duration=0.5)
        _streamed(eng)
        _send_setpoint(eng, round((eng.t + 0.1) * 1000))
        _send_setpoint(eng, round((eng.t + 0.2) * 1000))
        _run_for(eng, 0.1)
        stood = eng.t
        _send_setpoint(eng, round((stood + 0.5) * 1000))
        _run_for(eng, 0.2)
        horizon = eng.horizon()  # the new mark, one period (the marks' spacings 0.1 and ~0.25: their median) and the margin
        assert horizon is not None and horizon >= stood + 0.5 + (1 + HORIZON_MARGIN) * 0.1 - 1e-9
        assert stood + 1.0 <= eng.t <= horizon + 1e-9  # on to the new horizon at the fleet's pace, no further
        assert eng.dropped_horizons == 0
    finally:
        eng.close(write_record=False)


@pytest.mark.parametrize("case", ["lockstep off", "not streamed", "no horizon"])
def test_the_clock_runs_free_without_a_stream_to_wait_for(case):
    eng = _engine(lockstep=case != "lockstep off")
    try:
        eng.run(lambda: False, duration=0.5)
        if case != "not streamed":  # on the ground, disarmed: boot, checks, arming
            _streamed(eng)
        for ahead in (0.05, 0.1):
            _send_setpoint(eng, 0 if case == "no horizon" else round((eng.t + ahead) * 1000))
        t0 = eng.t
        _run_for(eng, 0.2)
        assert eng.t > t0 + 1.0 and eng.clock_stats().get("holds", 0) == 0
    finally:
        eng.close(write_record=False)


def test_the_gcs_moves_its_clock_maps_on_by_the_fleets_wait():
    cm = VehicleClockMap(speedup=SPEEDUP, min_messages=1)
    for k in range(5):
        cm.update(k * 0.1, 100.0 + k * 0.01)
    lock = FleetLockstep(lambda vid: cm, lambda: ["uav1"], SPEEDUP)
    period = 0.01
    horizon = lock.horizon(100.04, period)
    assert horizon == pytest.approx(100.04 + (1 + HORIZON_MARGIN) * period)
    assert lock.mark_ms("uav1", horizon, 0.0) == round((horizon - 100.0) * SPEEDUP * 1000)
    # the map dates messages on arrival, a link latency late: a mark (the true time) is that much later on it
    assert lock.mark_ms("uav1", horizon, 0.03) == round((horizon + 0.03 - 100.0) * SPEEDUP * 1000)
    lock.sent(horizon)
    assert lock.wait_before(horizon - 0.001) == 0.0  # not past it: the fleet did not wait
    waited = lock.wait_before(horizon + 1.0)  # the GCS stalled 1 s past its horizon
    assert waited == pytest.approx(1.0) and lock.released == pytest.approx(horizon + 1.0)
    assert cm.offset == pytest.approx(101.0)  # the vehicle's time 0 is 1 wall s later now
    assert cm.update(0.5, 101.05) == pytest.approx(101.05)  # its next message maps where it arrived
    lock.sent(horizon + 1.0)
    assert lock.wait_before(horizon + 10.0) == pytest.approx(LOCKSTEP_WAIT)  # the fleet ran free after its wait
    assert lock.held == pytest.approx(1.0 + LOCKSTEP_WAIT) and lock.waits == 2


def test_a_setpoint_is_acted_on_at_its_mark_whenever_the_engine_read_it():
    marks = StreamMarks()
    sp = Setpoint(10.0, None, None, None, None)
    late = marks.take(sp, 9_800, now=10.0)
    assert marks.horizon is None  # one mark: no period yet, nothing to hold on  # read 0.2 s after its mark (a starved engine): dated back to it
    assert late is not None and late.t == pytest.approx(9.8)
    assert marks.take(sp, 10_300, now=10.0) is None  # early: it waits for its mark
    assert marks.due(10.2) == [] and [s.t for s in marks.due(10.3)] == [pytest.approx(10.3)]
    assert marks.period() == pytest.approx(0.5) and marks.horizon == pytest.approx(10.3 + (1 + HORIZON_MARGIN) * 0.5)
    assert marks.take(sp, 0, now=10.0) is sp  # no mark: as received


def test_behind_a_radio_a_setpoint_is_acted_on_after_its_mark_by_what_it_waited_for_the_channel():
    """The marks pass through the radio (``fly --sim --sim-radio``): two setpoints sent back to back, the second
    waits for the first's airtime (and the downlink's) on the half-duplex channel, and is acted on that much after
    its mark, not at it (the GCS marked it with the link's bare latency)."""
    baud = 9600
    eng = SimEngine([VehicleSpawn("uav1", 1, 47.397742, 8.545594, 488.0)],
                    SimConfig(speedup=SPEEDUP, lockstep=True, radio_baud=baud))
    try:
        eng.run(lambda: False, duration=0.5)
        _streamed(eng)
        first, second = eng.t + 2.0, eng.t + 2.1  # ahead of the clock: both wait for their times
        _send_setpoint(eng, round(first * 1000))
        _send_setpoint(eng, round(second * 1000))
        _run_for(eng, 0.1)
        acted = [sp.t for sp in eng.endpoints[0].stream._pending]
        assert len(acted) == 2 and acted[0] >= first - 1e-9
        airtime = len(_setpoint_packet(1)) / (baud / 10)  # radio s: the first setpoint's packet on the air before the second
        assert 0.5 * airtime <= acted[1] - second <= 3.0 * airtime  # (the second reached the radio a little after the first)
        assert eng.endpoints[0].stream.horizon == pytest.approx(acted[1] + (1 + HORIZON_MARGIN) * (acted[1] - acted[0]))
    finally:
        eng.close(write_record=False)


class _Legs:
    """Legs the player flies (a stand-in for parsed ones): 1 m/s north from the origin for 10 s, LOCAL_NED = mission frame."""

    hash = "0badf00d"
    m = np.eye(3)
    b = np.zeros(3)

    class trajectory:  # the attribute the player reads
        t_end = 10.0

        @staticmethod
        def state(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return np.array([t[0], 0.0, -5.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)


def test_the_on_board_player_runs_on_the_vehicles_clock_through_a_burst_of_steps():
    """An engine starved on a loaded machine catches up a burst of physics steps before it services the vehicles
    again: the player (a Lua script on ArduPilot's scheduler, on the vehicle's clock) still commands every 20 ms of
    vehicle time within the burst, not once after it (the vehicle would fly a stale target that long)."""
    eng = SimEngine([VehicleSpawn("uav1", 1, 47.397742, 8.545594, 488.0)], SimConfig(speedup=SPEEDUP))
    try:
        ap, player = eng.autopilots[0], eng.endpoints[0].scripting
        assert player is not None
        ap.armed, ap.ctl, ap.mode = True, "track", "GUIDED"
        player.legs, player.start_ms, player.state = _Legs(), 0, "play"
        before = player.commanded
        for _ in range(100):  # 1 vehicle s of steps, no service between them
            eng.step()
        assert player.commanded - before >= 49  # one target every 20 ms (50 in 1 s)
    finally:
        eng.close(write_record=False)
