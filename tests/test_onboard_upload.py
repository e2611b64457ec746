"""MAVLink FTP (client and the simulator's server), STATUSTEXT chunks joined, the upload's
checks and the ``playback`` key/flag (issue 30 item 1). Loopback-free: a fake link hands each
request to the simulated server and its reply back to the client's handlers."""

from __future__ import annotations

import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.flight.fleetfile import parse_fleet
from gcs_tau.flight.onboard_upload import OnboardRefused, _present, _verify
from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.ftp import DATA_MAX, OP_CRC32, FtpClient, FtpError, FtpPacket, ap_crc32
from gcs_tau.mavlink.statustext import StatusTexts
from gcs_tau.onboard import player_source
from gcs_tau.sim.ftp import SimFtpServer


class _Msg:
    def __init__(self, kind, **fields):
        self._kind = kind
        self.__dict__.update(fields)

    def get_type(self):
        return self._kind


class FakeLink:
    """Requests go to ``server``; its replies reach the handlers; ``drop`` replies are lost first."""

    name = "uav1"
    target = (1, 1)

    def __init__(self, server, drop=0):
        self.server = server
        self.handlers = []
        self.drop = drop
        self.sent = 0

    def send(self, msg):
        self.sent += 1
        reply = self.server.handle(FtpPacket.unpack(msg.payload))
        if reply is None:
            return
        if self.drop > 0:
            self.drop -= 1
            return
        for h in list(self.handlers):
            h(self, _Msg("FILE_TRANSFER_PROTOCOL", payload=list(reply.pack())))


def _wait(cond, _wall):
    return cond()


def test_a_file_written_over_ftp_reads_back_byte_for_byte_and_can_be_removed():
    server = SimFtpServer()
    ftp = FtpClient(FakeLink(server), _wait)
    data = player_source().encode("ascii")
    assert len(data) > 10 * DATA_MAX  # many chunks
    ftp.write_file("scripts/tau_player.lua", data)
    assert server.files["scripts/tau_player.lua"] == data
    assert ftp.read_file("scripts/tau_player.lua") == data
    ftp.write_file("scripts/tau_player.lua", b"short")  # CreateFile truncates
    assert ftp.read_file("scripts/tau_player.lua") == b"short"
    ftp.remove_file("scripts/tau_player.lua")
    assert "scripts/tau_player.lua" not in server.files
    ftp.remove_file("scripts/tau_player.lua")  # missing is fine
    with pytest.raises(FtpError, match="file not found"):
        ftp.read_file("scripts/nothing.txt")
    with pytest.raises(FtpError, match="file not found") as err:
        ftp.write_file("APM/scripts/x.txt", b"x")  # no such folder on the simulator
    assert err.value.code == 10


def test_a_lost_reply_is_asked_again_with_the_same_seq_and_the_write_happens_once():
    server = SimFtpServer()
    link = FakeLink(server, drop=3)
    ftp = FtpClient(link, _wait, attempts=5)
    ftp.write_file("scripts/a.txt", b"x" * 500)
    assert server.files["scripts/a.txt"] == b"x" * 500
    assert ftp.requests == link.sent > 6  # retries went out, the file is still right


def test_no_ftp_answer_names_what_to_check():
    class Deaf(FakeLink):
        def send(self, msg):
            self.sent += 1

    ftp = FtpClient(Deaf(None), _wait, attempts=2)
    with pytest.raises(FtpError, match=r"no FTP answer from vehicle uav1.*MAVLink FTP"):
        ftp.write_file("scripts/a.txt", b"x")


class NoCrcServer(SimFtpServer):
    """A server without CalcFileCRC32 (Nack: unknown command)."""

    def _answer(self, req):
        return self._nack(req, 7) if req.opcode == OP_CRC32 else super()._answer(req)


def test_a_corrupted_upload_is_refused_by_its_crc_on_board_or_by_the_read_back_without_one():
    data = b"gcs-tau-legs 1\n" * 40
    for server, why in ((SimFtpServer(corrupt=True), "on board does not match what was written"),
                        (NoCrcServer(corrupt=True), "read back does not match what was written")):
        link = FakeLink(server)
        ftp = FtpClient(link, _wait)
        ftp.write_file("scripts/tau_legs.txt", data)
        sent = link.sent
        with pytest.raises(OnboardRefused, match=why):
            _verify(ftp, "uav1", "scripts/tau_legs.txt", data)
        if why.startswith("on board"):
            assert link.sent == sent + 1  # one CalcFileCRC32, nothing read over the link


