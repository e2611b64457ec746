"""A tick is built before its deadline and written at it, never before; reading telemetry stops for a tick due."""

from __future__ import annotations

import select
import socket
import time
from types import SimpleNamespace

import numpy as np

from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.setpoints import VehicleSetpoints
from gcs_tau.flight.streaming import WAKE_EARLY, SetpointStreamer
from gcs_tau.flight.timeslice import short_slice, thread_slice
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import type_mask


def hold(z: float) -> SimpleNamespace:
    one = np.zeros((1, 3))
    sp = VehicleSetpoints(t=np.zeros(1), ned=np.array([[0.0, 0.0, -z]]), vel=one, acc=one, yaw=np.zeros(1), lat=np.zeros(1),
                          lon=np.zeros(1), alt=np.zeros(1))
    return SimpleNamespace(vehicle=sp, hold=sp)


def sink_and_link() -> tuple[socket.socket, VehicleLink]:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    return sink, VehicleLink("v0", f"udpout:127.0.0.1:{sink.getsockname()[1]}", sysid=1)


def test_a_tick_is_built_ahead_and_never_written_before_its_deadline() -> None:
    sink, link = sink_and_link()
    try:
        streamer = SetpointStreamer(MissionClock(1.0), 20.0)
        streamer.add("v0", link, hold(10.0), type_mask("ardupilot", "local"))  # type: ignore[arg-type]
        streamer.hold_start("v0")
        streamer.begin()
        hub = LinkHub([link])
        ahead = []
        for _ in range(2000):  # three ticks: 0.1 s at 20 Hz
            due = streamer.next_due()
            assert due is not None
            if streamer.tick(time.monotonic()):
                ahead.append(streamer.targets["v0"].sent[-1].deadline - due)
                if len(ahead) == 3:
                    break
            streamer.pump(hub)
        assert len(ahead) == 3 and min(ahead) >= WAKE_EARLY - 1e-9  # due to be built ahead of its deadline
        assert all(rec.sent >= rec.deadline for rec in streamer.targets["v0"].sent)  # and written at it, not before
    finally:
        link.close()
        sink.close()


def test_a_read_of_telemetry_stops_for_a_tick_due_and_the_rest_is_read_next() -> None:
    sink, link = sink_and_link()
    try:
        _, gcs = sink.recvfrom(300)  # the GCS heartbeat the link sends when it opens: where it listens
        vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        for _ in range(5):
            sink.sendto(vehicle.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0).pack(vehicle), gcs)
        fd = link.port.fileno()
        assert fd is not None and select.select([fd], [], [], 5.0)[0]
        assert link.port.poll(stop_at=0.0) == 1 and link.port.cut  # the tick was due already: one read, the rest waits
        assert link.port.poll() == 4 and not link.port.cut
        assert link.state.heartbeats == 5
    finally:
        link.close()
        sink.close()


def test_the_loop_thread_gets_its_own_time_slice_back() -> None:
    before = thread_slice()
    with short_slice() as took:
        assert not took or thread_slice() == 0.0001
    assert thread_slice() == before
