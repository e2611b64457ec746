"""``fly --view`` without a flight: the flight's feed hands the fleet to the view's own process, which serves
it; the feed never waits for that process, and the process ends with the flight, however it ends."""

from __future__ import annotations

import json
import socket
import time
import urllib.request
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from planhelp import straight_plan

from gcs_tau.mavlink.traffic import RateMeter, Traffic
from gcs_tau.view.feed import LiveFeed, decode
from gcs_tau.view.process import LiveViewProcess
from gcs_tau.view.replay import EVENTS_SHOWN

IDS = ["uav1", "uav2", "uav3", "uav4", "uav5"]


def _loop(t: float | None, pos: dict[str, list[float]]) -> tuple[Any, Any]:
    """A flight loop and a monitor's assessment as the feed reads them: each vehicle at ``pos``, on a link."""
    link = SimpleNamespace(state=SimpleNamespace(mode="GUIDED", armed=1, battery_remaining=87),
                           port=SimpleNamespace(traffic=Traffic(RateMeter(), RateMeter())), rx_age=lambda: 0.05)
    s = SimpleNamespace(opts=SimpleNamespace(speedup=2.0), phase="mission", clock=SimpleNamespace(fixed=t is not None),
                        telemetry={v: SimpleNamespace(latest=SimpleNamespace(pos=np.array(p))) for v, p in pos.items()},
                        links={v: link for v in IDS})
    a = SimpleNamespace(t=t or 0.0, errors={v: 0.25 for v in pos}, min_sep=(4.0, ("uav1", "uav2")))
    return SimpleNamespace(s=s), a


def _state(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "state.json", timeout=10) as r:
        return dict(json.loads(r.read()))


def _until(url: str, ok: Any) -> dict[str, Any]:
    """The first state for which ``ok(state)`` holds (a bounded wait for the view's process to apply a message)."""
    for _ in range(300):
        state = _state(url)
        if ok(state):
            return state
        time.sleep(0.05)
    raise AssertionError(f"the view never showed it; last state {state}")


def test_the_view_process_serves_what_the_flight_hands_over_and_ends_with_it() -> None:
    view = LiveViewProcess(straight_plan(), (-3.0, 12.0), 0.5, "127.0.0.1", 0)
    try:
        assert view.token is None and view.url == f"http://127.0.0.1:{view.address[1]}/"
        assert _state(view.url)["status"] == "connecting"
        view.feed.event("mission start", None, 0.0, {})
        view.feed.status(*_loop(3.0, {"uav1": [1.0, 2.0, 3.0]}))
        state = _until(view.url, lambda s: s["t"] == 3.0)
        assert state["status"] == "mission" and [v["id"] for v in state["vehicles"]] == IDS
        uav1, uav2 = state["vehicles"][:2]
        assert uav1["reported"] == [1.0, 2.0, 3.0] and uav1["tracking_error"] == 0.25 and uav1["mode"] == "GUIDED"
        assert uav1["link_age"] == 0.1 and uav1["battery"] == 87 and uav2["reported"] is None  # vehicle s: 0.05 wall s x 2
        assert state["min_separation"] == {"value": 4.0, "pair": ["uav1", "uav2"]}
        view.feed.event("abort", None, 4.5, {"reason": "tracking error of uav1 is 0.6 m (limit 0.5 m)", "where": (1, 2)})
        state = _until(view.url, lambda s: s["abort_reason"] is not None)
        assert state["abort_reason"] == "tracking error of uav1 is 0.6 m (limit 0.5 m)" and state["status"] == "aborted"
        assert state["events"][-1].endswith("where=(1, 2))")
    finally:
        cost = view.stop()
    assert view.proc.poll() is not None  # the view's process is gone
    assert cost.sent == 1 and cost.dropped == 0 and cost.flight_cpu_s > 0
    assert view.stop() == cost
    with pytest.raises(OSError):
        socket.create_connection(view.address, timeout=5).close()


def test_the_view_process_ends_when_the_flight_process_is_gone() -> None:
    view = LiveViewProcess(straight_plan(), (-3.0, 12.0), None, "127.0.0.1", 0)
    view.feed.sock.close()  # as the kernel does when the flight's process dies
    try:
        assert view.proc.wait(timeout=30) == 0
    finally:
        view.stop()


def test_a_view_process_that_does_not_read_never_holds_the_flight_up() -> None:
    flight_end, view_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    with flight_end, view_end:
        feed = LiveFeed(flight_end, IDS, period=0.0)
        for _ in range(20_000):  # far more than the socket's buffer holds
            feed.status(*_loop(1.0, {v: [0.0, 0.0, 1.0] for v in IDS}))
            if feed.dropped:
                break
        assert feed.dropped == 1 and feed.open  # dropped, not waited for
        for k in range(EVENTS_SHOWN + 10):
            feed.event("note", "uav1", float(k), {"k": k})  # not sent either: kept, the last EVENTS_SHOWN
        feed.event("abort", None, 5.0, {"reason": "operator"})
        view_end.setblocking(False)
        while True:
            try:
                view_end.recv(1 << 20)
            except BlockingIOError:
                break
        feed.status(*_loop(2.0, {v: [0.0, 0.0, 1.0] for v in IDS}))  # room again: the kept events go with it
        fleet, events = decode(view_end.recv(1 << 20))
        assert fleet is not None and fleet.t == 2.0 and len(events) == EVENTS_SHOWN and events[-1].name == "abort"
        assert [e.detail["k"] for e in events[:-1]] == list(range(11, EVENTS_SHOWN + 10))


def test_a_snapshot_without_a_new_position_keeps_the_last_tracking_error_known() -> None:
    # telemetry can come slower than snapshots (a slow link, a slowed simulated fleet): the page then keeps
    # showing each vehicle's last tracking error rather than blinking to "-"
    flight_end, view_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    with flight_end, view_end:
        feed = LiveFeed(flight_end, IDS, period=0.0)
        loop, a = _loop(1.0, {"uav1": [0.0, 0.0, 1.0]})
        feed.status(loop, a)
        a.errors = {}  # the monitor ran and saw no new position
        feed.status(loop, a)
        first, _ = decode(view_end.recv(1 << 20))
        second, _ = decode(view_end.recv(1 << 20))
        assert first is not None and second is not None
        assert first.vehicles[0].tracking_error == second.vehicles[0].tracking_error == 0.25
        assert second.vehicles[1].tracking_error is None  # never known: none shown
