"""The vehicle endpoint over real UDP loopback, stepped deterministically on the sim clock."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.signing import signing_key_bytes
from gcs_tau.sim import SimConfig, SimEngine, VehicleSpawn
from gcs_tau.sim.telemetry import DEFAULT_RATES_HZ

HOME = (47.397742, 8.545594, 488.0)
M = mavlink


class Harness:
    """An in-process engine and one pymavlink GCS per vehicle; ``pump`` advances sim time."""

    def __init__(self, spawns, **cfg):
        self.engine = SimEngine(spawns, SimConfig(**cfg))
        self.gcs = [mavutil.mavlink_connection(v.connection, source_system=255, source_component=190)
                    for v in self.engine.vehicles]
        self.got: list[list] = [[] for _ in self.gcs]

    def close(self):
        for g in self.gcs:
            g.close()
        self.engine.close()

    def pump(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.engine.dt))):
            for ep in self.engine.endpoints:
                ep.receive()
                ep.flush_delayed()
            self.engine.step()
            self.engine.service()
            self._drain()

    def _drain(self) -> None:
        for k, g in enumerate(self.gcs):
            while True:
                m = g.recv_msg()
                if m is None:
                    break
                if m.get_type() != "BAD_DATA":
                    self.got[k].append((self.engine.t, m))

    def hello(self, k: int = 0) -> None:
        self.gcs[k].mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def ask_streams(self, k: int) -> None:
        """Ask vehicle ``k`` for every default stream of the simulator at its default rate, as a GCS asks ArduPilot."""
        g = self.gcs[k]
        for mid, hz in DEFAULT_RATES_HZ.items():
            g.mav.command_long_send(self.engine.spawns[k].sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1e6 / hz, 0, 0, 0, 0, 0)
        self.pump(0.05)

    def msgs(self, k: int, mtype: str, since: float = -1.0) -> list:
        return [m for t, m in self.got[k] if m.get_type() == mtype and t > since]

    def command(self, k: int, cmd: int, *p: float, target: int | None = None) -> int | None:
        g = self.gcs[k]
        params = list(p) + [0.0] * (7 - len(p))
        t0 = self.engine.t
        g.mav.command_long_send(self.engine.spawns[k].sysid if target is None else target, 1, cmd, 0, *params)
        self.pump(0.05)
        acks = [m for m in self.msgs(k, "COMMAND_ACK", t0 - 1e-9) if m.command == cmd]
        return acks[-1].result if acks else None


@pytest.fixture
def h():
    harness = Harness([VehicleSpawn("a", 1, *HOME, "ardupilot"), VehicleSpawn("p", 2, HOME[0], HOME[1] + 1e-4, HOME[2], "px4")])
    harness.hello(0)
    harness.hello(1)
    harness.pump(1.5)
    harness.ask_streams(0)  # ArduPilot streams only what it is asked for
    yield harness
    harness.close()


def test_heartbeats_at_1hz_with_the_personality_fields(h):
    hb_a, hb_p = h.msgs(0, "HEARTBEAT"), h.msgs(1, "HEARTBEAT")
    assert 1 <= len(hb_a) <= 3
    assert hb_a[-1].autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb_a[-1].type == M.MAV_TYPE_QUADROTOR
    assert hb_p[-1].autopilot == M.MAV_AUTOPILOT_PX4 and hb_p[-1].custom_mode == (4 << 16) | (3 << 24)
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in hb_a)
    assert all(m.get_msgbuf()[0] == 0xFD for _t, m in h.got[0])  # MAVLink 2 framing throughout
    before = len(h.msgs(0, "HEARTBEAT"))
    h.pump(5.0)
    assert len(h.msgs(0, "HEARTBEAT")) - before in (5, 6)


def test_heartbeat_is_sent_at_once_on_mode_and_arming_change(h):
    h.pump(0.3)
    t0 = h.engine.t
    h.gcs[0].mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)  # SET_MODE GUIDED
    h.pump(0.02)
    hb = h.msgs(0, "HEARTBEAT", t0)
    assert hb and hb[0].custom_mode == 4
    ack = h.msgs(0, "COMMAND_ACK", t0)
    assert ack and ack[0].command == M.MAVLINK_MSG_ID_SET_MODE and ack[0].result == M.MAV_RESULT_ACCEPTED
    t1 = h.engine.t
    assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    hb = h.msgs(0, "HEARTBEAT", t1)
    assert hb and hb[0].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert h.engine.t - t1 < 0.1


def test_the_simulated_ardupilot_sends_only_its_heartbeat_until_asked_as_arducopter_sitl():
    h = Harness([VehicleSpawn("a", 1, *HOME, "ardupilot")])
    try:
        h.hello()
        h.pump(2.0)
        # no stream; home and the EKF origin once when they are set, as ArduPilot announces them
        assert {m.get_type() for _t, m in h.got[0]} <= {"HEARTBEAT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"}
        t0 = h.engine.t
        h.gcs[0].mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 1)
        h.pump(1.0)
        assert 3 <= len(h.msgs(0, "GLOBAL_POSITION_INT", t0)) <= 5 and not h.msgs(0, "VFR_HUD")
    finally:
        h.close()


def test_telemetry_content_and_default_rates(h):
    t0 = h.engine.t
    h.pump(2.0)
    gp = h.msgs(0, "GLOBAL_POSITION_INT", t0)
    assert 9 <= len(gp) <= 11  # 5 Hz sim time
    assert abs(gp[-1].lat - round(HOME[0] * 1e7)) <= 1 and abs(gp[-1].alt - 488000) <= 2 and gp[-1].relative_alt == 0
    for mtype in ("LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS", "BATTERY_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE",
                  "SYSTEM_TIME"):
        assert h.msgs(0, mtype, t0), mtype
    assert h.msgs(0, "GPS_RAW_INT")[-1].fix_type == 3
    assert h.msgs(0, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    sys_status = h.msgs(0, "SYS_STATUS")[-1]
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert sys_status.voltage_battery > 14000 and sys_status.battery_remaining > 90
    # home and EKF origin are announced once the position estimate is good, and are the spawn point
    home, origin = h.msgs(1, "HOME_POSITION"), h.msgs(1, "GPS_GLOBAL_ORIGIN")
    assert home and origin and origin[-1].longitude == round((HOME[1] + 1e-4) * 1e7)


def test_set_message_interval_request_message_and_other_sysids(h):
    assert h.command(0, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20_000) == M.MAV_RESULT_ACCEPTED
    t0 = h.engine.t
    h.pump(1.0)
    assert 48 <= len(h.msgs(0, "GLOBAL_POSITION_INT", t0)) <= 52  # 50 Hz
    assert h.command(0, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1) == M.MAV_RESULT_ACCEPTED
    t1 = h.engine.t
    h.pump(1.0)
    assert not h.msgs(0, "ATTITUDE", t1)
    assert h.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1) == M.MAV_RESULT_ACCEPTED
    assert h.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 0) == M.MAV_RESULT_ACCEPTED
    assert h.command(0, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 0) == M.MAV_RESULT_ACCEPTED
    t1 = h.engine.t
    h.pump(1.0)
    assert 1 <= len(h.msgs(1, "VFR_HUD", t1 + 0.1)) <= 3  # back to PX4's default 2 Hz
    assert not h.msgs(0, "GPS_RAW_INT", t1 + 0.1)  # ArduPilot's default on the GCS link: not streamed
    assert h.command(0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_UNSUPPORTED
    t2 = h.engine.t
    assert h.command(1, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
    av = h.msgs(1, "AUTOPILOT_VERSION", t2)
    assert av and av[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert h.command(0, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    assert h.command(0, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) == M.MAV_RESULT_ACCEPTED
    assert h.msgs(0, "GPS_GLOBAL_ORIGIN", t2)[-1].latitude == round(HOME[0] * 1e7)
    assert h.command(0, 31337) == M.MAV_RESULT_UNSUPPORTED
    # addressed to another system id: no answer, no effect
    assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=7) is None
    assert h.engine.endpoints[0].stats["ignored_other_sysid"] >= 1


def test_command_int_timesync_params_and_missions(h):
    g = h.gcs[0]
    t0 = h.engine.t
    g.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0, 0, 0, 0, 0)
    g.mav.timesync_send(0, 123456789)
    g.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    g.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 5.0, M.MAV_PARAM_TYPE_REAL32)
    g.mav.mission_request_list_send(1, 1)
    h.pump(0.05)
    ack = [m for m in h.msgs(0, "COMMAND_ACK", t0) if m.command == M.MAV_CMD_DO_SET_MODE]
    assert ack and ack[0].result == M.MAV_RESULT_ACCEPTED and h.engine.autopilots[0].mode == "GUIDED"
    ts = h.msgs(0, "TIMESYNC", t0)
    assert ts and ts[0].ts1 == 123456789 and ts[0].tc1 > 0
    pv = h.msgs(0, "PARAM_VALUE", t0)
    assert [round(p.param_value, 3) for p in pv if p.param_id == "GUID_TIMEOUT"] == [3.0, 5.0]
    assert h.engine.autopilots[0].params["GUID_TIMEOUT"] == 5.0
    assert h.msgs(0, "MISSION_COUNT", t0)[0].count == 0
    g.mav.param_request_list_send(1, 1)
    h.pump(0.05)
    listed = h.msgs(0, "PARAM_VALUE", h.engine.t - 0.05)
    assert len(listed) == listed[0].param_count == len(h.engine.autopilots[0].params)


def test_guided_setpoints_over_udp_fly_the_vehicle(h):
    sysid = 1
    assert h.command(0, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == M.MAV_RESULT_ACCEPTED
    assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert h.command(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
    h.pump(4.0)
    for _ in range(100):  # 10 Hz setpoints for 10 s
        h.gcs[0].mav.set_position_target_local_ned_send(0, sysid, 1, M.MAV_FRAME_LOCAL_NED, 3576, 8.0, -4.0, -6.0,
                                                        0, 0, 0, 0, 0, 0, 0, 0)
        h.pump(0.1)
    np.testing.assert_allclose(h.engine.dyn.p[0], [8.0, -4.0, -6.0], atol=0.15)
    lp = h.msgs(0, "LOCAL_POSITION_NED")[-1]
    np.testing.assert_allclose([lp.x, lp.y, lp.z], [8.0, -4.0, -6.0], atol=0.15)
    assert h.msgs(0, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    # GLOBAL_INT target (alt AMSL) lands at the same place on the other path
    lat, lon, alt = h.engine.autopilots[0].local_to_global(np.array([0.0, 0.0, -3.0]))
    for _ in range(100):
        h.gcs[0].mav.set_position_target_global_int_send(0, sysid, 1, M.MAV_FRAME_GLOBAL_INT, 3576, round(lat * 1e7),
                                                         round(lon * 1e7), alt, 0, 0, 0, 0, 0, 0, 0, 0)
        h.pump(0.1)
    np.testing.assert_allclose(h.engine.dyn.p[0], [0.0, 0.0, -3.0], atol=0.15)


def test_signing_rejects_and_counts_unsigned_and_wrongly_signed_traffic():
    h = Harness([VehicleSpawn("a", 1, *HOME)], signing_key="secret passphrase")
    try:
        g = h.gcs[0]
        h.hello()
        h.pump(1.5)
        assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) is None  # unsigned: no answer
        g.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3576, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0)
        h.pump(0.05)
        g.setup_signing(signing_key_bytes("wrong passphrase"), sign_outgoing=True)
        assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) is None  # wrong key: no answer
        rejected = h.engine.endpoints[0].rejected
        assert rejected["commands"] == 2 and rejected["setpoints"] == 1
        assert not h.engine.autopilots[0].armed and h.engine.autopilots[0].counts["setpoints"] == 0
        g.setup_signing(signing_key_bytes("secret passphrase"), sign_outgoing=True)
        h.pump(1.0)
        hb = h.msgs(0, "HEARTBEAT")
        assert hb  # the vehicle's own traffic is signed; a GCS with the key reads it
        assert h.command(0, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == M.MAV_RESULT_ACCEPTED
        assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    finally:
        h.close()


def test_faults_loss_and_drop_off():
    # PX4 personalities: they stream unasked, so the loss is measured on many packets
    h = Harness([VehicleSpawn("a", 1, *HOME, "px4", drop_link_at=3.0), VehicleSpawn("b", 2, HOME[0] + 1e-4, HOME[1], HOME[2], "px4")],
                loss=0.3, seed=4)
    try:
        for _ in range(4):
            h.hello(0)
            h.hello(1)
        h.pump(2.5)
        sent = h.engine.endpoints[1].stats["tx_packets"]
        dropped = h.engine.endpoints[1].stats["tx_dropped"]
        assert 0.2 < dropped / (sent + dropped) < 0.4
        n_before = len(h.got[0])
        assert n_before > 0
        h.pump(1.0)  # link a drops at t = 3 s
        t_drop = h.engine.t
        h.pump(2.0)
        assert not [m for t, m in h.got[0] if t > t_drop]
        assert [m for t, m in h.got[1] if t > t_drop]
        assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) is None
    finally:
        h.close()


def test_latency_delays_both_directions_on_the_wall_clock():
    h = Harness([VehicleSpawn("a", 1, *HOME)], latency_ms=200.0)
    clock = {"t": 1000.0}
    link = h.engine.endpoints[0].transport
    link.wall = lambda: clock["t"]
    try:
        h.hello()
        h.gcs[0].mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 100_000, 0, 0, 0, 0, 0)
        h.pump(1.5)  # the hello (and the ATTITUDE request) wait in the inbound queue: no peer yet, nothing received
        assert not h.got[0] and not link.peers
        clock["t"] += 0.21
        h.pump(0.5)  # hello delivered: the vehicle now answers, 200 ms later
        assert not h.got[0] and link.peers and link.queued[0]
        clock["t"] += 0.21
        h.pump(0.05)
        assert h.msgs(0, "HEARTBEAT") or h.msgs(0, "ATTITUDE")
        t0 = h.engine.t
        h.gcs[0].mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0, 0, 0, 0, 0)
        h.pump(0.5)
        assert h.engine.autopilots[0].mode == "STABILIZE"  # still in flight to the vehicle
        clock["t"] += 0.21
        h.pump(0.05)
        assert h.engine.autopilots[0].mode == "GUIDED" and not h.msgs(0, "COMMAND_ACK", t0)
        clock["t"] += 0.21
        h.pump(0.05)
        assert h.msgs(0, "COMMAND_ACK", t0)[0].result == M.MAV_RESULT_ACCEPTED
    finally:
        h.close()


def test_the_endpoint_journals_every_command_and_counts_what_its_handlers_could_not_take(h, monkeypatch):
    # what a lossy flight's record must tell: did the vehicle get the command, and what did it answer
    assert h.command(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == M.MAV_RESULT_FAILED  # not armed
    h.gcs[0].mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 1, 0, 0, 0, 0, 0, 0, 3.0)  # the retry
    h.pump(0.05)
    ep = h.engine.endpoints[0]
    takeoffs = [c for c in ep.commands if c["command"] == "MAV_CMD_NAV_TAKEOFF"]
    assert [(c["confirmation"], c["result"]) for c in takeoffs] == [(0, "MAV_RESULT_FAILED"), (1, "MAV_RESULT_FAILED")]
    assert takeoffs[0]["t"] <= takeoffs[1]["t"] <= h.engine.t
    # a handler that raises drops its message (as a real autopilot would), but it is counted, not hidden
    monkeypatch.setattr(type(h.engine.autopilots[0]), "command", lambda *_a: 1 / 0)
    assert h.command(0, M.MAV_CMD_NAV_LAND) is None
    assert ep.stats["handler_errors"] == 1 and ep.last_handler_error == "COMMAND_LONG: ZeroDivisionError: division by zero"
    links = h.engine.link_stats()
    assert links["a"]["link"]["handler_errors"] == 1 and links["p"]["link"]["handler_errors"] == 0
    assert links["a"]["commands"][-1]["confirmation"] == 1  # the failed LAND got no answer: not journaled and links["a"]["link"]["rx_packets"] > 0


def test_a_fleet_on_one_shared_port_answers_one_gcs_each_vehicle_by_its_sysid():
    engine = SimEngine([VehicleSpawn("a", 1, *HOME, "ardupilot"), VehicleSpawn("p", 2, HOME[0], HOME[1] + 1e-4, HOME[2], "px4")],
                       SimConfig(shared_port=True))
    urls = {v.connection for v in engine.vehicles}
    assert len(urls) == 1
    gcs = mavutil.mavlink_connection(urls.pop(), source_system=255, source_component=190)
    got: list = []

    def pump(seconds: float) -> None:
        for _ in range(max(1, round(seconds / engine.dt))):
            for key, _ev in engine.selector.select(0):  # the engine loop's own read of the shared socket
                key.data.receive()
            engine.step()
            engine.service()
            for _ in range(1000):
                m = gcs.recv_msg()
                if m is None:
                    break
                if m.get_type() != "BAD_DATA":
                    got.append((engine.t, m))

    def acks(since: float, cmd: int) -> dict[int, int]:
        return {m.get_srcSystem(): m.result for t, m in got if t > since and m.get_type() == "COMMAND_ACK" and m.command == cmd}

    try:
        gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        pump(1.5)
        assert {m.get_srcSystem() for _t, m in got if m.get_type() == "HEARTBEAT"} == {1, 2}
        t0 = engine.t
        gcs.mav.command_long_send(2, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 50_000, 0, 0, 0, 0, 0)
        pump(0.1)
        assert acks(t0, M.MAV_CMD_SET_MESSAGE_INTERVAL) == {2: M.MAV_RESULT_ACCEPTED}
        # demultiplexed by target system: vehicle 1 never saw it (not even to ignore it)
        assert engine.endpoints[0].stats["ignored_other_sysid"] == 0 and engine.endpoints[0].stats["rx_packets"] == 1
        t1 = engine.t
        gcs.mav.timesync_send(0, 123)  # no target: every vehicle answers
        pump(0.1)
        assert {m.get_srcSystem() for t, m in got if t > t1 and m.get_type() == "TIMESYNC" and m.ts1 == 123} == {1, 2}
    finally:
        gcs.close()
        engine.close()


def test_the_record_ends_with_the_state_the_fleet_stopped_in(tmp_path):
    """A disarm read after the fleet's last step (the GCS saw it done and stopped the fleet before the next one)
    is in the record: its last row is the state the vehicle was left in, at the last step's time."""
    h = Harness([VehicleSpawn("a", 1, *HOME, "ardupilot")], record_dir=str(tmp_path))
    try:
        h.hello(0)
        h.pump(1.5)
        h.gcs[0].mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)  # GUIDED
        assert h.command(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        h.pump(0.1)
        h.gcs[0].mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        h.engine.endpoints[0].receive()  # read, answered, no step after it
        assert not h.engine.autopilots[0].armed
        stopped_at = h.engine.t
    finally:
        h.close()
    with open(tmp_path / "a.csv", encoding="utf-8") as fh:
        rows = [line.split(",") for line in fh.read().splitlines()[1:]]
    t = np.array([float(r[0]) for r in rows])
    armed = [int(r[16]) for r in rows]
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(stopped_at)
    assert armed[-2] == 1 and armed[-1] == 0
