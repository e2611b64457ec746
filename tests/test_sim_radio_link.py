"""The simulated radio between a ground station and the simulated fleet (``gcs-tau sim --radio``): the
transport relays every packet both ways through it (real UDP loopback, a fake wall clock for the radio)."""

from __future__ import annotations

import select
import socket

import numpy as np
import pytest

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.sim.radio import Radio
from gcs_tau.sim.transport import RadioUplink, SharedSocket, UdpTransport


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def gcs_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def readable(sock: socket.socket, timeout: float = 2.0) -> bool:
    return bool(select.select([sock], [], [], timeout)[0])


def recv_all(sock: socket.socket, wait: float) -> list[bytes]:
    out = []
    while readable(sock, wait):
        out.append(sock.recv(65535))
        wait = 0.05
    return out


def heartbeat(sysid: int = 255, target: int | None = None) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if target is None:
        return mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
    return mav.command_long_encode(target, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)


def test_the_fleets_one_radio_holds_each_uplink_packet_for_its_airtime_and_hands_it_to_its_target_once():
    clock = Clock()
    radio = Radio(9600)  # 960 B/s
    shared = SharedSocket(radio=radio, wall=clock)
    rng = np.random.default_rng(0)
    got: list[tuple[int, bytes]] = []
    ts = [UdpTransport(shared=shared, sysid=k, rng=rng, wall=clock) for k in (1, 2)]
    gcs = gcs_socket()
    try:
        land = heartbeat(target=2)
        gcs.sendto(land, ("127.0.0.1", shared.port))
        assert readable(shared.sock)
        shared.receive(0.0, lambda sysid, data: got.append((sysid, data)))
        assert got == []  # on the air
        clock.t = 0.9 * len(land) / 960
        assert shared.flush_radio(0.0, lambda sysid, data: got.append((sysid, data))) == pytest.approx(len(land) / 960)
        assert got == []
        clock.t = len(land) / 960
        assert shared.flush_radio(0.0, lambda sysid, data: got.append((sysid, data))) is None
        assert got == [(2, land)]  # once, to the vehicle it targets
        f = radio.figures()
        assert (f["up"]["packets"], f["up"]["bytes"], f["down"]["packets"]) == (1, len(land), 0)
        assert ts[1].stats["rx_packets"] == 1 and ts[0].stats["rx_packets"] == 0
    finally:
        gcs.close()
        shared.close()


def test_downlink_packets_share_the_channel_go_out_in_turn_and_are_dropped_when_the_air_side_buffer_is_full():
    clock = Clock()
    radio = Radio(9600, buffer_bytes=400)
    shared = SharedSocket(radio=radio, wall=clock)
    rng = np.random.default_rng(0)
    a, b = (UdpTransport(shared=shared, sysid=k, rng=rng, wall=clock) for k in (1, 2))
    gcs = gcs_socket()
    try:
        shared.peers[gcs.getsockname()] = 0.0  # the GCS talked to the fleet
        pkt = bytes(96)  # 0.1 s on the air
        for t in (a, b, a, b, a, b):
            t.send(pkt, 0.0)
        f = radio.figures()
        assert (f["down"]["packets"], f["down"]["dropped"]) == (4, 2)  # 400 bytes wait at most
        clock.t = 0.15
        assert a.flush_delayed(lambda _d: None, 0.0) == pytest.approx(0.3)
        b.flush_delayed(lambda _d: None, 0.0)
        assert len(recv_all(gcs, 1.0)) == 1  # the first only: the second is still on the air
        clock.t = 0.45
        for t in (a, b):
            t.flush_delayed(lambda _d: None, 0.0)
        assert len(recv_all(gcs, 1.0)) == 3
        assert radio.figures()["peak_queue_s"] == pytest.approx(0.3)
    finally:
        gcs.close()
        shared.close()


def test_a_vehicle_with_a_socket_of_its_own_has_a_radio_of_its_own_both_ways():
    clock = Clock()
    radio = Radio(9600)
    t = UdpTransport(rng=np.random.default_rng(0), wall=clock, radio=radio)
    gcs = gcs_socket()
    got: list[bytes] = []
    try:
        hb = heartbeat()
        gcs.sendto(hb, ("127.0.0.1", t.port))
        assert readable(t.sock)
        t.receive(0.0, got.append)
        assert got == [] and t.peers == {}
        clock.t = 1.0
        t.flush_delayed(got.append, 0.0)
        assert got == [hb] and gcs.getsockname() in t.peers  # the GCS is a peer once its packet arrived
        t.send(bytes(96), 1.0)
        assert recv_all(gcs, 0.2) == []
        clock.t = 1.1
        t.flush_delayed(got.append, 1.0)
        assert recv_all(gcs, 1.0) == [bytes(96)]
        f = radio.figures()
        assert (f["up"]["bytes"], f["down"]["bytes"]) == (len(hb), 96)
    finally:
        gcs.close()
        t.close()


def test_a_vehicle_on_the_shared_socket_cannot_have_a_radio_of_its_own():
    shared = SharedSocket(radio=Radio(9600))
    try:
        with pytest.raises(ValueError, match="fleet's radio"):
            UdpTransport(shared=shared, sysid=1, rng=np.random.default_rng(0), radio=Radio(9600))
    finally:
        shared.close()


def test_datagrams_a_starved_simulator_reads_late_are_offered_over_the_gap_not_in_one_burst():
    def offer_batch(gap: float) -> dict:
        clock = Clock()
        radio = Radio(9600, buffer_bytes=1850)  # 960 B/s: 96 bytes take 0.1 s
        up = RadioUplink(radio, clock)
        up.due()  # the loop looked at t = 0
        clock.t = gap
        up.hold([(("127.0.0.1", 1), bytes(96))] * 20)
        return radio.figures()["up"]

    at_once, late = offer_batch(0.0), offer_batch(1.0)
    assert at_once["dropped"] == late["dropped"] == 0  # the ground station's serial port paces them
    assert at_once["peak_queue_s"] == pytest.approx(1.9)  # the last waits for the 19 before it
    assert late["peak_queue_s"] == pytest.approx(0.95)  # they came over the 1 s the loop was away: the last waits less
