"""One simulated vehicle's MAVLink 2 endpoint: what it answers to what it receives.

The endpoint owns the vehicle's MAVLink encoder/parser (system id ``sysid``, component
1), signing, its :class:`~gcs_tau.sim.transport.UdpTransport` and its
:class:`~gcs_tau.sim.telemetry.Telemetry`. A GCS connects with
``udpout:127.0.0.1:PORT`` (pymavlink) or ``udpout://127.0.0.1:PORT`` (MAVSDK) and
**speaks first** (any packet, typically its 1 Hz HEARTBEAT, registers it as a peer;
MAVSDK does this by itself, a pymavlink script sends one heartbeat). With ``out``
addresses configured the vehicle **speaks first** to them as well (ArduPilot SITL's
``--out``), so a GCS listening with ``udpin:127.0.0.1:PORT`` discovers it.

Received messages are answered here: commands (COMMAND_LONG/INT, SET_MODE) with
COMMAND_ACK, message-interval and data-stream requests, parameters, mission and
timesync requests; setpoints are converted to LOCAL_NED and passed to the autopilot.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from gcs_tau.mavlink.dialect import enum_name, mavlink
from gcs_tau.mavlink.messages import mask_uses
from gcs_tau.mavlink.signing import sign_encoder
from gcs_tau.sim.autopilot.base import ACCEPTED, FAILED, UNSUPPORTED, AutopilotModel, Setpoint
from gcs_tau.sim.dynamics import FleetDynamics
from gcs_tau.sim.lockstep import StreamMarks
from gcs_tau.sim.playback import SimScripting
from gcs_tau.sim.radio import Radio
from gcs_tau.sim.telemetry import Telemetry
from gcs_tau.sim.transport import Address, SharedSocket, UdpTransport

M = mavlink
COMMAND_JOURNAL = 256
"""Commands an endpoint remembers (the most recent; a flight sends a few dozen)."""
COMMAND_MSGS = {M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_MODE}
SETPOINT_MSGS = {M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT}
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_ALT_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


class _Writer:
    """File-like sink handed to pymavlink: every packed message goes out through the endpoint's transport."""

    def __init__(self, endpoint: VehicleEndpoint) -> None:
        self.endpoint = endpoint

    def write(self, buf: bytes) -> None:
        self.endpoint.transport.send(bytes(buf), self.endpoint.now)


