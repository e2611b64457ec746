"""200 vehicles from one ``fly``: the loop's work at fleet scale delays no tick.

On an injected clock (no test depends on how fast this machine is): the links' service sweep (200 heartbeats and
TIMESYNC requests due at once) stops where a tick is due and goes on from the next link; the room before a tick is
judged by the longest of the monitor's recent runs, not the last; a phase's whole-fleet step waits for a tick to
have gone out; objects a run of the loop leaves are frozen for the collector until the flight ends; the setpoint log
is written in pieces that stop before a tick and go on where they stopped.
"""

from __future__ import annotations

import gc
from types import SimpleNamespace
from typing import Any

import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight import loop as loop_module
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.loop import BUSY_KEPT, FLUSH_LONGEST, ROOM, FlightLoop, _collector_held
from gcs_tau.flight.session import Session
from gcs_tau.flight.setpoints import VehicleFrame
from gcs_tau.flight.streaming import SentSetpoint, SetpointStreamer
from gcs_tau.flight.table import SetpointTable
from gcs_tau.mavlink.hub import SERVICE_EVERY, SERVICE_LONGEST, LinkHub


class Clock:
    """A monotonic clock the test moves."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class ServicedLink:
    """A link without a descriptor whose service takes ``cost`` s of the test's clock and is recorded."""

    def __init__(self, name: str, clock: Clock, serviced: list[str], cost: float = 0.00002) -> None:
        self.name, self.clock, self.serviced, self.cost = name, clock, serviced, cost
        self.closed = False
        self.port = SimpleNamespace(fileno=lambda: None, poll=lambda stop_at=None: 0)

    def service(self, now: float) -> None:
        self.serviced.append(self.name)
        self.clock.now += self.cost


def fleet_hub(n: int) -> tuple[LinkHub, Clock, list[str]]:
    clock, serviced = Clock(), []
    links = [ServicedLink(f"v{i}", clock, serviced) for i in range(n)]
    return LinkHub(links, clock=clock), clock, serviced  # type: ignore[arg-type]


def test_a_service_sweep_stops_where_a_tick_is_due_and_goes_on_from_the_next_link() -> None:
    hub, clock, serviced = fleet_hub(200)
    hub.pump(0.0, stop_at=clock.now + 0.00009)  # 20 us a link: a tick is due after the fifth
    assert serviced == [f"v{i}" for i in range(5)]
    clock.now += 0.001
    hub.pump(0.0)  # after the tick: the rest of the sweep, each link once
    assert serviced == [f"v{i}" for i in range(200)]
    clock.now += SERVICE_EVERY / 2
    hub.pump(0.0)
    assert len(serviced) == 200  # the next sweep only SERVICE_EVERY after the last began


def test_a_sweep_that_waited_too_long_is_finished_even_with_a_tick_due() -> None:
    hub, clock, serviced = fleet_hub(10)
    hub.pump(0.0, stop_at=clock.now)  # a tick due already: nothing serviced yet
    assert serviced == []
    clock.now += SERVICE_LONGEST
    hub.pump(0.0, stop_at=clock.now)
    assert len(serviced) == 10


def loop_over(delivery: Any) -> FlightLoop:
    s = SimpleNamespace(delivery=delivery, hub=SimpleNamespace(), clock=None)
    return FlightLoop(s, {}, arrival_time=1.0)  # type: ignore[arg-type]


class Delivery:
    """A plan delivery whose next tick is due at ``due`` (monotonic s, None: none) and goes out on the ``sends``-th call."""

    def __init__(self, due: float | None, sends: int = 1) -> None:
        self.due, self.sends = due, sends
        self.calls: list[str] = []

    def begin(self) -> None:
        self.calls.append("begin")

    def next_due(self) -> float | None:
        return self.due

    def tick(self, now: float) -> bool:
        self.calls.append("tick")
        return self.calls.count("tick") >= self.sends

    def pump(self, hub: Any) -> None:
        self.calls.append("pump")


