"""One physical link (a UDP socket, a TCP connection, a serial port) carrying one or more vehicles.

A :class:`LinkPort` owns the pymavlink connection: the one descriptor the hub ``select()``s
on, the GCS heartbeat and TIMESYNC request (sent once per period for the whole link, whatever
the vehicles on it),
MAVLink 2 signing (one key, one signature state per link) and the link's byte counters. Each
vehicle on it is a :class:`~gcs_tau.mavlink.link.VehicleLink` that :meth:`LinkPort.attach`
registers under its system id; what arrives is handed to the vehicle whose system id sent it
(a link with one vehicle hands it everything, as before, so that an unknown sysid is learnt
from the first HEARTBEAT). Vehicle HEARTBEATs of other systems are only remembered
(:attr:`LinkPort.seen_sysids`), to name them when a vehicle never shows up.

Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.traffic import Traffic

if TYPE_CHECKING:
    from gcs_tau.mavlink.link import VehicleLink

GCS_SYSTEM_ID = 255
"""The system id gcs-tau uses (the MAVLink convention for a ground station)."""
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
"""190, the component id of a ground-station application."""
NOT_VEHICLES = (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_TYPE_ADSB,
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_CAMERA)
"""HEARTBEAT types that are not a vehicle's autopilot."""
TIMESYNC_PERIOD = 1.0
"""Wall s between two TIMESYNC requests up to the mission's first seconds (each vehicle answers with its clock;
the round trip is its latency, and the on-board player's start is mapped into its clock from the answers).
TIMESYNC has no target system: one request per link, every vehicle on it answers."""
TIMESYNC_FLIGHT_PERIOD = 5.0
"""Wall s between two TIMESYNC requests once the mission is under way (:meth:`LinkPort.timesync_in_flight`):
a request and its answer cost 30 B each way, 60 B/s of a vehicle's budget at 1 s, 12 at 5 s (issue 25);
what reads them then (the link latency, the on-board player's clock drift) changes over tens of seconds."""
TIMESYNC_ANSWERS = 5.0
"""Answers per wall s a link's TIMESYNC request may cost at most: a link with more vehicles asks less often
(:meth:`LinkPort.timesync_period`; 50 vehicles on one radio: every 10 s, ~150 B/s of answers, not 1.5 kB/s)."""
MAX_READS = 1000
"""Messages read per :meth:`LinkPort.poll` (bounded: never starve the other links)."""


class PortError(Exception):
    """The link could not be opened."""


def packet_bytes(msg: Any) -> int:
    """Bytes of one packet as it was on the wire (framing, payload, signature)."""
    buf = msg.get_msgbuf()
    return len(buf) if buf is not None else 0