class VehicleEndpoint:
    """The MAVLink endpoint of one simulated vehicle (one UDP socket, one system id, component 1).

    ``now`` is the sim time (s) of the last :meth:`service`; received messages are
    handled at that time. ``signing_key`` is a passphrase (``signing_key_bytes``).
    """

    def __init__(
        self,
        ap: AutopilotModel,
        dyn: FleetDynamics,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        out: tuple[Address, ...] = (),
        signing_key: str | None = None,
        loss: float = 0.0,
        latency_ms: float = 0.0,
        drop_link_at: float | None = None,
        mute_streams_at: float | None = None,
        rng: np.random.Generator | None = None,
        pos_noise: float = 0.0,
        wall: Callable[[], float] = time.monotonic,
        shared: SharedSocket | None = None,
        radio: Radio | None = None,
        corrupt_ftp: bool = False,
        link_cut: tuple[float, float] | None = None,
        player_installed: bool = False,
        lockstep: bool = False,
    ) -> None:
        self.ap = ap
        self.dyn = dyn
        self.i = ap.i
        self.sysid = ap.sysid
        self.now = 0.0
        rng = rng or np.random.default_rng(0)
        self.transport = UdpTransport(host=host, port=port, out=out, loss=loss, latency_ms=latency_ms,
                                      drop_link_at=drop_link_at, rng=rng, wall=wall, shared=shared, sysid=ap.sysid,
                                      radio=radio)
        self.mav = mavlink.MAVLink(_Writer(self), srcSystem=self.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.rejected = {"commands": 0, "setpoints": 0, "other": 0}
        """unsigned or wrongly signed packets dropped, by kind (signing on only)"""
        if signing_key is not None:
            sign_encoder(self.mav, signing_key, self._reject_unsigned)
        self.telemetry = Telemetry(self.mav, ap, dyn, rng=rng, pos_noise=pos_noise, mute_at=mute_streams_at)
        self.scripting = SimScripting(ap, self.mav, corrupt_ftp=corrupt_ftp, link_cut=link_cut,
                                      cut_link=self._cut_link, player_installed=player_installed) if ap.kind == "ardupilot" else None
        """Lua scripting and MAVLink FTP (ArduPilot only): the tau player played on board (:mod:`gcs_tau.sim.playback`)"""
        self.ignored_other_sysid = 0
        self.handler_errors = 0
        """received messages a handler raised on (dropped, as by a real autopilot); :attr:`last_handler_error` tells which"""
        self.last_handler_error: str | None = None
        self.commands: deque[dict] = deque(maxlen=COMMAND_JOURNAL)
        """the commands received: sim time ``t`` (s), ``command`` (MAV_CMD name), ``confirmation``, ``result`` (MAV_RESULT name)"""
        self.stream = StreamMarks() if lockstep else None
        """Lock-stepped (``SimConfig.lockstep``): the marks of its setpoint stream and their horizon (:mod:`gcs_tau.sim.lockstep`)"""

    # ------------------------------------------------------------------ transport
    @property
    def connection(self) -> str:
        """pymavlink connection string a GCS uses for this vehicle."""
        t = self.transport
        return f"udpout:{t.host}:{t.port}"

    @property
    def mavsdk_url(self) -> str:
        """MAVSDK connection URL for this vehicle."""
        t = self.transport
        return f"udpout://{t.host}:{t.port}"

    @property
    def stats(self) -> dict[str, int]:
        """Packet counters of the link (sent, received, lost), messages ignored for another system id, handler errors."""
        return {**self.transport.stats, "ignored_other_sysid": self.ignored_other_sysid, "handler_errors": self.handler_errors}

    def receive(self) -> None:
        """Read every datagram waiting on the socket (non-blocking) and handle or delay it."""
        self.transport.receive(self.now, self._datagram)

    def datagram(self, data: bytes) -> None:
        """Handle one datagram the fleet's shared socket read for this vehicle (faults already applied)."""
        self._datagram(data)

    def flush_delayed(self) -> float | None:
        """Deliver delayed packets that are due; returns the wall time of the next one (or None)."""
        return self.transport.flush_delayed(self._datagram, self.now)

    def _datagram(self, data: bytes) -> None:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # malformed traffic must never stop the vehicle
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            try:
                self.handle(msg)
            except Exception as err:  # a message the handlers cannot take is dropped, as by a real autopilot (and counted)
                self.handler_errors += 1
                self.last_handler_error = f"{msg.get_type()}: {type(err).__name__}: {err}"[:200]

    def _reject_unsigned(self, _mav: mavlink.MAVLink, msg_id: int) -> bool:
        if msg_id in COMMAND_MSGS:
            self.rejected["commands"] += 1
        elif msg_id in SETPOINT_MSGS:
            self.rejected["setpoints"] += 1
        else:
            self.rejected["other"] += 1
        return False

    def before_step(self, now: float) -> None:
        """What the vehicle does on its own clock before each physics step at sim time ``now``: act on the setpoints
        whose marks it reached (lock-stepped only), and run its on-board player (ArduPilot's scheduler runs a Lua
        script on the vehicle's clock: an engine catching up a burst of steps does not leave the player behind)."""
        if self.stream is not None:
            for sp in self.stream.due(now):
                self.ap.setpoint(sp, now)
        self.now = now
        if self.scripting is not None:
            self.scripting.service(now)

    def service(self, now: float) -> None:
        """Send every telemetry message that is due at sim time ``now`` (and a HEARTBEAT on change)."""
        self.now = now
        if self.scripting is not None:
            self.scripting.service(now)
        self.telemetry.service(now)

    def close(self) -> None:
        self.transport.close()

    def _cut_link(self, cut: bool) -> None:
        """The link silent and deaf from now (``cut``), or restored (the scripting's ``link_cut`` fault)."""
        self.transport.drop_link_at = self.now if cut else None

    # ------------------------------------------------------------------ incoming
    def handle(self, msg: mavlink.MAVLink_message) -> None:
        """Dispatch one received message (already signature-checked)."""
        if msg.get_srcSystem() == self.sysid:
            return
        mtype = msg.get_type()
        tsys = getattr(msg, "target_system", None)
        if tsys is not None and tsys not in (0, self.sysid):
            self.ignored_other_sysid += 1
            return
        tcomp = getattr(msg, "target_component", None)
        if tcomp is not None and tcomp not in (0, 1) and mtype != "SET_MODE":
            return
        if self.scripting is not None and mtype == "HEARTBEAT":
            self.scripting.heard(msg, self.now)
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg)

    def ack(self, msg: mavlink.MAVLink_message, command: int, result: int) -> None:
        self.commands.append({"t": round(self.now, 4), "command": enum_name("MAV_CMD", command),
                              "confirmation": int(getattr(msg, "confirmation", 0)), "result": enum_name("MAV_RESULT", result)})
        self.mav.send(self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _command(self, msg: mavlink.MAVLink_message, cmd: int, p: list[float]) -> None:
        now, tm = self.now, self.telemetry
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.ack(msg, cmd, tm.set_interval(int(p[0]), p[1], now))
            return
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            if not tm.knows(mid):
                self.ack(msg, cmd, UNSUPPORTED)
                return
            self.ack(msg, cmd, ACCEPTED)
            iv = tm.interval(mid)
            self.mav.send(self.mav.message_interval_encode(mid, -1 if iv is None else int(iv * 1e6)))
            return
        if cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_GET_HOME_POSITION):
            mid = {M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                   M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(cmd, int(p[0]))
            if not tm.knows(mid):
                self.ack(msg, cmd, UNSUPPORTED)
                return
            reply = tm.build(mid, now)
            if reply is None:
                self.ack(msg, cmd, FAILED)
                return
            self.ack(msg, cmd, ACCEPTED)
            self.mav.send(reply)
            return
        if cmd == M.MAV_CMD_SCRIPTING:
            self.ack(msg, cmd, self.scripting.command(p, now) if self.scripting is not None else UNSUPPORTED)
            return
        self.ack(msg, cmd, self.ap.command(cmd, p, now))

    def on_command_long(self, msg: mavlink.MAVLink_message) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, msg.command, [float(x) for x in p])

    def on_command_int(self, msg: mavlink.MAVLink_message) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(msg, msg.command, [float(x) for x in p])

    def on_set_mode(self, msg: mavlink.MAVLink_message) -> None:
        result = self.ap.set_mode_message(msg.base_mode, msg.custom_mode, self.now)
        self.ack(msg, self.ap.SET_MODE_ACK_COMMAND, result)

    def on_local_ned(self, msg: mavlink.MAVLink_message) -> None:
        frame = msg.coordinate_frame
        if frame not in LOCAL_FRAMES:
            self.ap.counts["setpoints_ignored"] += 1
            return
        use_pos, use_vel, use_acc = mask_uses(msg.type_mask)
        pos = np.array([msg.x, msg.y, msg.z], float) if use_pos else None
        vel = np.array([msg.vx, msg.vy, msg.vz], float) if use_vel else None
        acc = np.array([msg.afx, msg.afy, msg.afz], float) if use_acc else None
        d, i = self.dyn, self.i
        yaw = d.yaw[i]
        if frame in BODY_FRAMES:
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            vel = None if vel is None else rot @ vel
            acc = None if acc is None else rot @ acc
            if pos is not None and frame == M.MAV_FRAME_BODY_OFFSET_NED:
                pos = rot @ pos
        if pos is not None and frame != M.MAV_FRAME_LOCAL_NED:
            pos = pos + d.p[i]
        sp_yaw = _yaw(msg)
        if frame in BODY_FRAMES and sp_yaw is not None:
            sp_yaw += float(yaw)
        sp = Setpoint(self.now, pos, vel, acc, sp_yaw)
        acted = sp if self.stream is None else self.stream.take(sp, int(msg.time_boot_ms), self.now,  # lock-stepped: at its mark
                                                                self.transport.radio_wait)  # and the radio's queue after it
        if acted is not None:
            self.ap.setpoint(acted, self.now)

    def on_global_int(self, msg: mavlink.MAVLink_message) -> None:
        frame = msg.coordinate_frame
        if frame not in GLOBAL_FRAMES:
            self.ap.counts["setpoints_ignored"] += 1
            return
        use_pos, use_vel, use_acc = mask_uses(msg.type_mask)
        pos = None
        if use_pos:
            alt = float(msg.alt) + (self.ap.home[2] if frame in RELATIVE_ALT_FRAMES else 0.0)
            pos = np.asarray(self.ap.global_to_local(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt), float)
        vel = np.array([msg.vx, msg.vy, msg.vz], float) if use_vel else None
        # ArduPilot's GLOBAL_INT handler uses position/velocity only (an acceleration-only
        # target becomes "nothing used", which makes it stop)
        acc = np.array([msg.afx, msg.afy, msg.afz], float) if use_acc and self.ap.GLOBAL_INT_ACCELERATION else None
        self.ap.setpoint(Setpoint(self.now, pos, vel, acc, _yaw(msg)), self.now)

    def on_file_transfer_protocol(self, msg: mavlink.MAVLink_message) -> None:
        if self.scripting is not None:
            self.scripting.on_ftp(msg)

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
        self.telemetry.request_data_stream(msg.req_stream_id, msg.req_message_rate, bool(msg.start_stop), self.now)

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


