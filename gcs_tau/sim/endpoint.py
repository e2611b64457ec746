"""One simulated vehicle's MAVLink 2 endpoint on UDP loopback.

The endpoint binds its own UDP port (``127.0.0.1:PORT``) and answers whoever sends to it:
a GCS connects with ``udpout:127.0.0.1:PORT`` (pymavlink) or ``udpout://127.0.0.1:PORT``
(MAVSDK) and **speaks first** (any packet, typically its 1 Hz HEARTBEAT, registers it as
a peer; MAVSDK does this by itself, a pymavlink script sends one heartbeat). With
``out`` addresses configured the vehicle **speaks first** to them as well (ArduPilot
SITL's ``--out``), so a GCS listening with ``udpin:127.0.0.1:PORT`` discovers it.

It schedules telemetry per message id on the sim clock (defaults below, changed by
MAV_CMD_SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM), answers commands with COMMAND_ACK,
parameters, mission and timesync requests, passes setpoints to the autopilot, applies
the link faults (loss, latency, drop-off) and MAVLink 2 signing.
"""

from __future__ import annotations

import heapq
import math
import socket
import time
from collections.abc import Callable

import numpy as np

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.messages import ACC_IGNORE, POS_IGNORE, VEL_IGNORE
from gcs_tau.mavlink.signing import signing_key_bytes
from gcs_tau.sim.autopilot import (
    ACCEPTED,
    FAILED,
    PREARM,
    SENSORS,
    UNSUPPORTED,
    Autopilot,
    Setpoint,
)
from gcs_tau.sim.dynamics import FleetDynamics

M = mavlink
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 2.0,
}
"""Telemetry sent without being asked (Hz, sim time): the rates of ArduPilot's default
stream rates / PX4's ``mavlink start -m normal`` order of magnitude."""

STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
}
"""ArduPilot's legacy REQUEST_DATA_STREAM groups (the subset simulated)."""

COMMAND_MSGS = {M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_MODE}
SETPOINT_MSGS = {M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT}
MAX_PEERS = 8
"""Most recent peers served (a real UDP link keeps answering its peer; old ones are dropped past this)."""
SIGNING_EPOCH = 1420070400  # 2015-01-01, MAVLink signing timestamps are 10 us units since then


def signing_timestamp(wall: float | None = None) -> int:
    """Current MAVLink signing timestamp (10 us since 2015-01-01)."""
    return int(((time.time() if wall is None else wall) - SIGNING_EPOCH) * 1e5)


class _Writer:
    """File-like sink handed to pymavlink: every packed message goes through the link's fault layer."""

    def __init__(self, link: VehicleLink) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        self.link._emit(bytes(buf))


