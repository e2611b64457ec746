"""What a flight needs of each link, in bytes per second, predicted before anything is armed.

Per vehicle, up (GCS to vehicle): its setpoints (SET_POSITION_TARGET_LOCAL_NED at the setpoint
rate). Per link, up: the GCS HEARTBEAT (1 Hz) and the TIMESYNC request (every
:func:`~gcs_tau.mavlink.port.timesync_period` wall s once the mission is under way), once for every vehicle on it. Per vehicle,
down: the telemetry gcs-tau requests in flight (``streams``: :meth:`gcs_tau.flight.streamrates.TelemetryPlan.flight`), the
vehicle's HEARTBEAT, the messages its autopilot still streams without being asked once its
other default streams are turned down (``AutopilotType.unrequested_hz``, the larger of them
when the autopilot is not known before connecting) and its TIMESYNC answers. Commands are a burst before the mission
(:func:`command_burst`), not a rate. Each packet counts its encoded size: MAVLink 2 framing
(:data:`FRAME_BYTES`) + the full payload (MAVLink 2 may truncate trailing zero bytes: the
prediction is an upper bound) + :data:`SIGNATURE_BYTES` when signing is on.

A link's capacity is both directions together (a telemetry radio is half duplex); a flight is
refused when a link needs more than :data:`HEADROOM` of it. Rates in Hz of vehicle time are
multiplied by the speedup (a simulated fleet faster than real time); bytes per second are wall.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

from gcs_tau.flight.streamrates import CHECK_RATES_HZ, IN_FLIGHT_LOW_HZ
from gcs_tau.mavlink.autopilots import AUTOPILOTS, AutopilotType
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.port import timesync_period
from gcs_tau.mavlink.traffic import BITS_PER_BYTE

FRAME_BYTES = 12
"""MAVLink 2 header (10) and checksum (2)."""
SIGNATURE_BYTES = 13
"""MAVLink 2 signature: link id, 6-byte timestamp, 6-byte signature."""
HEADROOM = 0.8
"""Fraction of a link's capacity a flight may plan to use (the rest: retries, bursts, other traffic)."""
GCS_HEARTBEAT_HZ = 1.0
VEHICLE_HEARTBEAT_HZ = 1.0
SETUP_COMMANDS = len(CHECK_RATES_HZ) + len(IN_FLIGHT_LOW_HZ) + 1 + 2 + 4
"""COMMAND_LONGs a vehicle gets before its mission: the stream requests of the checks, those changed at
arming (at most the low ones and the position), HOME_POSITION and GPS_GLOBAL_ORIGIN, mode, arm, takeoff,
and one more mode change (and its autopilot's ``quiet_streams``, :func:`command_burst`)."""
ONBOARD_HOLD_HZ = 0.2
"""Hz (vehicle time): how often a vehicle that plays its plan on board is sent its start while it holds
there before the epoch (ArduPilot GUIDED holds a position target until the next one)."""
_SERIAL_BAUD = re.compile(r",(\d+)$")


def payload_bytes(name: str) -> int:
    """Bytes of the full payload of MAVLink message ``name`` (extensions included)."""
    return int(getattr(mavlink, f"MAVLink_{name.lower()}_message").unpacker.size)


def packet_bytes(name: str, signed: bool) -> int:
    """Bytes of one MAVLink 2 packet of ``name`` on the wire."""
    return FRAME_BYTES + payload_bytes(name) + (SIGNATURE_BYTES if signed else 0)


def link_capacity(url: str, baud: int, given: float | None) -> float | None:
    """B/s a link carries: ``given``, else a serial port's baud / :data:`BITS_PER_BYTE` (the
    ``,BAUD`` of the connection string, else ``baud``), else None (a network link: unlimited)."""
    if given is not None:
        return float(given)
    if url.startswith(("udp", "tcp")):
        return None
    m = _SERIAL_BAUD.search(url)
    return (int(m.group(1)) if m else baud) / BITS_PER_BYTE