def _param_name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _yaw(msg: mavlink.MAVLink_message) -> float | None:
    """A SET_POSITION_TARGET_*'s yaw (rad), None when its type_mask ignores it."""
    return None if msg.type_mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)


_HANDLERS: dict[str, Callable[[VehicleEndpoint, mavlink.MAVLink_message], None]] = {
    "COMMAND_LONG": VehicleEndpoint.on_command_long,
    "COMMAND_INT": VehicleEndpoint.on_command_int,
    "SET_MODE": VehicleEndpoint.on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": VehicleEndpoint.on_local_ned,
    "SET_POSITION_TARGET_GLOBAL_INT": VehicleEndpoint.on_global_int,
    "TIMESYNC": VehicleEndpoint.on_timesync,
    "FILE_TRANSFER_PROTOCOL": VehicleEndpoint.on_file_transfer_protocol,
    "PARAM_REQUEST_LIST": VehicleEndpoint.on_param_request_list,
    "PARAM_REQUEST_READ": VehicleEndpoint.on_param_request_read,
    "PARAM_SET": VehicleEndpoint.on_param_set,
    "REQUEST_DATA_STREAM": VehicleEndpoint.on_request_data_stream,
    "MISSION_REQUEST_LIST": VehicleEndpoint.on_mission_request_list,
    "MISSION_COUNT": VehicleEndpoint.on_mission_count,
    "MISSION_CLEAR_ALL": VehicleEndpoint.on_mission_clear_all,
}
