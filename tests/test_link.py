"""The GCS side of a vehicle link, against a scripted MAVLink peer on loopback.

The peer is a real pymavlink endpoint (``udpin`` on a free port) driven step by step
from the same thread, so every exchange is deterministic: it answers what the test
tells it to, and records what the GCS sent.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.mavlink.connection import validate_connection
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.modes import mode_number
from gcs_tau.mavlink.signing import signing_key_bytes


class Peer:
    """A scripted vehicle: HEARTBEAT on every step, COMMAND_ACK per a policy."""

    def __init__(self, autopilot: int = mavlink.MAV_AUTOPILOT_PX4, sysid: int = 7, key: bytes | None = None) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=sysid, source_component=1)
        self.port = self.conn.port.getsockname()[1]
        self.autopilot = autopilot
        self.commands: list = []
        self.ignore_first: set[int] = set()
        self.lose_first_ack: set[int] = set()
        """commands carried out whose first COMMAND_ACK is lost on the way back"""
        self.refuse_retries = False
        """a retry (confirmation > 0) is answered MAV_RESULT_FAILED, as a vehicle already doing it"""
        self.apply_mode = True
        self.answer_timesync = False
        self.silent = False
        self.custom_mode = 0
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def step(self) -> None:
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "COMMAND_LONG":
                self.commands.append(msg)
                if self.silent:
                    continue
                if msg.command in self.ignore_first:
                    self.ignore_first.discard(msg.command)
                    continue
                if self.refuse_retries and msg.confirmation > 0:
                    self.conn.mav.command_ack_send(msg.command, mavlink.MAV_RESULT_FAILED, 0, 0, 255, 190)
                    continue
                if msg.command == mavlink.MAV_CMD_DO_SET_MODE and self.apply_mode:
                    self.custom_mode = (int(msg.param2) << 16) | (int(msg.param3) << 24) if self.autopilot == mavlink.MAV_AUTOPILOT_PX4 else int(msg.param2)
                if msg.command in self.lose_first_ack:
                    self.lose_first_ack.discard(msg.command)
                    continue
                self.conn.mav.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)
            elif msg.get_type() == "TIMESYNC" and msg.tc1 == 0 and self.answer_timesync:
                self.conn.mav.timesync_send(123456789, msg.ts1)
        if self.conn.last_address is not None or getattr(self.conn, "clients", None):
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.custom_mode, mavlink.MAV_STATE_STANDBY)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def peer():
    p = Peer()
    yield p
    p.close()


def connect(peer: Peer, tmp_path: Path | None = None, **kw) -> tuple[VehicleLink, LinkHub]:
    link = VehicleLink("v1", peer.url, tlog=None if tmp_path is None else tmp_path / "v1.tlog", **kw)
    hub = LinkHub([link])
    assert hub.wait_until(lambda: link.state.heartbeats > 0, 5.0, on_step=peer.step)
    return link, hub


@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "udpout:192.168.1.10:14550", "udp:127.0.0.1:14540", "tcp:127.0.0.1:5760",
                                 "tcpin:0.0.0.0:5760", "udpbcast:192.168.1.255:14550", "/dev/ttyUSB0", "/dev/ttyACM0,57600", "COM3,115200"])
def test_valid_connection_strings_pass(url):
    assert validate_connection(url) == url


@pytest.mark.parametrize("url", ["", "udp:", "udpin:0.0.0.0", "udpin:0.0.0.0:99999", "http://x:1", "tcp:host", "14550", "udpout:a b:1"])
def test_invalid_connection_strings_are_input_errors_naming_them(url):
    with pytest.raises(InputError) as err:
        validate_connection(url, where="vehicle uav3")
    assert "vehicle uav3" in str(err.value) and repr(url.strip()) in str(err.value)


def test_opening_a_link_validates_the_string_first():
    with pytest.raises(InputError, match="uavX"):
        VehicleLink("uavX", "udpin:nowhere")


def test_signing_key_is_sha256_of_the_passphrase_like_mavproxy():
    assert signing_key_bytes("secret passphrase") == hashlib.sha256(b"secret passphrase").digest()
    raw = bytes(range(32))
    assert signing_key_bytes(raw) == raw
    for weak in ("", "   ", "secret7"):  # empty, blank, shorter than 8 characters: no key anyone could guess
        with pytest.raises(InputError, match=r"empty passphrase|too weak"):
            signing_key_bytes(weak)
    with pytest.raises(InputError):
        signing_key_bytes(b"short")


def test_heartbeat_gives_sysid_and_autopilot(peer):
    link, hub = connect(peer)
    try:
        assert link.state.sysid == 7 and link.state.compid == 1
        assert link.state.autopilot == "px4"
        assert link.heartbeat_age() < 5.0
    finally:
        hub.close()


def test_unknown_autopilot_needs_the_forced_one():
    p = Peer(autopilot=mavlink.MAV_AUTOPILOT_GENERIC)
    try:
        link, hub = connect(p, autopilot="ardupilot")
        assert link.state.heartbeat_autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        assert link.require_autopilot() == "ardupilot"
        hub.close()
    finally:
        p.close()


def test_command_is_retried_with_confirmation_until_acknowledged(peer):
    link, hub = connect(peer)
    try:
        peer.ignore_first.add(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
        pc = link.arm(timeout=0.1, attempts=3)
        assert hub.wait_until(lambda: pc.done, 5.0, on_step=peer.step)
        assert pc.accepted and pc.attempts == 2
        sent = [c for c in peer.commands if c.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
        assert [c.confirmation for c in sent] == [0, 1]
        assert sent[0].target_system == 7 and sent[0].param1 == 1
    finally:
        hub.close()


def test_command_without_ack_gives_up_after_bounded_tries(peer):
    link, hub = connect(peer)
    try:
        peer.silent = True
        pc = link.rtl(timeout=0.05, attempts=4)
        assert hub.wait_until(lambda: pc.done, 5.0, on_step=peer.step)
        assert pc.result is None and pc.attempts == 4
        assert "no COMMAND_ACK after 4 tries" in pc.describe()
        assert len([c for c in peer.commands if c.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH]) == 4
    finally:
        hub.close()


def test_commands_with_the_same_id_are_queued_not_lost(peer):
    link, hub = connect(peer)
    try:
        a = link.request_message_interval(33, 10.0)
        b = link.request_message_interval(32, 5.0)
        assert hub.wait_until(lambda: a.done and b.done, 5.0, on_step=peer.step)
        assert a.accepted and b.accepted
        got = [(int(c.param1), c.param2) for c in peer.commands if c.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL]
        assert got == [(33, 1e5), (32, 2e5)]
    finally:
        hub.close()


def test_px4_mode_change_sends_main_and_sub_mode_and_is_seen_in_heartbeat(peer):
    link, hub = connect(peer)
    try:
        pc = link.set_mode("OFFBOARD")
        assert hub.wait_until(lambda: pc.done and link.in_mode("OFFBOARD"), 5.0, on_step=peer.step)
        cmd = [c for c in peer.commands if c.command == mavlink.MAV_CMD_DO_SET_MODE][-1]
        cm = mode_number("px4", "OFFBOARD")
        assert (int(cmd.param2), int(cmd.param3)) == ((cm >> 16) & 0xFF, (cm >> 24) & 0xFF)
        assert link.state.mode == "OFFBOARD"
    finally:
        hub.close()


def test_tlog_is_read_by_mavlogdump(peer, tmp_path):
    link, hub = connect(peer, tmp_path)
    pc = link.set_mode("OFFBOARD")
    hub.wait_until(lambda: pc.done, 5.0, on_step=peer.step)
    hub.close()
    tool = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(tool), "--types", "HEARTBEAT,COMMAND_LONG,COMMAND_ACK", str(tmp_path / "v1.tlog")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "COMMAND_LONG" in out.stdout and "COMMAND_ACK" in out.stdout and "autopilot : 12" in out.stdout


def test_signed_link_accepts_the_right_key():
    key = signing_key_bytes("fleet-key")
    p = Peer(key=key)
    try:
        link, hub = connect(p, signing_key=key)
        assert link.signing_counts["good"] > 0 and link.signing_counts["bad_signature"] == 0
        pc = link.arm(timeout=0.2)
        assert hub.wait_until(lambda: pc.done, 5.0, on_step=p.step) and pc.accepted
        assert p.commands[-1].get_signed()
        hub.close()
    finally:
        p.close()


@pytest.mark.parametrize("vehicle_key,counter", [(signing_key_bytes("other fleet key"), "bad_signature"), (None, "unsigned")], ids=["wrong-key", "unsigned"])
def test_signed_link_rejects_wrong_or_missing_signatures(vehicle_key, counter):
    p = Peer(key=vehicle_key)
    try:
        link = VehicleLink("v1", p.url, signing_key=signing_key_bytes("fleet-key"))
        hub = LinkHub([link])
        assert not hub.wait_until(lambda: link.state.heartbeats > 0, 0.5, on_step=p.step)
        assert link.signing_counts[counter] > 0
        hub.close()
    finally:
        p.close()


def test_a_command_whose_ack_was_lost_is_judged_by_the_vehicle_state(peer):
    """The mode change is carried out, its ACK lost, the retry refused (the vehicle is already in
    the mode, as ArduPilot refuses a second takeoff once in the air): done, by the vehicle's state."""
    link, hub = connect(peer)
    try:
        peer.lose_first_ack.add(mavlink.MAV_CMD_DO_SET_MODE)
        peer.refuse_retries = True
        pc = link.set_mode("OFFBOARD", timeout=0.2, attempts=3)
        assert hub.wait_until(lambda: pc.done, 5.0, on_step=peer.step)
        assert pc.accepted and pc.by_state and not pc.acknowledged
        assert "the vehicle shows it" in pc.describe()
    finally:
        link.close()