@dataclass(frozen=True)
class LinkNeed:
    """One link's predicted need (B/s, wall) and capacity; ``setpoint_Bps_per_hz`` how much each Hz
    of setpoint rate adds to it (for :meth:`fitting_rate`)."""

    link: str
    vehicles: tuple[str, ...]
    up: float
    down: float
    capacity: float | None
    setpoint_Bps_per_hz: float
    rate_hz: float
    min_rate_hz: float = 1.0
    """Hz: the lowest setpoint rate every autopilot on the link follows (``AutopilotType.min_setpoint_hz``)."""

    @property
    def total(self) -> float:
        return self.up + self.down

    @property
    def available(self) -> float | None:
        """B/s the flight may use: :data:`HEADROOM` of the capacity (None: unlimited)."""
        return None if self.capacity is None else HEADROOM * self.capacity

    @property
    def fits(self) -> bool:
        return self.available is None or self.total <= self.available

    def fitting_rate(self) -> float:
        """The highest setpoint rate (Hz, vehicle time) at which the link fits; 0 when even no setpoints would not;
        ``inf`` when any rate would (an unlimited link, or no vehicle on it streamed: every one plays on board)."""
        if self.available is None:
            return math.inf
        rest = self.total - self.setpoint_Bps_per_hz * self.rate_hz
        if self.setpoint_Bps_per_hz == 0.0:
            return math.inf if rest <= self.available else 0.0
        return max(0.0, (self.available - rest) / self.setpoint_Bps_per_hz)

    def record(self) -> dict[str, object]:
        """JSON-ready figures (B/s; ``fitting_rate_hz`` None when any setpoint rate fits)."""
        return {"vehicles": list(self.vehicles), "up_Bps": round(self.up, 1), "down_Bps": round(self.down, 1),
                "total_Bps": round(self.total, 1), "capacity_Bps": self.capacity,
                "available_Bps": None if self.available is None else round(self.available, 1),
                "fitting_rate_hz": None if math.isinf(fit := self.fitting_rate()) else round(fit, 2)}


def unrequested_Bps(ap: AutopilotType, signed: bool) -> float:
    """B/s (vehicle time) ``ap`` sends unasked once its quiet streams are turned down."""
    return sum(hz * packet_bytes(name, signed) for name, hz in ap.unrequested_hz.items() if name not in CHECK_RATES_HZ)


def unrequested_of(ap: AutopilotType | None, signed: bool) -> dict[str, float]:
    """What ``ap`` streams unasked (Hz); for an unknown autopilot (None) the autopilot that sends most."""
    if ap is None:
        ap = max(AUTOPILOTS.values(), key=lambda a: unrequested_Bps(a, signed))
    return ap.unrequested_hz


def vehicle_rates(rate_hz: float, signed: bool, speedup: float = 1.0, autopilot: AutopilotType | None = None, *,
                  streams: Mapping[str, float], quiet: Collection[str] = (), on_link: int = 1) -> tuple[float, float]:
    """(up, down) B/s one vehicle adds to its link during the mission (the per-link packets apart);
    ``streams`` the telemetry requested in flight (Hz, vehicle time), ``quiet`` what is turned off of what
    the autopilot sends unasked, ``on_link`` the vehicles on its link (the TIMESYNC period)."""
    up = rate_hz * speedup * packet_bytes("SET_POSITION_TARGET_LOCAL_NED", signed)
    unasked = {name: hz for name, hz in unrequested_of(autopilot, signed).items() if name not in quiet}
    down_hz = {**unasked, **streams, "HEARTBEAT": VEHICLE_HEARTBEAT_HZ}
    down = sum(hz * speedup * packet_bytes(name, signed) for name, hz in down_hz.items())
    down += packet_bytes("TIMESYNC", signed) / timesync_period(on_link, in_flight=True)  # its answer to every request on the link
    return up, down


