"""The GCS side of one vehicle link (MAVLink 2 over UDP, TCP or serial).

A :class:`VehicleLink` is one vehicle on a physical link (:class:`~gcs_tau.mavlink.port.LinkPort`:
its own, or one shared with other vehicles of other system ids). It is driven
by a single-threaded event loop (:class:`~gcs_tau.mavlink.hub.LinkHub`): ``select()``
over every port's file descriptor, :meth:`VehicleLink.poll` to read what arrived, and
:meth:`VehicleLink.service` to send the GCS heartbeat and retry unacknowledged
commands. Nothing blocks on one vehicle while another needs attention, so a fleet
can be commanded in parallel and setpoints keep streaming while commands wait for
their COMMAND_ACK. Connection strings (and who speaks first on each):
:mod:`gcs_tau.mavlink.connection`.

Times in this module are seconds of ``time.monotonic()`` (the wall clock), except
:class:`~gcs_tau.mavlink.state.VehicleState` telemetry fields, which keep the MAVLink
units named in their docstrings.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs_tau.mavlink.autopilots import AUTOPILOTS, Autopilot, autopilot_of
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.connection import validate_connection
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.port import GCS_COMPONENT_ID, GCS_SYSTEM_ID, NOT_VEHICLES, TIMESYNC_PERIOD, LinkPort, PortError
from gcs_tau.mavlink.state import GeoPoint, LocalPosition, Position, VehicleState
from gcs_tau.mavlink.tlog import TlogWriter
from gcs_tau.mavlink.traffic import Traffic

__all__ = ["GCS_COMPONENT_ID", "GCS_SYSTEM_ID", "TIMESYNC_PERIOD", "LinkError", "VehicleLink"]

RTT_SAMPLES = 10
"""TIMESYNC round trips the latency is the shortest of (the last 10 wall s at :data:`TIMESYNC_PERIOD`, 50 in
flight at :data:`gcs_tau.mavlink.port.TIMESYNC_FLIGHT_PERIOD`)."""
MAX_RTT = 5.0
"""Wall s: a longer round trip is a stale answer, not a measurement."""
CLIMB_SHOWN = 0.5
"""m of climb that show a takeoff command took effect."""


class LinkError(Exception):
    """A link could not be opened or stopped answering (not a user-input error)."""


Handler = Callable[["VehicleLink", Any], None]


class VehicleLink:
    """The GCS side of one vehicle's MAVLink 2 link.

    Parameters
    ----------
    name : the vehicle id (used in messages and logs).
    url : a pymavlink connection string (validated, see :func:`validate_connection`).
    sysid : the vehicle's system id if known; else the first vehicle HEARTBEAT sets it (a
        shared ``port`` needs it).
    autopilot : ``ardupilot``/``px4`` to use when the HEARTBEAT cannot tell (or to check it).
    signing_key : 32-byte key; every packet is signed and unsigned/wrongly signed
        traffic from the vehicle is rejected and counted.
    tlog : path of the ``.tlog`` to write (both directions), or None.
    heartbeat_period : seconds between GCS heartbeats (1.0 for real vehicles).
    clock : the monotonic clock (s).
    port : the physical link when shared with other vehicles (None: a link of its own is opened,
        ``url``, ``baud``, ``signing_key`` and ``heartbeat_period`` apply to it).
    """

    def __init__(
        self,
        name: str,
        url: str,
        *,
        sysid: int | None = None,
        autopilot: Autopilot | None = None,
        signing_key: bytes | None = None,
        tlog: str | Path | None = None,
        heartbeat_period: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        baud: int = 115200,
        port: LinkPort | None = None,
    ) -> None:
        self.name = name
        self.url = validate_connection(url, where=f"vehicle {name}")
        self.clock = clock
        self.forced_autopilot = autopilot
        self.state = VehicleState(sysid=sysid)
        self.handlers: list[Handler] = []
        self.pending: dict[int, PendingCommand] = {}
        self._queued: list[PendingCommand] = []
        self.closed = False
        self.traffic = Traffic.new()
        """this vehicle's bytes: what was sent to it (broadcasts on its link included) and what it sent"""
        self._rtts: deque[float] = deque(maxlen=RTT_SAMPLES)
        if port is not None and port.links and sysid is None:
            raise LinkError(f"vehicle {name}: shares {port.url} with {', '.join(x.name for x in port.links)}: its sysid is needed")
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        if port is None:
            try:
                port = LinkPort(self.url, baud=baud, signing_key=signing_key, heartbeat_period=heartbeat_period, clock=clock)
            except PortError as err:
                if self.tlog is not None:
                    self.tlog.close()
                raise LinkError(f"vehicle {name}: {err}") from err
        self.port = port
        port.attach(self)
        self.signing_key = port.signing_key
        if len(port.links) == 1:  # udpout/tcp: the vehicle learns about us from our first packet.
            port.send_heartbeat()

    # ---- I/O primitives -----------------------------------------------------------

    @property
    def conn(self) -> Any:
        """The pymavlink connection of the physical link (shared with the other vehicles on it)."""
        return self.port.conn

    @property
    def read_delay(self) -> float:
        """Wall s a message handled now may have waited unread (set by the hub on the port before each
        read: how long nobody watched the link; about 0 when the read followed its arrival at once)."""
        return self.port.read_delay

    def fileno(self) -> int | None:
        """The file descriptor to ``select()`` on (the port's; None for ports without one)."""
        return self.port.fileno()

    @property
    def signing_counts(self) -> dict[str, int]:
        """good/bad signature counts and unsigned packets rejected on the link (signing on only)."""
        return self.port.signing_counts

    def send(self, msg: Any) -> None:
        """Pack (sign when signing is on) and send one message to this vehicle; logged in its tlog."""
        if self.closed:
            return
        self.port.send(msg, self)

    def sent(self, buf: bytes | bytearray, now: float) -> None:
        """Count and log a packet the port sent to this vehicle (or to every vehicle on it)."""
        self.traffic.up.add(len(buf), now)
        if self.tlog is not None:
            self.tlog.write(buf)

    def send_heartbeat(self) -> None:
        """Send the GCS HEARTBEAT on the link (once for every vehicle on it)."""
        self.port.send_heartbeat()

    def poll(self) -> int:
        """Read and route every message waiting on the link (every vehicle's on a shared one); return how many."""
        if self.closed:
            return 0
        return self.port.poll()

    def service(self, now: float | None = None) -> None:
        """Send the GCS heartbeat and the TIMESYNC request when due (the port's, once for the link) and
        retry commands whose ACK is late."""
        if self.closed:
            return
        now = self.clock() if now is None else now
        self.port.service(now)
        for pc in list(self.pending.values()):
            if pc.done:
                continue
            if pc.took_effect():
                self._finish(pc, mavlink.MAV_RESULT_ACCEPTED, by_state=True)
            elif now - pc.sent_at >= pc.timeout:
                if pc.refused is not None or pc.attempts >= pc.attempts_max:
                    self._finish(pc, pc.refused)
                else:
                    self._send_command(pc, now)

    def close(self) -> None:
        """Close the tlog, and the port once no other vehicle uses it (idempotent)."""
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self.port.close_if_unused()
        if self.tlog is not None:
            self.tlog.close()

    # ---- incoming -----------------------------------------------------------------

    def received(self, msg: Any, now: float) -> None:
        """Count, log and handle one message the port routed to this vehicle (received at ``now``)."""
        buf = msg.get_msgbuf()
        self.traffic.down.add(len(buf), now)
        if self.tlog is not None:
            self.tlog.write(buf)
        self._handle(msg, now)

    def _handle(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        src = msg.get_srcSystem()
        st = self.state
        if mtype == "HEARTBEAT":
            if not self._is_vehicle_heartbeat(msg):
                return
            if st.sysid is None:
                st.sysid = src
            if src != st.sysid:
                return
            if st.compid is None or msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
                st.compid = msg.get_srcComponent()
            st.heartbeat_autopilot = msg.autopilot
            detected = autopilot_of(msg.autopilot)
            st.autopilot = detected if detected is not None else self.forced_autopilot
            st.mav_type = msg.type
            st.base_mode = msg.base_mode
            st.custom_mode = msg.custom_mode
            st.system_status = msg.system_status
            st.last_heartbeat = now
            st.heartbeats += 1
            st.heartbeat_signed = bool(msg.get_signed())
        if st.sysid is None or src != st.sysid:
            return
        if st.compid is not None and msg.get_srcComponent() != st.compid and mtype != "COMMAND_ACK":
            return  # a camera, gimbal or companion computer of this system: not its autopilot's telemetry
        st.last_rx = now
        if mtype == "GLOBAL_POSITION_INT":
            if msg.lat == 0 and msg.lon == 0:
                return  # no position yet: ArduPilot sends zeros until its EKF has an origin and uses GPS
            st.position = Position(
                msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, msg.relative_alt * 1e-3,
                msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2, msg.time_boot_ms * 1e-3, now,
                None if msg.hdg == 65535 else math.radians(msg.hdg * 1e-2),
            )
        elif mtype == "LOCAL_POSITION_NED":
            st.local = LocalPosition(msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.time_boot_ms * 1e-3, now)
        elif mtype == "GPS_RAW_INT":
            st.gps_fix_type = msg.fix_type
            st.gps_satellites = msg.satellites_visible if msg.satellites_visible != 255 else None
        elif mtype == "SYS_STATUS":
            st.sensors_present = msg.onboard_control_sensors_present
            st.sensors_enabled = msg.onboard_control_sensors_enabled
            st.sensors_health = msg.onboard_control_sensors_health
            if msg.battery_remaining >= 0 or st.battery_remaining is None:
                st.battery_remaining = msg.battery_remaining
        elif mtype == "BATTERY_STATUS":
            if msg.battery_remaining >= 0:
                st.battery_remaining = msg.battery_remaining
        elif mtype == "EXTENDED_SYS_STATE":
            st.landed_state = msg.landed_state
        elif mtype == "HOME_POSITION":
            st.home = GeoPoint(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif mtype == "GPS_GLOBAL_ORIGIN":
            st.origin = GeoPoint(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif mtype == "STATUSTEXT":
            st.statustexts.append(str(msg.text).rstrip("\x00"))
            del st.statustexts[:-50]
        elif mtype == "COMMAND_ACK":
            self._handle_ack(msg)
        elif mtype == "TIMESYNC" and msg.tc1 != 0:
            rtt = now - msg.ts1 * 1e-9  # the answer to our request sent at ts1 (monotonic ns)
            if 0.0 <= rtt <= MAX_RTT:
                self._rtts.append(rtt)
        for h in self.handlers:
            h(self, msg)

    def _is_vehicle_heartbeat(self, msg: Any) -> bool:
        if msg.type in NOT_VEHICLES:
            return False
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        return msg.get_srcSystem() != GCS_SYSTEM_ID or self.state.sysid == GCS_SYSTEM_ID

    def _handle_ack(self, msg: Any) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, GCS_SYSTEM_ID):
            return
        pc = self.pending.get(msg.command)
        if pc is None or pc.done:
            return
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            pc.progress = getattr(msg, "progress", None)
            pc.sent_at = self.clock()  # still alive: restart this attempt's timeout
            return
        if msg.result == mavlink.MAV_RESULT_ACCEPTED or pc.attempts <= 1 or pc.effect is None:
            self._finish(pc, msg.result)
        elif pc.took_effect():
            self._finish(pc, mavlink.MAV_RESULT_ACCEPTED, by_state=True)
        else:  # a retry refused: maybe because the first try worked and its ACK was lost; look again
            pc.refused = msg.result
            pc.sent_at = self.clock()

    def _finish(self, pc: PendingCommand, result: int | None, *, by_state: bool = False) -> None:
        pc.result = result
        pc.by_state = by_state
        pc.done = True
        self.pending.pop(pc.command, None)
        self._start_queued(pc.command)

    # ---- commands -----------------------------------------------------------------

    @property
    def target(self) -> tuple[int, int]:
        """(sysid, compid) of the vehicle's autopilot (compid 1 until a HEARTBEAT)."""
        return (self.state.sysid or 1, self.state.compid or mavlink.MAV_COMP_ID_AUTOPILOT1)

    def _send_command(self, pc: PendingCommand, now: float) -> None:
        sysid, compid = self.target
        p = list(pc.params) + [0.0] * (7 - len(pc.params))
        self.send(self.conn.mav.command_long_encode(sysid, compid, pc.command, pc.attempts, *p))
        pc.attempts += 1
        pc.sent_at = now

    def start_command(
        self, command: int, *params: float, timeout: float = 1.0, attempts: int = 3, supersede: bool = False,
        effect: Callable[[], bool] | None = None,
    ) -> PendingCommand:
        """Send COMMAND_LONG ``command`` with ``params`` (param1..param7).

        :meth:`service` resends it (``confirmation`` + 1) every ``timeout`` wall seconds
        without a COMMAND_ACK, at most ``attempts`` times in all, unless ``effect()`` shows
        it took effect (see :class:`PendingCommand`). COMMAND_ACK names only
        the command id, so one command per id is in flight: another with the same id
        waits in a queue until the first is done, unless ``supersede`` (mode changes,
        arming: the newest wins), which ends the pending one unacknowledged."""
        pc = PendingCommand(int(command), tuple(float(x) for x in params), timeout, max(1, attempts), effect=effect)
        current = self.pending.get(pc.command)
        if current is not None and not current.done:
            if supersede:
                current.done = True
                self._queued = [q for q in self._queued if q.command != pc.command]
            else:
                self._queued.append(pc)
                return pc
        self.pending[pc.command] = pc
        self._send_command(pc, self.clock())
        return pc

    def _start_queued(self, command: int) -> None:
        for i, q in enumerate(self._queued):
            if q.command == command:
                del self._queued[i]
                self.pending[command] = q
                self._send_command(q, self.clock())
                return

    def request_message_interval(self, msg_id: int, rate_hz: float, **kw: Any) -> PendingCommand:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``msg_id`` at ``rate_hz`` (vehicle time)."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1
        return self.start_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, **kw)

    def default_message_interval(self, msg_id: int, **kw: Any) -> PendingCommand:
        """MAV_CMD_SET_MESSAGE_INTERVAL interval 0: ``msg_id`` back at the autopilot's default rate."""
        return self.start_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0, **kw)

    def request_message(self, msg_id: int, **kw: Any) -> PendingCommand:
        """MAV_CMD_REQUEST_MESSAGE: ask the vehicle to send ``msg_id`` once."""
        return self.start_command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id, **kw)

    def set_mode(self, mode: str, **kw: Any) -> PendingCommand:
        """MAV_CMD_DO_SET_MODE with the custom mode of this vehicle's autopilot.

        ArduPilot: param2 = Copter mode number. PX4: param2 = main mode, param3 = sub mode
        (``custom_mode = main << 16 | sub << 24``)."""
        ap = AUTOPILOTS[self.require_autopilot()]
        params = ap.set_mode_params(ap.mode_number(mode))
        return self.start_command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *params, supersede=True,
                                  effect=lambda: self.in_mode(mode), **kw)

    def in_mode(self, mode: str) -> bool:
        """True when the last HEARTBEAT reports ``mode`` (PX4: main and sub mode)."""
        if self.state.autopilot is None or self.state.last_heartbeat is None:
            return False
        return self.state.custom_mode == AUTOPILOTS[self.state.autopilot].mode_number(mode)

    def arm(self, **kw: Any) -> PendingCommand:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1 (normal arming checks apply)."""
        return self.start_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, supersede=True, effect=lambda: self.state.armed, **kw)

    def disarm(self, *, by_state: bool = True, **kw: Any) -> PendingCommand:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0; done once the HEARTBEAT shows the vehicle disarmed, or (not
        ``by_state``: one that showed itself disarmed already, with an arming maybe still on its way) by its COMMAND_ACK only."""
        effect = (lambda: not self.state.armed) if by_state else None
        return self.start_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, supersede=True, effect=effect, **kw)

    def takeoff(self, altitude_amsl: float, **kw: Any) -> PendingCommand:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_amsl`` (m above mean sea level).

        ArduPilot Copter takes param7 relative to home (from GLOBAL_POSITION_INT alt -
        relative_alt, else HOME_POSITION); PX4 takes
        param7 AMSL with lat/lon NaN (take off where it stands). It has taken effect once the
        vehicle is armed and climbing (:meth:`_climbing`)."""
        ap = AUTOPILOTS[self.require_autopilot()]
        kw.setdefault("effect", self._climbing())
        pos = self.state.position
        home_alt = None
        if pos is not None:
            home_alt = pos.alt - pos.relative_alt  # the home the vehicle uses now (ArduPilot resets it when arming)
        elif self.state.home is not None:
            home_alt = self.state.home.alt
        try:
            params = ap.takeoff_params(altitude_amsl, home_alt)
        except ValueError as err:
            raise LinkError(f"vehicle {self.name}: {err}") from None
        return self.start_command(mavlink.MAV_CMD_NAV_TAKEOFF, *params, **kw)

    def _climbing(self) -> Callable[[], bool]:
        """Whether the vehicle, armed, has climbed :data:`CLIMB_SHOWN` m above where it was now,
        or reports itself taking off / in the air (EXTENDED_SYS_STATE)."""
        p0 = self.state.position
        alt0 = p0.alt if p0 is not None else None

        def climbing() -> bool:
            st = self.state
            if not st.armed:
                return False
            if st.landed_state in (mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR):
                return True
            return alt0 is not None and st.position is not None and st.position.alt >= alt0 + CLIMB_SHOWN

        return climbing

    def land(self, **kw: Any) -> PendingCommand:
        """MAV_CMD_NAV_LAND where the vehicle is (lat/lon 0 = current position on both autopilots)."""
        return self.start_command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0, **kw)

    def rtl(self, **kw: Any) -> PendingCommand:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        return self.start_command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, **kw)

    def require_autopilot(self) -> Autopilot:
        """The autopilot (detected, else forced); ``LinkError`` if neither is known."""
        ap = self.state.autopilot or self.forced_autopilot
        if ap is None:
            raise LinkError(
                f"vehicle {self.name}: autopilot not detected from its HEARTBEAT "
                f"(autopilot={self.state.heartbeat_autopilot}); pass --autopilot {self.name}=ardupilot|px4"
            )
        return ap

    # ---- time ---------------------------------------------------------------------

    def heartbeat_age(self, now: float | None = None) -> float:
        """Seconds since the last vehicle HEARTBEAT (inf before the first)."""
        if self.state.last_heartbeat is None:
            return math.inf
        return (self.clock() if now is None else now) - self.state.last_heartbeat

    @property
    def latency(self) -> float:
        """Wall s: the link's one-way latency, half the shortest TIMESYNC round trip of the last
        :data:`RTT_SAMPLES` (0 while none was answered: a vehicle that does not answer
        TIMESYNC is taken as near)."""
        return min(self._rtts) / 2.0 if self._rtts else 0.0

    def rx_age(self, now: float | None = None) -> float:
        """Seconds since the last message of any kind from the vehicle (inf before one)."""
        if self.state.last_rx is None:
            return math.inf
        return (self.clock() if now is None else now) - self.state.last_rx
