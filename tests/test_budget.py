"""The link budget (:mod:`gcs_tau.flight.budget`), the byte counters and one shared link's routing."""

from __future__ import annotations

import socket

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.flight.budget import command_burst, link_capacity, packet_bytes, predict, refusal
from gcs_tau.flight.fleetfile import FleetEntry, apply_link_capacity, parse_link_capacity_args
from gcs_tau.flight.streamrates import TelemetryPlan
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.port import LinkPort
from gcs_tau.mavlink.signing import sign_encoder
from gcs_tau.mavlink.tlog import tlog_messages
from gcs_tau.mavlink.traffic import RateMeter

RADIO = "/dev/ttyUSB0,57600"
STREAMS = TelemetryPlan(4.0).flight
"""The telemetry of a flight whose position streams at 4 Hz (the paper mission's, :mod:`gcs_tau.flight.streamrates`)."""


class _Sink:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, buf: bytes) -> None:
        self.buf = bytes(buf)


@pytest.mark.parametrize("signed", [False, True])
def test_a_setpoint_packet_is_predicted_at_its_encoded_size(signed):
    sink = _Sink()
    mav = mavlink.MAVLink(sink, srcSystem=255, srcComponent=190)
    if signed:
        sign_encoder(mav, "a fleet passphrase", lambda *_: False)
    mav.set_position_target_local_ned_send(1234, 3, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1100_0000_0000,
                                           1.5, -2.0, -10.0, 0.5, 0.1, 0.0, 0.01, 0.02, 0.0, 1.0, 0.0)
    assert len(sink.buf) == packet_bytes("SET_POSITION_TARGET_LOCAL_NED", signed) == (78 if signed else 65)


def test_a_serial_links_capacity_is_its_baud_over_ten_bits_and_a_network_link_is_unlimited():
    assert link_capacity(RADIO, 115200, None) == 5760.0
    assert link_capacity("/dev/ttyUSB0", 57600, None) == 5760.0
    assert link_capacity("udpin:0.0.0.0:14550", 115200, None) is None
    assert link_capacity("udpin:0.0.0.0:14550", 115200, 3000.0) == 3000.0


def test_at_20_hz_two_vehicles_fit_a_57600_baud_radio_three_do_not_and_the_refusal_names_a_rate_that_fits():
    two = predict({RADIO: ["a", "b"]}, {RADIO: 5760.0}, rate_hz=20.0, signed=False, streams=STREAMS)
    assert two[0].fits and refusal(two) is None
    three = predict({RADIO: ["a", "b", "c"]}, {RADIO: 5760.0}, rate_hz=20.0, signed=False, streams=STREAMS)
    need = three[0]
    assert not need.fits and need.total > 0.8 * 5760.0
    # the setpoints are 65 B x 20 Hz per vehicle; at the fitting rate the link is at 80 % exactly
    fit = need.fitting_rate()
    again = predict({RADIO: ["a", "b", "c"]}, {RADIO: 5760.0}, rate_hz=fit, signed=False, streams=STREAMS)[0]
    assert again.total == pytest.approx(0.8 * 5760.0)
    text = refusal(three)
    assert text is not None and f"{RADIO} (a, b, c) needs {need.total:.0f} B/s" in text
    assert "80% of its 5760 B/s is 4608 B/s" in text and f"setpoints at {int(fit * 10) / 10:g} Hz would fit" in text


def test_the_paper_fleet_fits_one_57600_baud_radio_at_2_hz_and_twelve_vehicles_at_no_rate():
    paper = predict({RADIO: [f"uav{k}" for k in range(1, 6)]}, {RADIO: 5760.0}, rate_hz=2.0, signed=False, streams=STREAMS)[0]
    assert paper.fits and paper.total < 4000.0
    assert not predict({RADIO: [f"uav{k}" for k in range(1, 6)]}, {RADIO: 5760.0}, rate_hz=20.0, signed=False, streams=STREAMS)[0].fits
    need = predict({RADIO: [f"uav{k}" for k in range(1, 13)]}, {RADIO: 5760.0}, rate_hz=2.0, signed=False, streams=STREAMS)[0]
    assert need.fitting_rate() == 0.0
    assert "even no setpoints would not fit" in (refusal([need]) or "")
    # ten fit only below the rate their autopilots follow (PX4 >= 4 Hz, an unknown autopilot counts as PX4): no rate is offered
    ten = predict({RADIO: [f"uav{k}" for k in range(1, 11)]}, {RADIO: 5760.0}, rate_hz=4.0, signed=False, streams=STREAMS)[0]
    assert 0.0 < ten.fitting_rate() < ten.min_rate_hz == 4.0
    assert "below the 4 Hz its autopilots need: to fly, fewer vehicles on this link" in (refusal([ten]) or "")