def test_the_room_before_a_tick_is_judged_by_the_longest_recent_run_of_the_monitor() -> None:
    loop = loop_over(Delivery(due=100.03))
    loop._busy.append(0.02)  # a run that flushed the rows too
    loop._busy.extend([0.001] * (BUSY_KEPT - 2))  # then short ones
    assert not loop._room(100.0)  # 30 ms left: not twice the 20 ms one
    loop._busy.extend([0.001, 0.001])  # the long one is out of the window
    assert loop._room(100.0)


def test_a_whole_fleet_step_of_a_phase_waits_for_a_tick_to_have_gone_out() -> None:
    delivery = Delivery(due=0.0, sends=3)
    loop_over(delivery).after_tick()
    assert delivery.calls == ["begin", "tick", "pump", "tick", "pump", "tick"]
    idle = Delivery(due=None)
    loop_over(idle).after_tick()
    assert idle.calls == ["begin"]  # nothing scheduled: at once


def test_what_a_run_of_the_loop_leaves_is_frozen_and_the_collector_is_back_on() -> None:
    was = gc.isenabled()
    gc.enable()
    try:
        before = gc.get_freeze_count()
        with _collector_held():
            assert not gc.isenabled()
            made = [[i] for i in range(1000)]  # a run's records
        assert gc.isenabled()
        assert gc.get_freeze_count() >= before + len(made)  # not scanned by the collections between two runs
    finally:
        gc.unfreeze()  # as the flight does when it ends
        if not was:
            gc.disable()


def streamed_records(n: int) -> SetpointStreamer:
    """A streamer whose clock is fixed and whose one vehicle has ``n`` setpoints of its hold sent."""
    streamer = SetpointStreamer(MissionClock(1.0), 10.0)
    o = (47.0, 8.0, 488.0)
    traj = Trajectory((Segment.straight("tau-h", 0.0, 1.0, (0.0, 0.0, 5.0), (1.0, 0.0, 5.0), 0.5),))
    table = SetpointTable.build(streamer.grid, traj, VehicleFrame.build("enu", o, o), t_end=1.0, yaw=0.0, frame="enu")
    streamer.add("v0", SimpleNamespace(), table, 0)  # type: ignore[arg-type]
    streamer.clock.fix(100.0)
    streamer.targets["v0"].sent.extend(SentSetpoint(100.0 + k / 10, 100.0 + k / 10, False, 0, k) for k in range(n))
    return streamer


def test_the_setpoint_log_can_stop_between_two_rows_and_go_on_where_it_stopped() -> None:
    streamer = streamed_records(10)
    first = []
    for _, row in streamer.setpoint_rows():
        first.append(row[2])
        if len(first) == 4:
            break
    rest = [row[2] for _, row in streamer.setpoint_rows()]
    assert first + rest == pytest.approx([k / 10 for k in range(10)])  # every row once, in order
    assert list(streamer.setpoint_rows()) == []


def test_a_bounded_row_flush_stops_at_its_time_and_writes_the_rest_next() -> None:
    streamer = streamed_records(10)
    written: list[tuple[str, tuple[float, ...]]] = []
    s = SimpleNamespace(clock=streamer.clock, delivery=streamer, stamp_rows=lambda: None,
                        log=SimpleNamespace(setpoint=lambda vid, row: written.append((vid, row)), flush=lambda: None))
    assert not Session.flush_rows(s, until=0.0)  # type: ignore[arg-type]  # its time has passed: one row, the rest waits
    assert len(written) == 1
    assert Session.flush_rows(s)  # type: ignore[arg-type]
    assert [row[2] for _, row in written] == pytest.approx([k / 10 for k in range(10)])


def test_a_row_flush_takes_half_the_time_left_before_a_tick_and_never_long(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(loop_module, "time", SimpleNamespace(monotonic=lambda: 100.0))
    assert loop_over(Delivery(due=100.03)).flush_until() == pytest.approx(100.015)  # half the 30 ms left
    assert loop_over(Delivery(due=110.0)).flush_until() == pytest.approx(100.0 + FLUSH_LONGEST)
    assert loop_over(Delivery(due=100.003)).flush_until() == pytest.approx(100.003 - ROOM)
    assert loop_over(Delivery(due=99.0)).flush_until() == pytest.approx(100.0)  # a tick overdue: one row, no more
