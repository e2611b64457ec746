"""The setpoint tick's fast path sends, byte for byte, what pymavlink would (gcs_tau/mavlink/packets.py)."""

from __future__ import annotations

import socket
import time
from types import SimpleNamespace

import numpy as np
import pytest

from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.setpoints import VehicleSetpoints
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import local_ned_message, type_mask
from gcs_tau.mavlink.packets import LOCAL_NED, frame, frame_payloads, local_ned_payloads
from gcs_tau.mavlink.signing import signing_key_bytes

KEY = signing_key_bytes("correct horse battery")


class Wire:
    """A pymavlink encoder's file: keeps what is written."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.packets.append(bytes(buf))


def encoder(signed: bool) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(Wire(), srcSystem=255, srcComponent=190)
    mav.seq = 250  # wraps within the test
    if signed:
        mav.signing.secret_key = KEY
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 3
        mav.signing.timestamp = 123_456_789
    return mav


def rows_of(rng: np.random.Generator, n: int) -> VehicleSetpoints:
    ned, vel, acc = (rng.normal(0.0, s, (n, 3)) for s in (20.0, 2.0, 1.0))
    ned[0] = [-0.0, 0.0, -10.0]  # a signed zero stays signed when not moved on
    vel[-1] = acc[-1] = 0.0  # a row whose trailing fields are zero
    z = np.zeros(n)
    return VehicleSetpoints(t=z, ned=ned, vel=vel, acc=acc, yaw=rng.uniform(-np.pi, np.pi, n), lat=z, lon=z, alt=z)


@pytest.mark.parametrize("signed", [False, True])
def test_fast_packets_are_pymavlinks_bytes(signed: bool) -> None:
    rng = np.random.default_rng(7)
    sp = rows_of(rng, 12)
    ahead = np.where(rng.random(12) < 0.5, 0.0, rng.uniform(0.0, 0.2, 12))
    masks = np.array([type_mask("ardupilot", "local"), type_mask("px4", "local", acceleration=False)] * 6)
    targets = np.column_stack([np.arange(1, 13), np.full(12, 1)])
    ref, fast = encoder(signed), encoder(signed)
    for i in range(12):
        ref.send(local_ned_message(sp, i, time_boot_ms=4_000_000_123, target_system=int(targets[i, 0]), mask=int(masks[i]),
                                   ahead=float(ahead[i])))
    rows = np.column_stack([sp.ned, sp.vel, sp.acc, sp.yaw])
    payloads = local_ned_payloads(4_000_000_123, rows, ahead, masks, targets)
    sent = frame_payloads([fast] * 12, LOCAL_NED.id, LOCAL_NED.crc_extra, payloads)  # one link carrying 12 vehicles
    assert sent == ref.file.packets
    assert (fast.seq, fast.total_packets_sent, fast.total_bytes_sent) == (ref.seq, ref.total_packets_sent, ref.total_bytes_sent)
    assert fast.signing.timestamp == ref.signing.timestamp


@pytest.mark.parametrize("signed", [False, True])
def test_packets_on_several_links_are_numbered_per_link(signed: bool) -> None:
    """Vehicles on two links, interleaved: each link's packets carry its own sequence (and signing timestamps)."""
    refs, fasts = [encoder(signed), encoder(signed)], [encoder(signed), encoder(signed)]
    fasts[1].seq = refs[1].seq = 7
    sp = rows_of(np.random.default_rng(11), 6)
    order = [0, 1, 1, 0, 1, 0]
    mask = type_mask("px4", "local")
    for i, k in enumerate(order):
        refs[k].send(local_ned_message(sp, i, time_boot_ms=99, target_system=i + 1, mask=mask))
    rows = np.column_stack([sp.ned, sp.vel, sp.acc, sp.yaw])
    targets = np.column_stack([np.arange(1, 7), np.ones(6, int)])
    payloads = local_ned_payloads(99, rows, np.zeros(6), np.full(6, mask), targets)
    sent = frame_payloads([fasts[k] for k in order], LOCAL_NED.id, LOCAL_NED.crc_extra, payloads)
    for k in (0, 1):
        assert [b for b, o in zip(sent, order, strict=True) if o == k] == refs[k].file.packets
        assert (fasts[k].seq, fasts[k].total_bytes_sent, fasts[k].signing.timestamp) == (refs[k].seq, refs[k].total_bytes_sent, refs[k].signing.timestamp)