def test_signing_and_speedup_raise_the_need_links_without_capacity_always_fit():
    plain = predict({"udpin:0.0.0.0:1": ["a"]}, {}, rate_hz=20.0, signed=False, streams=STREAMS)[0]
    signed = predict({"udpin:0.0.0.0:1": ["a"]}, {}, rate_hz=20.0, signed=True, streams=STREAMS)[0]
    fast = predict({"udpin:0.0.0.0:1": ["a"]}, {}, rate_hz=20.0, signed=False, speedup=2.0, streams=STREAMS)[0]
    assert signed.total > plain.total and fast.up > 1.9 * plain.up - 100 and plain.fits and plain.capacity is None


def test_the_peak_is_the_busiest_one_second_window():
    m = RateMeter()
    for k in range(10):  # 100 B every 0.1 s for 1 s, then a burst of 1000 B within the next second
        m.add(100, k * 0.1)
    for k in range(10):
        m.add(1000, 1.0 + k * 0.01)
    m.add(1, 2.5)
    assert m.bytes == 11001 and m.packets == 21
    assert m.peak_rate() == 10000.0
    assert m.mean() == pytest.approx(11001 / 2.5)
    assert m.recent(2.6) == 10000.0  # the window [1, 2) was the last one closed
    assert m.recent(3.2) == 1.0 and m.recent(4.1) == 0.0  # then [2, 3) with 1 B; then nothing


def test_link_capacity_options_set_every_link_or_one():
    fleet = {"a": FleetEntry("a", "udpin:0.0.0.0:1", sysid=1), "b": FleetEntry("b", "udpin:0.0.0.0:2", sysid=1)}
    caps = parse_link_capacity_args(["4000", "udpin:0.0.0.0:2=900"])
    out = apply_link_capacity(fleet, caps)
    assert out["a"].capacity == 4000 and out["b"].capacity == 900
    with pytest.raises(InputError, match="--link-capacity 'x': expected bytes per second"):
        parse_link_capacity_args(["x"])
    with pytest.raises(InputError, match="no vehicle uses that connection"):
        apply_link_capacity(fleet, parse_link_capacity_args(["udpin:0.0.0.0:3=10"]))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_timesync_is_asked_every_second_then_every_five_once_in_flight_as_the_budget_counts():
    now = [0.0]
    port = LinkPort(f"udpout:127.0.0.1:{_free_port()}", clock=lambda: now[0], heartbeat_period=1e9)
    asked: list[float] = []
    port.send = lambda msg, to=None: asked.append(now[0]) if msg.get_type() == "TIMESYNC" else None  # type: ignore[method-assign]
    try:
        for k in range(41):  # 0-20 s, every 0.5 s; in flight from 3.5 s
            now[0] = 0.5 * k
            if now[0] == 3.5:
                port.timesync_in_flight()
            port.service(now[0])
    finally:
        port.conn.close()
    assert asked == [0.0, 1.0, 2.0, 3.0, 8.0, 13.0, 18.0]
    # in flight the link's request and each vehicle's answer cost one packet per TIMESYNC_FLIGHT_PERIOD
    (need,) = predict({"udpin:0.0.0.0:1": ["a"]}, {}, rate_hz=4.0, signed=False, autopilots={"a": AUTOPILOTS["ardupilot"]},
                      streams=STREAMS)
    assert need.up == pytest.approx(4.0 * 65 + packet_bytes("HEARTBEAT", False) + packet_bytes("TIMESYNC", False) / 5.0)


