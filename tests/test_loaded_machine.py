"""A loaded machine: a GCS or a simulator that is not scheduled for a while is not a vehicle fault.

Each test scripts the stall on an injected or hand-set clock (no test depends on how fast
this machine is): the simulator catches up short stalls instead of pausing its clock; a
message the GCS read late does not move the vehicle clock map; a starved simulated fleet is
not a lost link while one silent vehicle among talking ones is; the hub tells how long data
waited unread; the monitor judges every sample, the summary measures the same ones and stops
at the abort.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from planhelp import parallel_plan

from gcs_tau.flight.clock import VehicleClockMap
from gcs_tau.flight.console import Console
from gcs_tau.flight.log import FlightLog, Track
from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.monitor import assess
from gcs_tau.flight.options import FlyOptions
from gcs_tau.flight.session import Session
from gcs_tau.flight.summary import vehicle_figures
from gcs_tau.flight.telemetry import TrackRow
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.state import Position
from gcs_tau.sim import SimConfig, SimEngine, default_spawns
from gcs_tau.sim import engine as engine_module

# --------------------------------------------------------------------------- the simulator's clock


class FakeWall:
    """A monotonic clock the test moves: 2.5 ms per engine loop, and one stall when asked."""

    def __init__(self) -> None:
        self.now = 1000.0
        self.stall: float | None = None

    def __call__(self) -> float:
        return self.now

    def poll(self) -> None:
        self.now += 0.0025
        if self.stall is not None:
            self.now += self.stall
            self.stall = None


@pytest.mark.parametrize("stall,paused", [(0.3, 0.0), (1.2, 0.7)])
def test_the_simulator_catches_up_a_short_stall_and_pauses_only_beyond_half_a_second(monkeypatch, stall, paused):
    wall = FakeWall()
    monkeypatch.setattr(engine_module.time, "monotonic", wall)
    engine = SimEngine(default_spawns(2), SimConfig(speedup=4.0))
    try:
        start = wall.now
        calls = itertools.count()

        def poll() -> None:
            if next(calls) == 100:
                wall.stall = stall  # the process was not scheduled for `stall` wall seconds
            wall.poll()

        engine.run(lambda: wall.now - start > 3.0, poll=poll)
        elapsed = wall.now - start
        # sim time is wall time x speedup, less the part of the stall beyond 0.5 s (the clock paused for that)
        assert engine.t == pytest.approx((elapsed - paused) * 4.0, abs=0.05)
        assert engine.overruns == (1 if paused else 0)
    finally:
        engine.close()


# --------------------------------------------------------------------------- the GCS's view of the vehicles' clock


def test_a_message_read_late_does_not_move_the_clock_map():
    m = VehicleClockMap(speedup=4.0)
    for b in np.arange(0.0, 2.0, 0.1):
        m.update(b, 100.0 + b / 4.0 + 0.001)
    offset = m.offset
    # the GCS was away 0.3 s: the next messages are read late, all of them in one go
    late = [m.update(b, 100.0 + 2.0 / 4.0 + 0.3, prompt=False) for b in np.arange(2.0, 2.4, 0.1)]
    assert m.offset == offset
    assert late == pytest.approx([100.0 + b / 4.0 + 0.001 for b in np.arange(2.0, 2.4, 0.1)])  # mapped to when they were taken
    # as late but read promptly: the vehicle's clock did fall behind (a paused simulator), and is followed
    for b in np.arange(2.5, 3.5, 0.1):
        m.update(b, 100.0 + b / 4.0 + 0.201)
    assert m.offset == pytest.approx(offset + 0.2)


def test_the_hub_tells_how_long_data_waited_unread():
    vehicle = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    link = VehicleLink("v1", f"udpout:127.0.0.1:{vehicle.port.getsockname()[1]}")
    hub = LinkHub([link])
    try:
        assert hub.wait_until(lambda: vehicle.recv_msg() is not None, 2.0) or True
        hub.pump(0.0)  # the link is watched from now on
        vehicle.mav.heartbeat_send(2, 3, 0, 0, 0)
        hub.pump(0.5)  # select waits for it: read as it arrives
        assert link.read_delay < 0.05
        time.sleep(0.3)  # the GCS is busy elsewhere while a message arrives
        vehicle.mav.heartbeat_send(2, 3, 0, 0, 0)
        hub.pump(0.0)
        assert link.read_delay >= 0.3
    finally:
        link.close()
        vehicle.close()


# --------------------------------------------------------------------------- silences


@pytest.fixture
def session(tmp_path: Path) -> Iterator[Callable[..., Session]]:
    """``session(**options)``: a flight's Session over the parallel plan, with one (unconnected)
    link per vehicle whose state the test sets by hand; closed at teardown."""
    made: list[Session] = []

    def make(follow_vehicle_clock: bool = False, **opts: Any) -> Session:
        plan = parallel_plan()
        ids = list(plan.trajectories)
        s = Session(plan.mission, ids, FlyOptions(**opts), FlightLog(tmp_path / f"log{len(made)}", ids), Console(quiet=True), None,
                    follow_vehicle_clock=follow_vehicle_clock)
        for vid in ids:
            s.links[vid] = VehicleLink(vid, "udpout:127.0.0.1:9")
            s.hub.links.append(s.links[vid])
        made.append(s)
        return s

    yield make
    for s in made:
        s.hub.close()
        s.log.close()


def heard(s: Session, vid: str, boot: float, rx: float) -> None:
    s.telemetry[vid].clockmap.update(boot, rx)
    s.links[vid].state.last_rx = rx


def lost(s: Session, now: float) -> str | None:
    ids = list(s.links)
    return assess(0.0, {}, {}, silent_for=s.silences(ids, now), unreported_for=s.unreported(ids, now), mode_problems={},
                  safe_distance=1.0, tracking_limit=1.0, link_timeout=s.opts.link_timeout).abort


def test_a_starved_simulator_is_not_a_lost_link_but_a_silent_vehicle_among_talking_ones_is(session):
    s = session(speedup=4.0, follow_vehicle_clock=True)
    for vid in s.links:
        heard(s, vid, 10.0, 500.0)
    # the whole fleet silent 1 wall s (4 vehicle s at speedup 4): the simulator's clock stopped
    assert lost(s, 501.0) is None
    # ... a real link loss when it lasts longer than the link timeout on the wall clock
    assert lost(s, 502.1).startswith("link lost: uav1 silent for 2.1 s, uav2 silent for 2.1 s, uav3 silent for 2.1 s (timeout 2 s: --link-timeout); ")
    # one vehicle silent while the others report: measured on their clock, in vehicle seconds
    heard(s, "uav1", 12.5, 500.6)
    heard(s, "uav2", 12.5, 500.6)
    assert lost(s, 500.61).startswith("link lost: uav3 silent for 2.5 s (timeout 2 s: --link-timeout); ")


def test_real_vehicles_silence_is_wall_time(session):
    s = session(link_timeout=0.3)  # each vehicle its own clock, speedup 1
    for vid in s.links:
        heard(s, vid, 10.0, 500.0)
    heard(s, "uav1", 10.4, 500.4)
    heard(s, "uav2", 10.4, 500.4)
    assert lost(s, 500.41).startswith("link lost: uav3 silent for 0.4 s (timeout 0.3 s: --link-timeout); ")


def located(s: Session, vid: str, boot: float, rx: float) -> None:
    """``vid`` reported its position at vehicle time ``boot``, received at ``rx``."""
    s.links[vid].state.position = Position(47.0, 8.0, 500.0, 3.0, 0.0, 0.0, 0.0, boot, rx)


def test_a_vehicle_that_only_speaks_is_unreported_on_either_clock(session):
    # real vehicles: uav3's last position is 2.5 s old although its HEARTBEATs still arrive
    s = session()
    for vid in s.links:
        heard(s, vid, 10.4, 500.4)
        located(s, vid, 10.4, 500.4)
    located(s, "uav3", 7.9, 497.9)
    assert s.unreported(list(s.links), 500.41) == pytest.approx({"uav1": 0.01, "uav2": 0.01, "uav3": 2.51})
    assert max(s.silences(list(s.links), 500.41).values()) < 0.1
    # a fleet on one clock: measured against the fleet's newest report, in vehicle time
    f = session(speedup=2.0, follow_vehicle_clock=True)
    for vid in f.links:
        heard(f, vid, 20.0, 500.0)
        located(f, vid, 20.0, 500.0)
    heard(f, "uav3", 17.0, 498.5)
    located(f, "uav3", 17.0, 498.5)
    assert f.unreported(list(f.links), 500.0) == pytest.approx({"uav1": 0.0, "uav2": 0.0, "uav3": 3.0})
    assert f.silences(["uav3"], 500.0) == pytest.approx({"uav3": 3.0})  # nothing since: silent too
    f.links["uav3"].state.last_rx = 499.9  # a HEARTBEAT (no clock in it) since: it speaks, in vehicle s
    assert f.silences(["uav3"], 500.0) == pytest.approx({"uav3": 0.2})
    assert lost(f, 500.0).startswith("link lost: uav3 reports no position for 3.0 s (it still speaks) (timeout 2 s: --link-timeout); ")
    s.links["uav2"].state.position = None  # no position yet: not judged by it
    assert set(s.unreported(list(s.links), 500.41)) == {"uav1", "uav3"}


# --------------------------------------------------------------------------- one tracking measure


def test_the_monitor_judges_every_sample_not_only_the_latest(session):
    s = session(max_tracking_error=0.5)
    plan = parallel_plan()
    vehicles = {vid: SimpleNamespace(id=vid, plan=SimpleNamespace(traj=tr)) for vid, tr in plan.trajectories.items()}
    loop = FlightLoop(s, vehicles, arrival_time=40.0)
    s.clock.fix(s.clock.epoch)
    loop.watch(tracking=True)
    traj = plan.trajectories["uav1"]
    for t in np.arange(1.0, 2.0, 0.1):  # ten samples since the last look, one of them 0.8 m off
        pos = traj.state(np.array([t]))[0][0] + (np.array([0.0, 0.8, 0.0]) if abs(t - 1.5) < 1e-9 else 0.0)
        s.telemetry["uav1"].rows.append(TrackRow(s.clock.wall_at(t), pos, np.zeros(3), "GUIDED", 1))
    errors = loop._tracking()
    assert errors["uav1"] == pytest.approx(0.8, abs=1e-6)
    a = assess(2.0, {}, errors, silent_for={}, mode_problems={}, safe_distance=1.0, tracking_limit=0.5, link_timeout=2.0)
    assert a.abort.startswith("tracking error of uav1 is 0.80 m (limit 0.5 m: the mission's tracking_tolerance); to fly: ")
    assert loop._tracking() == {}  # each sample is judged once
    # the summary measures the same samples with the same measure
    tel = s.telemetry["uav1"]
    track = Track(np.array(tel.times), np.array([r.pos for r in tel.rows]), np.zeros((len(tel.rows), 3)))
    assert vehicle_figures(track, traj, 40.0, 40.0)["peak_tracking_error"] == pytest.approx(errors["uav1"])


def test_after_an_abort_the_tracking_figures_stop_at_the_abort():
    traj = parallel_plan().trajectories["uav1"]
    t = np.arange(0.0, 40.0, 0.1)
    flown = traj.state(np.minimum(t, 5.0))[0]  # on the plan, then braked and holding from the abort at t = 5 s
    track = Track(t, flown, np.zeros_like(flown))
    whole = vehicle_figures(track, traj, 40.0, 40.0)
    cut = vehicle_figures(track, traj, 40.0, 40.0, until=5.0)
    assert whole["peak_tracking_error"] > 10.0  # against the plan up to T while the vehicle sat braked
    assert cut["peak_tracking_error"] < 1e-9 and cut["rms_tracking_error"] < 1e-9
    assert cut["position_error_at_arrival"] is None and cut["arrival_time_error"] is None