def test_a_refused_retry_stays_refused_when_the_vehicle_does_not_show_it(peer):
    link, hub = connect(peer)
    try:
        peer.ignore_first.add(mavlink.MAV_CMD_DO_SET_MODE)  # the first try never arrives
        peer.refuse_retries = True
        pc = link.set_mode("OFFBOARD", timeout=0.2, attempts=3)
        assert hub.wait_until(lambda: pc.done, 5.0, on_step=peer.step)
        assert not pc.accepted and pc.result == mavlink.MAV_RESULT_FAILED and pc.acknowledged
        assert not link.in_mode("OFFBOARD")
    finally:
        link.close()


def test_link_latency_is_half_the_shortest_timesync_round_trip(peer):
    link, hub = connect(peer)
    try:
        hub.wait_until(lambda: False, 0.6, on_step=peer.step)
        assert link.latency == 0.0  # a vehicle that does not answer TIMESYNC is taken as near
        peer.answer_timesync = True
        assert hub.wait_until(lambda: link.latency > 0.0, 3.0, on_step=peer.step)
        assert link.latency < 0.05  # loopback, driven from this thread
    finally:
        link.close()


def test_a_global_position_of_zeros_is_no_position(peer):
    """ArduCopter SITL streams GLOBAL_POSITION_INT with lat = lon = 0 until its EKF uses GPS (~42 s):
    that is no position (it would put every booting vehicle at 0 N 0 E, 0 m from the others)."""
    link, hub = connect(peer)
    try:
        peer.conn.mav.global_position_int_send(1000, 0, 0, 0, 0, 0, 0, 0, 65535)
        hub.wait_until(lambda: False, 0.3, on_step=peer.step)
        assert link.state.position is None and link.state.last_rx is not None
        peer.conn.mav.global_position_int_send(2000, 473977420, 85455940, 488000, 0, 0, 0, 0, 65535)
        assert hub.wait_until(lambda: link.state.position is not None, 5.0, on_step=peer.step)
        assert abs(link.state.position.lat - 47.397742) < 1e-9
    finally:
        hub.close()