def test_the_crc_on_board_is_ardupilots_and_a_player_already_there_is_not_written_again():
    def bitwise(b):  # AP_Math crc_crc32(0, ...): reflected 0xEDB88320, start 0, no final XOR
        c = 0
        for x in b:
            c ^= x
            for _ in range(8):
                c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
        return c

    player = player_source().encode("ascii")
    assert ap_crc32(b"123456789") == bitwise(b"123456789") == 0x2DFD2D88
    assert ap_crc32(player[:1000]) == bitwise(player[:1000])
    server = SimFtpServer()
    ftp = FtpClient(FakeLink(server), _wait)
    assert _present(ftp, "tau_player.lua", player) is None  # not there: FileNotFound, as ArduCopter 4.6 SITL says
    with pytest.raises(FtpError, match="file not found"):
        ftp.crc32("scripts/tau_player.lua")
    server.files["scripts/tau_player.lua"] = player
    assert ftp.crc32("scripts/tau_player.lua") == ap_crc32(player)
    assert _present(ftp, "tau_player.lua", player) == "scripts"
    assert _present(ftp, "tau_player.lua", player + b"-- edited\n") is None
    assert _present(FtpClient(FakeLink(NoCrcServer()), _wait), "tau_player.lua", player) is None


def test_a_slow_link_waits_longer_for_ftp_replies_before_asking_again():
    ftp = FtpClient(FakeLink(SimFtpServer()), _wait, timeout=0.3)
    assert ftp.wait_s == 0.3
    for rtt in (0.5, 0.6, 0.55, 0.5):
        ftp._measured(rtt)
    assert 0.6 < ftp.wait_s < 1.5  # the measured round trip and its spread, not 0.3 s


def test_the_listing_names_each_file_with_its_size():
    server = SimFtpServer()
    link = FakeLink(server)
    ftp = FtpClient(link, _wait)
    ftp.write_file("scripts/b.txt", b"12345")
    got = ftp.request(3, data=b"scripts")  # ListDirectory
    assert got.data == b"Fb.txt\t5\0"


def test_statustext_chunks_are_joined_into_one_text():
    link = FakeLink(None)
    texts = StatusTexts(link)
    full = "tau: uav1 12 pass legs hash 0123abcd and a tail that makes it long"
    for seq, i in enumerate(range(0, len(full), 50)):
        for h in link.handlers:
            h(link, _Msg("STATUSTEXT", text=full[i:i + 50], id=7, chunk_seq=seq, severity=6))
    for h in link.handlers:
        h(link, _Msg("STATUSTEXT", text="tau: player loaded", id=0, chunk_seq=0, severity=6))
    assert texts.texts == [full, "tau: player loaded"]


def test_the_playback_key_and_flag():
    fleet = parse_fleet({"vehicles": {"a": {"connect": "udpin:127.0.0.1:14550", "playback": "onboard"},
                                      "b": {"connect": "udpin:127.0.0.1:14560"}}})
    assert fleet["a"].playback == "onboard" and fleet["b"].playback == "stream"
    with pytest.raises(InputError, match="playback onboard is for ArduPilot"):
        parse_fleet({"vehicles": {"a": {"connect": "udpin:127.0.0.1:14550", "autopilot": "px4", "playback": "onboard"}}})
    with pytest.raises(InputError, match=r"vehicles\.a\.playback"):
        parse_fleet({"vehicles": {"a": {"connect": "udpin:127.0.0.1:14550", "playback": "lua"}}})
    with pytest.raises(InputError, match="--playback: expected one of stream, onboard"):
        FlyOptions(playback="lua")



def test_a_repeated_open_whose_reply_was_late_is_answered_as_the_first():
    """The reply to CreateFile names the new session, the request session 0: a repeat is still the same request."""
    server = SimFtpServer()

    class Late(FakeLink):
        def send(self, msg):  # every request reaches the server twice, as after a late reply
            pkt = FtpPacket.unpack(msg.payload)
            self.server.handle(pkt)
            super().send(msg)

    ftp = FtpClient(Late(server), _wait)
    ftp.write_file("scripts/a.txt", b"abc" * 100)
    assert ftp.read_file("scripts/a.txt") == b"abc" * 100


def test_a_px4_vehicle_asked_to_play_on_board_stays_streamed():
    from gcs_tau.core.trajectory import Segment, Trajectory
    from gcs_tau.flight.clock import MissionClock
    from gcs_tau.flight.onboard import OnboardPlayback
    from gcs_tau.flight.setpoints import VehicleFrame
    from gcs_tau.flight.streaming import SetpointStreamer
    from gcs_tau.mavlink.autopilots import AUTOPILOTS

    said = []
    streamer = SetpointStreamer(MissionClock(1.0), 20.0)
    d = OnboardPlayback(streamer, {"px1": "onboard"}, None, lambda c, t: c(), lambda *a: said.append(a))
    traj = Trajectory((Segment("tau-h", 0.0, 5.0, (0, 0, 3), (4, 0, 3), (0.5, 0.5, 0.5)),), "stop")
    vf = VehicleFrame.build("enu", (47.0, 8.0, 400.0), (47.0, 8.0, 400.0))
    d.prepare("px1", FakeLink(None), traj, vf, autopilot=AUTOPILOTS["px4"], yaw=0.0, until=7.0)
    assert d.wanted["px1"] == "stream" and not d.vehicles and "px1" in streamer.targets
    assert said[0][:2] == ("playback streamed", "px1") and "PX4 has no on-board player" in said[0][2]
