"""``fly --forward URL``: a ground-station tool listening on URL sees every vehicle, one way."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
from flyhelp import FLY_SPEEDUP, PAPER5, fly_cli, summary

from gcs_tau.core import geo
from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_events
from gcs_tau.mavlink.dialect import mavlink, mavutil


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_listening_tool_sees_every_vehicles_heartbeat_and_position_and_cannot_command_them(tmp_path):
    port = free_udp_port()
    tool = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    heartbeats: dict[int, int] = {}
    positions: dict[int, list[tuple[float, float, float]]] = {}
    stop = threading.Event()

    def listen() -> None:  # what QGroundControl would do: listen, and send its heartbeat and a command back
        last = 0.0
        while not stop.is_set():
            m = tool.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            src = m.get_srcSystem()
            if m.get_type() == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS:
                heartbeats[src] = heartbeats.get(src, 0) + 1
            elif m.get_type() == "GLOBAL_POSITION_INT":
                positions.setdefault(src, []).append((m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3))
            if time.monotonic() - last > 1.0:
                last = time.monotonic()
                tool.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                tool.mav.command_long_send(src, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)  # must not reach anyone

    th = threading.Thread(target=listen, daemon=True)
    th.start()
    log = tmp_path / "log"
    try:
        code = fly_cli("fly", str(PAPER5), "--sim", "--speedup", str(FLY_SPEEDUP), "--forward", f"udpout:127.0.0.1:{port}",
                       "--yes", "--log", str(log))
    finally:
        stop.set()
        th.join(5)
        tool.close()
    s = summary(log)
    # the tool could not disturb the flight: the LAND commands it sent went nowhere
    assert code == 0 and s["status"] == "completed", s["reason"]
    sysids = {v["sysid"] for v in s["vehicles"].values()}
    assert set(heartbeats) == sysids and min(heartbeats.values()) >= 5
    assert set(positions) == sysids
    # the positions it saw are the vehicles': each ends at its goal
    m = load_mission(PAPER5)
    o = (m.origin.lat, m.origin.lon, m.origin.alt)
    by_sysid = {v["sysid"]: vid for vid, v in s["vehicles"].items()}
    goals = {v.id: np.asarray(v.goal) for v in m.vehicles}
    for sysid, seen in positions.items():
        last = geo.geodetic_to_local(*seen[-1], o, "enu")
        assert np.linalg.norm(np.asarray(last) - goals[by_sysid[sysid]]) < 0.5, sysid
    counts = next(e for e in read_events(log) if e["event"] == "forward" and "relayed" in str(e))["outputs"]
    out = counts[f"udpout:127.0.0.1:{port}"]
    assert out["relayed"] > 100 and out["dropped"] > 0
