"""pymavlink's ``mavutil`` helpers work against the simulated vehicles, as against real SITL."""

from __future__ import annotations

import socket
import time

import pytest

from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.sim import VehicleSpawn

HOME = (47.397742, 8.545594, 488.0)
SPEEDUP = 2.0  # PX4 leaves OFFBOARD after COM_OF_LOSS_T = 1 s sim (0.5 s wall): margin for a loaded CI machine
M = mavlink

pytestmark = pytest.mark.timeout(90)


def _connect(url: str, speak_first: bool = True):
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    if speak_first:  # udpout: the GCS speaks first, like QGroundControl's 1 Hz heartbeat
        conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    _ask_streams(conn, conn.wait_heartbeat(timeout=10))
    return conn


def _ask_streams(conn, hb) -> None:
    """ArduPilot streams nothing but its HEARTBEAT until asked: ask for every stream group, as MAVProxy does."""
    assert hb is not None
    if hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        conn.mav.request_data_stream_send(hb.get_srcSystem(), 1, M.MAV_DATA_STREAM_ALL, 5, 1)


def _ack(conn, command: int, timeout: float = 5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is not None and m.command == command:
            return m.result
    return None


def _wait(conn, mtype: str, pred, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type=mtype, blocking=True, timeout=0.5)
        if m is not None and pred(m):
            return m
    raise AssertionError(f"no {mtype} matching within {timeout} s")


def _ready(conn):
    _wait(conn, "SYS_STATUS", lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK, 10)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_mavutil_set_mode_arm_and_fly_setpoints(sim_fleet, autopilot):
    fleet = sim_fleet([VehicleSpawn("uav1", 1, *HOME, autopilot)], speedup=SPEEDUP)
    conn = _connect(fleet.vehicles[0].connection)
    try:
        assert conn.target_system == 1
        assert (conn.flightmode == "STABILIZE") if autopilot == "ardupilot" else (conn.flightmode == "LOITER")
        _ready(conn)
        mode = "GUIDED" if autopilot == "ardupilot" else "POSCTL"
        conn.set_mode(mode)
        assert _ack(conn, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        _wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and conn.flightmode == mode, 5)
        conn.arducopter_arm()
        assert _ack(conn, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED
        conn.motors_armed_wait()
        assert conn.motors_armed()
        alt = 6.0 if autopilot == "ardupilot" else HOME[2] + 6.0  # ArduPilot: above home; PX4: AMSL
        conn.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, alt)
        assert _ack(conn, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        _wait(conn, "GLOBAL_POSITION_INT", lambda m: m.relative_alt > 5800, 20)
        target = (6.0, -3.0, -8.0)
        mask = 3576  # position only (ArduPilot "Use Position")

        def send():
            conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, *target,
                                                        0, 0, 0, 0, 0, 0, 0, 0)

        for _ in range(5):
            send()
            time.sleep(0.02)
        if autopilot == "px4":
            conn.set_mode("OFFBOARD")  # setpoints already streaming
            assert _ack(conn, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 20
        reached = None
        while time.monotonic() < deadline and reached is None:
            send()
            m = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
            if m is not None and abs(m.x - target[0]) < 0.2 and abs(m.y - target[1]) < 0.2 and abs(m.z - target[2]) < 0.2:
                reached = m
        assert reached is not None
        conn.set_mode("LAND")
        assert _ack(conn, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        conn.motors_disarmed_wait()
        assert not conn.motors_armed()
        assert fleet.stats()["vehicles"][0]["landed"]
    finally:
        conn.close()


def test_refusing_vehicle_answers_failed_with_a_prearm_message(sim_fleet):
    fleet = sim_fleet([VehicleSpawn("bad", 1, *HOME, refuse_arm=True), VehicleSpawn("px", 2, HOME[0], HOME[1] + 1e-4, HOME[2], "px4", refuse_arm=True)])
    for info, expected in zip(fleet.vehicles, (M.MAV_RESULT_FAILED, M.MAV_RESULT_TEMPORARILY_REJECTED), strict=True):
        conn = _connect(info.connection)
        try:
            _wait(conn, "SYS_STATUS", lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS, 10)
            conn.arducopter_arm()
            assert _ack(conn, M.MAV_CMD_COMPONENT_ARM_DISARM) == expected
            text = _wait(conn, "STATUSTEXT", lambda m: True, 5)
            assert text.severity <= M.MAV_SEVERITY_CRITICAL
            time.sleep(0.3)
            _wait(conn, "HEARTBEAT", lambda m, sysid=info.sysid: m.get_srcSystem() == sysid, 5)
            assert not conn.motors_armed()
        finally:
            conn.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_listening_gcs_discovers_a_vehicle_that_speaks_first(sim_fleet):
    port = _free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        sim_fleet([VehicleSpawn("uav1", 1, *HOME)], out_base_port=port)
        hb = conn.wait_heartbeat(timeout=10)  # nothing sent by the GCS
        assert hb is not None and hb.get_srcSystem() == 1
        _ask_streams(conn, hb)
        _ready(conn)
        conn.set_mode("GUIDED")
        assert _ack(conn, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    finally:
        conn.close()