def test_one_shared_port_routes_each_sysid_to_its_vehicle_and_ignores_other_components(tmp_path):
    port_no = _free_port()
    port = LinkPort(f"udpin:127.0.0.1:{port_no}", heartbeat_period=0.05)
    a = VehicleLink("a", port.url, sysid=1, tlog=tmp_path / "a.tlog", port=port)
    b = VehicleLink("b", port.url, sysid=2, tlog=tmp_path / "b.tlog", port=port)
    senders = {(sysid, comp): mavutil.mavlink_connection(f"udpout:127.0.0.1:{port_no}", source_system=sysid, source_component=comp)
               for sysid, comp in ((1, 1), (2, 1), (3, 1), (1, mavlink.MAV_COMP_ID_CAMERA))}
    hub = LinkHub([a, b])
    try:
        def step() -> None:
            for (sysid, comp), c in senders.items():
                kind = mavlink.MAV_TYPE_CAMERA if comp != 1 else mavlink.MAV_TYPE_QUADROTOR
                c.mav.heartbeat_send(kind, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
                c.mav.global_position_int_send(1000, 10 * sysid + comp, 1, 0, 0, 0, 0, 0, 65535)

        assert hub.wait_until(lambda: a.state.position is not None and b.state.position is not None and 3 in port.seen_sysids,
                              5.0, on_step=step)
        assert a.state.sysid == 1 and a.state.compid == 1 and b.state.compid == 1
        # the camera's position (component 100 of system 1) is not the vehicle's
        assert round(a.state.position.lat * 1e7) == 11 and round(b.state.position.lat * 1e7) == 21
        assert port.seen_sysids == {1, 2, 3}
        assert port.traffic.down.bytes > a.traffic.down.bytes + b.traffic.down.bytes  # sysid 3's packets are nobody's
        hub.pump(0.0)
        assert port.traffic.up.packets >= 1 and a.traffic.up.packets >= port.traffic.up.packets - 1
    finally:
        hub.close()
        for c in senders.values():
            c.close()
    assert port.closed
    for name, sysid in (("a", 1), ("b", 2)):
        sources = {m.get_srcSystem() for m in tlog_messages(tmp_path / f"{name}.tlog")}
        assert sources == {sysid, 255}, (name, sources)


def test_the_downlink_counts_what_each_autopilot_still_sends_unasked_and_the_larger_when_unknown():
    url = "udpin:0.0.0.0:1"
    ap, px4 = AUTOPILOTS["ardupilot"], AUTOPILOTS["px4"]
    by = {name: predict({url: ["a"]}, {}, rate_hz=20.0, signed=False, autopilots={"a": a}, streams=STREAMS)[0]
          for name, a in (("ardupilot", ap), ("px4", px4), ("unknown", None))}
    extra = sum(hz * packet_bytes(n, False) for n, hz in px4.unrequested_hz.items()) - sum(
        hz * packet_bytes(n, False) for n, hz in ap.unrequested_hz.items())
    assert by["px4"].down == pytest.approx(by["ardupilot"].down + extra) and extra > 0
    assert by["unknown"].down == by["px4"].down and by["px4"].up == by["ardupilot"].up
    # the turned-down streams cost their commands once, before the mission
    assert command_burst(False, px4) > command_burst(False, ap)


def test_a_radio_of_vehicles_that_all_play_on_board_fits_at_any_setpoint_rate_or_at_none():
    ids = [f"uav{k}" for k in range(1, 6)]
    onboard = predict({RADIO: ids}, {RADIO: 5760.0}, rate_hz=20.0, signed=False, streams=STREAMS, on_board=ids)[0]
    assert onboard.fits and onboard.fitting_rate() == float("inf")
    assert onboard.record()["fitting_rate_hz"] is None  # "any", not a number of 1e12 Hz
    # the same five, too many for a 1200-baud link even without setpoints: no rate is offered
    slow = predict({RADIO: ids}, {RADIO: 120.0}, rate_hz=20.0, signed=False, streams=STREAMS, on_board=ids)[0]
    assert not slow.fits and slow.fitting_rate() == 0.0
    assert "even no setpoints would not fit" in (refusal([slow]) or "")