class VehicleLink:
    """The MAVLink endpoint of one vehicle (one UDP socket, one system id, component 1)."""

    def __init__(
        self,
        ap: Autopilot,
        dyn: FleetDynamics,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        out: tuple[tuple[str, int], ...] = (),
        signing_key: str | None = None,
        loss: float = 0.0,
        latency_ms: float = 0.0,
        drop_link_at: float | None = None,
        rng: np.random.Generator | None = None,
        pos_noise: float = 0.0,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.ap = ap
        self.dyn = dyn
        self.i = ap.i
        self.sysid = ap.sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.host, self.port = self.sock.getsockname()[:2]
        self.out = tuple(out)
        self.peers: dict[tuple[str, int], float] = {}
        self.mav = mavlink.MAVLink(_Writer(self), srcSystem=self.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.rejected = {"commands": 0, "setpoints": 0, "other": 0}
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key_bytes(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = signing_timestamp()
            self.mav.signing.allow_unsigned_callback = self._reject_unsigned
        self.loss = float(loss)
        self.latency = float(latency_ms) / 1000.0
        self.drop_link_at = drop_link_at
        self.rng = rng or np.random.default_rng(0)
        self.pos_noise = float(pos_noise)
        self.wall = wall
        self.intervals: dict[int, float] = {k: 1.0 / v for k, v in DEFAULT_RATES_HZ.items()}
        self.next_due: dict[int, float] = {k: 0.0 for k in self.intervals}
        self._next_any = 0.0
        self._delayed_out: list[tuple[float, int, tuple[str, int], bytes]] = []
        self._delayed_in: list[tuple[float, int, bytes, tuple[str, int]]] = []
        self._seq = 0
        self.stats = {"rx_packets": 0, "tx_packets": 0, "rx_dropped": 0, "tx_dropped": 0, "ignored_other_sysid": 0}
        self.sent_home = False
        self.now = 0.0

    # ------------------------------------------------------------------ transport
    @property
    def connection(self) -> str:
        """pymavlink connection string a GCS uses for this vehicle."""
        return f"udpout:{self.host}:{self.port}"

    @property
    def mavsdk_url(self) -> str:
        """MAVSDK connection URL for this vehicle."""
        return f"udpout://{self.host}:{self.port}"

    def dropped(self) -> bool:
        return self.drop_link_at is not None and self.now >= self.drop_link_at

    def _emit(self, buf: bytes) -> None:
        if self.dropped():
            return
        now_wall = self.wall()
        targets = list(self.peers) + list(self.out)
        for addr in targets:
            if self.loss > 0.0 and self.rng.random() < self.loss:
                self.stats["tx_dropped"] += 1
                continue
            if self.latency > 0.0:
                self._seq += 1
                heapq.heappush(self._delayed_out, (now_wall + self.latency, self._seq, addr, buf))
            else:
                self._sendto(buf, addr)

    def _sendto(self, buf: bytes, addr: tuple[str, int]) -> None:
        try:
            self.sock.sendto(buf, addr)
            self.stats["tx_packets"] += 1
        except OSError:
            pass  # peer gone (ECONNREFUSED on loopback): a radio link would drop it too

    def receive(self) -> None:
        """Read every datagram waiting on the socket (non-blocking) and handle or delay it."""
        now_wall = self.wall()
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self.stats["rx_packets"] += 1
            if self.dropped():
                self.stats["rx_dropped"] += 1
                continue
            if self.loss > 0.0 and self.rng.random() < self.loss:
                self.stats["rx_dropped"] += 1
                continue
            if self.latency > 0.0:
                self._seq += 1
                heapq.heappush(self._delayed_in, (now_wall + self.latency, self._seq, data, addr))
            else:
                self._datagram(data, addr)

    def flush_delayed(self) -> float | None:
        """Deliver delayed packets that are due; returns the wall time of the next one (or None)."""
        now_wall = self.wall()
        while self._delayed_out and self._delayed_out[0][0] <= now_wall:
            _t, _s, addr, buf = heapq.heappop(self._delayed_out)
            self._sendto(buf, addr)
        while self._delayed_in and self._delayed_in[0][0] <= now_wall:
            _t, _s, data, addr = heapq.heappop(self._delayed_in)
            self._datagram(data, addr)
        nxt = [q[0][0] for q in (self._delayed_out, self._delayed_in) if q]
        return min(nxt) if nxt else None

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if addr not in self.peers and len(self.peers) >= MAX_PEERS:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
        self.peers[addr] = self.wall()
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed traffic must never stop the vehicle
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            try:
                self.handle(msg)
            except Exception:  # noqa: BLE001
                continue

    def _reject_unsigned(self, _mav: mavlink.MAVLink, msg_id: int) -> bool:
        if msg_id in COMMAND_MSGS:
            self.rejected["commands"] += 1
        elif msg_id in SETPOINT_MSGS:
            self.rejected["setpoints"] += 1
        else:
            self.rejected["other"] += 1
        return False

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ telemetry
    def service(self, now: float) -> None:
        """Send every telemetry message that is due at sim time ``now`` (and a HEARTBEAT on change)."""
        self.now = now
        ap = self.ap
        if ap.changed:
            ap.changed = False
            self.send_msg(M.MAVLINK_MSG_ID_HEARTBEAT)
            self.next_due[M.MAVLINK_MSG_ID_HEARTBEAT] = now + self.intervals.get(M.MAVLINK_MSG_ID_HEARTBEAT, 1.0)
        while ap.texts:
            sev, text = ap.texts.popleft()
            self.mav.send(self.mav.statustext_encode(sev, text.encode()))
        if not self.sent_home and ap.ready(now):
            self.sent_home = True
            self.send_msg(M.MAVLINK_MSG_ID_HOME_POSITION)
            self.send_msg(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        if now < self._next_any:
            return
        nxt = math.inf
        for mid, due in self.next_due.items():
            if due <= now:
                self.send_msg(mid)
                interval = self.intervals[mid]
                due = due + interval if due + interval > now else now + interval
                self.next_due[mid] = due
            nxt = min(nxt, due)
        self._next_any = nxt

    def send_msg(self, msg_id: int) -> bool:
        """Send one message by id now; False if this vehicle cannot produce it."""
        build = _BUILDERS.get(msg_id)
        if build is None:
            return False
        msg = build(self)
        if msg is None:
            return False
        self.mav.send(msg)
        return True

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 interval (us, sim time)."""
        if msg_id not in _BUILDERS:
            return UNSUPPORTED
        if interval_us < 0:
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
        else:
            if interval_us == 0:
                if msg_id not in DEFAULT_RATES_HZ:
                    self.intervals.pop(msg_id, None)
                    self.next_due.pop(msg_id, None)
                    self._next_any = 0.0
                    return ACCEPTED
                interval = 1.0 / DEFAULT_RATES_HZ[msg_id]
            else:
                interval = max(interval_us * 1e-6, 0.001)
            self.intervals[msg_id] = interval
            self.next_due[msg_id] = self.now
        self._next_any = 0.0
        return ACCEPTED

    # ------------------------------------------------------------------ incoming
    def handle(self, msg: mavlink.MAVLink_message) -> None:
        """Dispatch one received message (already signature-checked)."""
        if msg.get_srcSystem() == self.sysid:
            return
        mtype = msg.get_type()
        tsys = getattr(msg, "target_system", None)
        if tsys is not None and tsys not in (0, self.sysid):
            self.stats["ignored_other_sysid"] += 1
            return
        tcomp = getattr(msg, "target_component", None)
        if tcomp is not None and tcomp not in (0, 1) and mtype not in ("SET_MODE",):
            return
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg)

    def ack(self, msg: mavlink.MAVLink_message, command: int, result: int) -> None:
        self.mav.send(self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _command(self, msg: mavlink.MAVLink_message, cmd: int, p: list[float]) -> None:
        now = self.now
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.ack(msg, cmd, self.set_interval(int(p[0]), p[1]))
            return
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            if mid not in _BUILDERS:
                self.ack(msg, cmd, UNSUPPORTED)
                return
            self.ack(msg, cmd, ACCEPTED)
            iv = self.intervals.get(mid)
            self.mav.send(self.mav.message_interval_encode(mid, -1 if iv is None else int(iv * 1e6)))
            return
        if cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_GET_HOME_POSITION):
            mid = {M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                   M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(cmd, int(p[0]))
            if mid not in _BUILDERS:
                self.ack(msg, cmd, UNSUPPORTED)
                return
            if _BUILDERS[mid](self) is None:
                self.ack(msg, cmd, FAILED)
                return
            self.ack(msg, cmd, ACCEPTED)
            self.send_msg(mid)
            return
        result = self.ap.command(cmd, p, now)
        self.ack(msg, cmd, result)

    def on_command_long(self, msg: mavlink.MAVLink_message) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, msg.command, [float(x) for x in p])

    def on_command_int(self, msg: mavlink.MAVLink_message) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(msg, msg.command, [float(x) for x in p])

    def on_set_mode(self, msg: mavlink.MAVLink_message) -> None:
        result = self.ap.set_mode_message(msg.base_mode, msg.custom_mode, self.now)
        # ArduPilot acks SET_MODE with command = the SET_MODE message id; PX4 with DO_SET_MODE
        cmd = M.MAVLINK_MSG_ID_SET_MODE if self.ap.kind == "ardupilot" else M.MAV_CMD_DO_SET_MODE
        self.ack(msg, cmd, result)

    def on_local_ned(self, msg: mavlink.MAVLink_message) -> None:
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                         M.MAV_FRAME_BODY_OFFSET_NED):
            self.ap.counts["setpoints_ignored"] += 1
            return
        pos, vel, acc = _mask_fields(msg, mask)
        d, i = self.dyn, self.i
        yaw = d.yaw[i]
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            vel = None if vel is None else rot @ vel
            acc = None if acc is None else rot @ acc
            if pos is not None and frame == M.MAV_FRAME_BODY_OFFSET_NED:
                pos = rot @ pos
        if pos is not None and frame in (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            pos = pos + d.p[i]
        sp_yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED) and sp_yaw is not None:
            sp_yaw += float(yaw)
        self.ap.setpoint(Setpoint(self.now, pos, vel, acc, sp_yaw), self.now)

    def on_global_int(self, msg: mavlink.MAVLink_message) -> None:
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                         M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            self.ap.counts["setpoints_ignored"] += 1
            return
        pos, vel, acc = _mask_fields(msg, mask, global_int=True)
        if pos is not None:
            lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
            alt = float(msg.alt)
            if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                alt += self.ap.home[2]
            pos = np.asarray(self.ap.global_to_local(lat, lon, alt), float)
        if self.ap.kind == "ardupilot":
            acc = None  # ArduPilot's GLOBAL_INT handler uses position/velocity only (an
            # acceleration-only target becomes "nothing used", which makes it stop)
        sp_yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        self.ap.setpoint(Setpoint(self.now, pos, vel, acc, sp_yaw), self.now)

    def on_timesync(self, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 == 0:
            tsys = getattr(msg, "target_system", None)
            if tsys is None:
                self.mav.send(self.mav.timesync_encode(int(self.now * 1e9), msg.ts1))
            else:
                self.mav.send(self.mav.timesync_encode(int(self.now * 1e9), msg.ts1, msg.get_srcSystem(),
                                                       msg.get_srcComponent()))

    def _param_value(self, name: str) -> None:
        names = list(self.ap.params)
        self.mav.send(self.mav.param_value_encode(name.encode(), self.ap.param_encode(name),
                                                  self.ap.param_types[name], len(names), names.index(name)))

    def on_param_request_list(self, _msg: mavlink.MAVLink_message) -> None:
        for name in list(self.ap.params):
            self._param_value(name)

    def on_param_request_read(self, msg: mavlink.MAVLink_message) -> None:
        names = list(self.ap.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._param_value(names[msg.param_index])
            return
        name = _param_name(msg.param_id)
        if name in self.ap.params:
            self._param_value(name)

    def on_param_set(self, msg: mavlink.MAVLink_message) -> None:
        name = _param_name(msg.param_id)
        if name not in self.ap.params:
            return
        value = self.ap.param_decode(name, float(msg.param_value))
        if math.isfinite(value):
            self.ap.params[name] = value
        self._param_value(name)

    def on_request_data_stream(self, msg: mavlink.MAVLink_message) -> None:
        groups = list(STREAM_GROUPS) if msg.req_stream_id == M.MAV_DATA_STREAM_ALL else [msg.req_stream_id]
        for g in groups:
            for mid in STREAM_GROUPS.get(g, ()):
                if msg.start_stop and msg.req_message_rate > 0:
                    self.set_interval(mid, 1e6 / msg.req_message_rate)
                else:
                    self.set_interval(mid, -1)

    def on_mission_request_list(self, msg: mavlink.MAVLink_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        self.mav.send(self.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, mtype))

    def on_mission_count(self, msg: mavlink.MAVLink_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        self.mav.send(self.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                  M.MAV_MISSION_UNSUPPORTED, mtype))

    def on_mission_clear_all(self, msg: mavlink.MAVLink_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        self.mav.send(self.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                  M.MAV_MISSION_ACCEPTED, mtype))

    # ------------------------------------------------------------------ message builders
    def _true_global(self) -> tuple[float, float, float]:
        p = self.dyn.p[self.i]
        if self.pos_noise > 0.0:
            p = p + self.rng.normal(0.0, self.pos_noise, 3)
        return self.ap.local_to_global(p)

    def boot_ms(self) -> int:
        return int(self.now * 1000.0) & 0xFFFFFFFF


def _param_name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _mask_fields(msg: mavlink.MAVLink_message, mask: int, global_int: bool = False):
    """(pos, vel, acc) as (3,) arrays, None where the type_mask ignores them.

    For GLOBAL_INT the position is a placeholder the caller converts from lat/lon/alt.
    """
    if mask & POS_IGNORE:
        pos = None
    else:
        pos = np.zeros(3) if global_int else np.array([msg.x, msg.y, msg.z], float)
    vel = None if mask & VEL_IGNORE else np.array([msg.vx, msg.vy, msg.vz], float)
    acc = None if mask & ACC_IGNORE else np.array([msg.afx, msg.afy, msg.afz], float)
    return pos, vel, acc


# ---------------------------------------------------------------------- builders


def _heartbeat(link: VehicleLink):
    return link.mav.heartbeat_encode(*link.ap.heartbeat_fields(link.now), 3)


def _sys_status(link: VehicleLink):
    volt, cur, rem = link.ap.battery()
    health = link.ap.sensors_health(link.now)
    present = SENSORS | PREARM
    return link.mav.sys_status_encode(present, present, health, 200, int(volt * 1000), int(cur * 100), rem,
                                      0, 0, 0, 0, 0, 0)


def _battery_status(link: VehicleLink):
    volt, cur, rem = link.ap.battery()
    cells = [int(volt * 1000)] + [65535] * 9
    return link.mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                          int(cur * 100), int(link.ap.consumed_mah), -1, rem)


def _system_time(link: VehicleLink):
    return link.mav.system_time_encode(int(time.time() * 1e6), link.boot_ms())


def _gps_raw_int(link: VehicleLink):
    ready = link.ap.ready(link.now)
    lat, lon, alt = link._true_global()
    v = link.dyn.v[link.i]
    gs = math.hypot(v[0], v[1])
    cog = int((math.degrees(math.atan2(v[1], v[0])) % 360.0) * 100) if gs > 0.2 else 65535
    return link.mav.gps_raw_int_encode(int(link.now * 1e6), 3 if ready else 1, int(round(lat * 1e7)),
                                       int(round(lon * 1e7)), int(alt * 1000), 70 if ready else 9999,
                                       110 if ready else 9999, int(gs * 100), cog, 14 if ready else 3,
                                       int(alt * 1000), 300, 500, 100, 0, 0)


def _global_position_int(link: VehicleLink):
    lat, lon, alt = link._true_global()
    d, i = link.dyn, link.i
    v = d.v[i]
    hdg = int((math.degrees(d.yaw[i]) % 360.0) * 100) % 36000
    return link.mav.global_position_int_encode(link.boot_ms(), int(round(lat * 1e7)), int(round(lon * 1e7)),
                                               int(round(alt * 1000)), int(round((alt - link.ap.home[2]) * 1000)),
                                               int(round(v[0] * 100)), int(round(v[1] * 100)), int(round(v[2] * 100)),
                                               hdg)


def _local_position_ned(link: VehicleLink):
    d, i = link.dyn, link.i
    p = d.p[i]
    if link.pos_noise > 0.0:
        p = p + link.rng.normal(0.0, link.pos_noise, 3)
    v = d.v[i]
    return link.mav.local_position_ned_encode(link.boot_ms(), float(p[0]), float(p[1]), float(p[2]),
                                              float(v[0]), float(v[1]), float(v[2]))


def _attitude(link: VehicleLink):
    d, i = link.dyn, link.i
    r = d.rates[i]
    return link.mav.attitude_encode(link.boot_ms(), float(d.roll[i]), float(d.pitch[i]), float(d.yaw[i]),
                                    float(r[0]), float(r[1]), float(r[2]))


def _attitude_quaternion(link: VehicleLink):
    d, i = link.dyn, link.i
    cr, sr = math.cos(d.roll[i] / 2), math.sin(d.roll[i] / 2)
    cp, sp = math.cos(d.pitch[i] / 2), math.sin(d.pitch[i] / 2)
    cy, sy = math.cos(d.yaw[i] / 2), math.sin(d.yaw[i] / 2)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy)
    r = d.rates[i]
    return link.mav.attitude_quaternion_encode(link.boot_ms(), *q, float(r[0]), float(r[1]), float(r[2]))


def _vfr_hud(link: VehicleLink):
    d, i = link.dyn, link.i
    v = d.v[i]
    gs = math.hypot(v[0], v[1])
    alt = link.ap.home[2] - float(d.p[i, 2])
    thr = int(min(100.0, 100.0 * float(d.thrust[i]) / (2 * 9.80665)))
    return link.mav.vfr_hud_encode(gs, gs, int(math.degrees(d.yaw[i]) % 360), thr, alt, float(-v[2]))


def _extended_sys_state(link: VehicleLink):
    return link.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, link.ap.landed_state())


def _home_position(link: VehicleLink):
    if not link.ap.ready(link.now):
        return None
    lat, lon, alt = link.ap.home
    return link.mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                                         0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(link.now * 1e6))


def _gps_global_origin(link: VehicleLink):
    if not link.ap.ready(link.now):
        return None
    lat, lon, alt = link.ap.ekf_origin
    return link.mav.gps_global_origin_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                                             int(link.now * 1e6))


CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)


def _autopilot_version(link: VehicleLink):
    ap = link.ap
    if ap.kind == "ardupilot":
        caps = CAPABILITIES | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        version = (4 << 24) | (5 << 16) | (7 << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
    else:
        caps = CAPABILITIES | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        version = (1 << 24) | (15 << 16) | (0 << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
    uid = 0x6763735F74617500 | ap.sysid
    return link.mav.autopilot_version_encode(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
                                             uid, [0] * 18)


_BUILDERS: dict[int, Callable[[VehicleLink], object]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gps_global_origin,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}

_HANDLERS: dict[str, Callable[[VehicleLink, mavlink.MAVLink_message], None]] = {
    "COMMAND_LONG": VehicleLink.on_command_long,
    "COMMAND_INT": VehicleLink.on_command_int,
    "SET_MODE": VehicleLink.on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": VehicleLink.on_local_ned,
    "SET_POSITION_TARGET_GLOBAL_INT": VehicleLink.on_global_int,
    "TIMESYNC": VehicleLink.on_timesync,
    "PARAM_REQUEST_LIST": VehicleLink.on_param_request_list,
    "PARAM_REQUEST_READ": VehicleLink.on_param_request_read,
    "PARAM_SET": VehicleLink.on_param_set,
    "REQUEST_DATA_STREAM": VehicleLink.on_request_data_stream,
    "MISSION_REQUEST_LIST": VehicleLink.on_mission_request_list,
    "MISSION_COUNT": VehicleLink.on_mission_count,
    "MISSION_CLEAR_ALL": VehicleLink.on_mission_clear_all,
}