def test_payloads_ending_in_zeros_are_framed_one_by_one_as_pymavlink_cuts_them() -> None:
    ref, fast = encoder(False), encoder(False)
    msgs = [mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3), mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 0)]
    payloads = b"".join(m.unpacker.pack(0, 0, 0, 0, 0, 3) if i == 0 else m.unpacker.pack(0, 6, 8, 0, 0, 0) for i, m in enumerate(msgs))
    for m in msgs:
        ref.send(m)
    assert frame_payloads([fast, fast], msgs[0].id, msgs[0].crc_extra, payloads) == ref.file.packets


def test_trailing_zero_bytes_are_cut_as_pymavlink_cuts_them() -> None:
    ref, fast = encoder(False), encoder(False)
    payload = bytes([1, 2, 0, 0])
    buf = frame(fast, LOCAL_NED.id, LOCAL_NED.crc_extra, payload)
    assert buf[1] == 2  # payload length
    msg = mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
    assert frame(fast, msg.id, msg.crc_extra, msg.unpacker.pack(0, 0, 0, 0, 0, 3)) == msg.pack(ref)


@pytest.mark.parametrize("signed", [False, True])
def test_a_tick_sends_every_vehicle_its_setpoint(signed: bool) -> None:
    """Two vehicles on loopback: each receives the hold row as local_ned_message builds it, correctly signed."""
    sinks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    links: list[VehicleLink] = []
    try:
        for s in sinks:
            s.bind(("127.0.0.1", 0))
            s.settimeout(5.0)
        links = [VehicleLink(f"v{i}", f"udpout:127.0.0.1:{s.getsockname()[1]}", sysid=i + 1, signing_key=KEY if signed else None)
                 for i, s in enumerate(sinks)]
        for s in sinks:
            s.recv(300)  # the GCS heartbeat each link sends when it opens
        rng = np.random.default_rng(3)
        streamer = SetpointStreamer(MissionClock(1.0), 20.0)
        mask = type_mask("ardupilot", "local")
        tables = []
        for link in links:
            sp = rows_of(rng, 1)
            table = SimpleNamespace(vehicle=sp, hold=sp)
            tables.append(table)
            streamer.add(link.name, link, table, mask)  # type: ignore[arg-type]
            streamer.hold_start(link.name)
        streamer.begin()
        hub = LinkHub(links)
        for _ in range(500):  # a tick is due within 50 ms
            if streamer.tick(time.monotonic()):
                break
            streamer.pump(hub)
        for link, s, table in zip(links, sinks, tables, strict=True):
            parser = mavlink.MAVLink(None)
            if signed:
                parser.signing.secret_key = KEY
            got, read = None, 1  # the heartbeat read above
            for _ in range(5):  # past the heartbeat and TIMESYNC the pump sent
                got = parser.decode(bytearray(s.recv(300)))
                read += 1
                if got.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    break
            assert got is not None and got.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and got.get_signed() == signed
            want = local_ned_message(table.hold, 0, time_boot_ms=got.time_boot_ms, target_system=link.state.sysid or 0, mask=mask)
            back = mavlink.MAVLink(None).decode(bytearray(want.pack(mavlink.MAVLink(None))))
            assert [getattr(got, f) for f in LOCAL_NED.fieldnames] == [getattr(back, f) for f in LOCAL_NED.fieldnames]
            assert link.traffic.up.packets == read  # the setpoint counted as sent to it
            assert streamer.targets[link.name].sent[0].row == 0
    finally:
        for link in links:
            link.close()
        for s in sinks:
            s.close()