class LinkPort:
    """The GCS end of one physical link (one pymavlink connection).

    ``heartbeat_period`` wall s between GCS heartbeats; ``signing_key`` 32 bytes (every packet
    signed; unsigned or wrongly signed traffic rejected and counted).
    """

    def __init__(self, url: str, *, baud: int = 115200, signing_key: bytes | None = None, heartbeat_period: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.url = url
        self.baud = baud
        self.clock = clock
        self.heartbeat_period = heartbeat_period
        self.links: list[VehicleLink] = []
        self.traffic = Traffic.new()
        self.seen_sysids: set[int] = set()
        """system ids of every vehicle HEARTBEAT seen on the link (ours or not)"""
        self.unsigned_rejected = 0
        self.read_delay = 0.0
        """Wall s a message handled now may have waited unread (set by the hub before each read)."""
        self.watched_until = -math.inf
        """Monotonic s until which the hub knows nothing waited unread on the link."""
        self.closed = False
        self.cut = False
        """Whether the last :meth:`poll` left messages unread because a tick was due."""
        self._last_heartbeat = -math.inf
        self._in_flight = False
        self._last_timesync = -math.inf
        try:
            self.conn = mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID,
                                                   autoreconnect=False, retries=2, reconnect_delay=0.2)
        except (OSError, ValueError) as err:
            raise PortError(f"cannot open {url}: {err}") from err
        self.signing_key = signing_key
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=self._unsigned_callback)

    @property
    def shared(self) -> bool:
        """More than one vehicle on this link."""
        return len(self.links) > 1

    def attach(self, link: VehicleLink) -> None:
        """Carry ``link``'s vehicle too (its sysid must be known once the link is shared)."""
        self.links.append(link)

    def fileno(self) -> int | None:
        """The file descriptor to ``select()`` on (None for ports without one)."""
        return getattr(self.conn, "fd", None)

    def _unsigned_callback(self, _mav: Any, _msg_id: int) -> bool:
        self.unsigned_rejected += 1
        return False

    @property
    def signing_counts(self) -> dict[str, int]:
        """good/bad signature counts and unsigned packets rejected on this link (signing on only)."""
        s = self.conn.mav.signing
        bad = int(s.badsig_count)
        return {"good": int(s.goodsig_count), "bad_signature": bad, "unsigned": max(0, self.unsigned_rejected - bad)}

    # ---- sending ------------------------------------------------------------------

    def send(self, msg: Any, to: VehicleLink | None = None) -> None:
        """Pack (sign when signing is on) and send ``msg``; counted on the link and, for ``to``
        (None: every vehicle on the link, a broadcast), in that vehicle's traffic and tlog."""
        if self.closed:
            return
        self.conn.mav.send(msg)
        self.count_sent(msg.get_msgbuf(), to, self.clock())

    def write(self, buf: bytes) -> None:
        """Write packet ``buf``, framed on this link's encoder (``conn.mav``: :func:`gcs_tau.mavlink.packets.frame_payloads`),
        as :meth:`send` writes a message's; not counted yet (:meth:`count_sent`, once the urgent writes are done)."""
        if not self.closed:
            self.conn.write(buf)

    def count_sent(self, buf: bytes | bytearray, to: VehicleLink | None, now: float) -> None:
        """Count packet ``buf`` sent at monotonic ``now`` on the link and for ``to`` (None: every vehicle on it)."""
        self.traffic.up.add(len(buf), now)
        for link in ([to] if to is not None else self.links):
            link.sent(buf, now)

    def send_heartbeat(self) -> None:
        """The GCS HEARTBEAT (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID), once for the whole link."""
        self._last_heartbeat = self.clock()
        self.send(self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 mavlink.MAV_STATE_ACTIVE))

    def service(self, now: float) -> None:
        """Send the GCS heartbeat and the TIMESYNC request when due (idempotent within their periods)."""
        if self.closed:
            return
        if now - self._last_heartbeat >= self.heartbeat_period:
            self.send_heartbeat()
        if now - self._last_timesync >= self.timesync_period:
            self._last_timesync = now
            self.send(self.conn.mav.timesync_encode(0, int(now * 1e9)))

    def timesync_in_flight(self) -> None:
        """From now on TIMESYNC at its in-flight period (:data:`TIMESYNC_FLIGHT_PERIOD`; the next request that long after the last)."""
        self._in_flight = True

    @property
    def timesync_period(self) -> float:
        """Wall s between two TIMESYNC requests on this link (:func:`timesync_period` of its vehicles)."""
        return timesync_period(len(self.links), self._in_flight)

    # ---- receiving ----------------------------------------------------------------

    def poll(self, stop_at: float | None = None) -> int:
        """Read every message waiting (at most :data:`MAX_READS`; none more once the monotonic time passes ``stop_at``,
        a setpoint tick due: the rest waits for the next call, :attr:`cut` then True), hand each to its vehicle; how
        many were read."""
        self.cut = False
        if self.closed:
            return 0
        n = 0
        for _ in range(MAX_READS):
            if stop_at is not None and n and self.clock() >= stop_at:
                self.cut = True
                break
            try:
                msg = self.conn.recv_msg()
            except (OSError, ConnectionError):
                break
            if msg is None:
                break
            n += 1
            self._route(msg)
        return n

    def _route(self, msg: Any) -> None:
        now = self.clock()
        self.traffic.down.add(packet_bytes(msg), now)
        if msg.get_type() == "BAD_DATA":
            return
        src = msg.get_srcSystem()
        if msg.get_type() == "HEARTBEAT" and msg.type not in NOT_VEHICLES and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            self.seen_sysids.add(src)
        live = [link for link in self.links if not link.closed]
        if len(self.links) == 1:
            if live:
                live[0].received(msg, now)
            return
        for link in live:
            if link.state.sysid == src:
                link.received(msg, now)
                return

    def close_if_unused(self) -> None:
        """Close the connection once every vehicle on it is closed (idempotent)."""
        if self.closed or any(not link.closed for link in self.links):
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self.conn.close()


def timesync_period(vehicles: int, in_flight: bool = False) -> float:
    """Wall s between two TIMESYNC requests on a link carrying ``vehicles``, before the mission is under way or
    ``in_flight`` (:attr:`LinkPort.timesync_period`): at most :data:`TIMESYNC_ANSWERS` answers a second."""
    return (TIMESYNC_FLIGHT_PERIOD if in_flight else TIMESYNC_PERIOD) * max(1.0, vehicles / TIMESYNC_ANSWERS)


def port_for(ports: dict[str, LinkPort], url: str, **kw: Any) -> LinkPort:
    """The link of connection string ``url`` in ``ports`` (vehicles with equal strings share it),
    opened with ``kw`` (:class:`LinkPort`) and added when there is none yet; ``PortError`` if it cannot be."""
    port = ports.get(url)
    if port is None:
        port = ports[url] = LinkPort(url, **kw)
    return port