def link_rates(signed: bool, speedup: float = 1.0, vehicles: int = 1) -> float:
    """Up B/s a link of ``vehicles`` needs whatever they fly: the GCS HEARTBEAT and TIMESYNC request."""
    return (GCS_HEARTBEAT_HZ * speedup * packet_bytes("HEARTBEAT", signed)
            + packet_bytes("TIMESYNC", signed) / timesync_period(vehicles, in_flight=True))


def command_burst(signed: bool, autopilot: AutopilotType | None = None) -> int:
    """Bytes both ways of one vehicle's commands before its mission (each COMMAND_LONG and its COMMAND_ACK once)."""
    quiet = len(autopilot.quiet_streams) if autopilot is not None else max(len(a.quiet_streams) for a in AUTOPILOTS.values())
    return (SETUP_COMMANDS + quiet) * (packet_bytes("COMMAND_LONG", signed) + packet_bytes("COMMAND_ACK", signed))


def predict(links: Mapping[str, Sequence[str]], capacities: Mapping[str, float | None], *, rate_hz: float, signed: bool,
            speedup: float = 1.0, autopilots: Mapping[str, AutopilotType | None] | None = None,
            streams: Mapping[str, float], on_board: Collection[str] = (), quiet: Collection[str] = ()) -> list[LinkNeed]:
    """Every link's need: ``links`` ``{connection: vehicle ids}``, ``capacities`` ``{connection: B/s or None}``,
    ``autopilots`` ``{vehicle id: its autopilot}`` (missing or None: not known yet), ``streams`` the telemetry
    requested in flight (Hz, vehicle time), ``quiet`` the unasked streams turned off; ``on_board`` the vehicles
    that play their plan on board: no setpoints during the mission, their hold before it at
    :data:`ONBOARD_HOLD_HZ` (counted: the larger)."""
    per_hz = speedup * packet_bytes("SET_POSITION_TARGET_LOCAL_NED", signed)
    out = []
    for url, ids in links.items():
        rates = [vehicle_rates(ONBOARD_HOLD_HZ if vid in on_board else rate_hz, signed, speedup, (autopilots or {}).get(vid),
                               streams=streams, quiet=quiet, on_link=len(ids))
                 for vid in ids]
        aps = [(autopilots or {}).get(vid) for vid in ids]
        floor = max((ap.min_setpoint_hz for ap in (AUTOPILOTS.values() if None in aps else aps) if ap is not None), default=1.0)
        streamed = sum(1 for vid in ids if vid not in on_board)
        out.append(LinkNeed(url, tuple(ids), link_rates(signed, speedup, len(ids)) + sum(r[0] for r in rates), sum(r[1] for r in rates),
                            capacities.get(url), streamed * per_hz, rate_hz, floor))
    return out


def refusal(needs: Sequence[LinkNeed]) -> str | None:
    """Why the flight does not fit its links (one clause per link over its budget), or None."""
    over = [n for n in needs if not n.fits]
    if not over:
        return None
    parts = []
    for n in over:
        assert n.capacity is not None and n.available is not None
        fit = n.fitting_rate()
        if fit >= n.min_rate_hz:
            hint = f"to fly: setpoints at {math.floor(fit * 10) / 10:g} Hz would fit (--rate)"
        elif fit > 0.0:
            hint = (f"setpoints would fit at {math.floor(fit * 10) / 10:g} Hz, below the {n.min_rate_hz:g} Hz its autopilots need: "
                    "to fly, fewer vehicles on this link")
        else:
            hint = "even no setpoints would not fit: to fly, fewer vehicles on this link"
        hint += " (or its measured --link-capacity, if the link is faster)"
        parts.append(f"{n.link} ({', '.join(n.vehicles)}) needs {n.total:.0f} B/s ({n.up:.0f} up, {n.down:.0f} down) at "
                     f"{n.rate_hz:g} Hz setpoints, {HEADROOM:.0%} of its {n.capacity:.0f} B/s is {n.available:.0f} B/s; {hint}")
    return "link budget: " + "; ".join(parts)
