"""What the GCS knows about one vehicle: the plain data :class:`~gcs_tau.mavlink.link.VehicleLink` fills in.

Telemetry fields keep the units named in their docstrings; ``rx`` and
``last_heartbeat``/``last_rx`` are seconds of the link's monotonic clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import Autopilot, mode_name


@dataclass
class Position:
    """One position report from GLOBAL_POSITION_INT.

    lat/lon in degrees, alt AMSL in metres, relative_alt (above home) in metres,
    vn/ve/vd velocity north/east/down in m/s, ``time_boot_s`` the vehicle's clock,
    ``rx`` the monotonic receive time (s).
    """

    lat: float
    lon: float
    alt: float
    relative_alt: float
    vn: float
    ve: float
    vd: float
    time_boot_s: float
    rx: float
    hdg: float | None = None
    """heading, radians clockwise from north (None when the vehicle does not know)"""


@dataclass
class LocalPosition:
    """LOCAL_POSITION_NED: x/y/z north/east/down (m) from the vehicle's EKF origin, v m/s."""

    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    time_boot_s: float
    rx: float


@dataclass
class GeoPoint:
    """A WGS-84 point: lat/lon degrees, alt metres AMSL."""

    lat: float
    lon: float
    alt: float


@dataclass
class VehicleState:
    """What the GCS knows about one vehicle, updated by :meth:`VehicleLink.poll`."""

    sysid: int | None = None
    compid: int | None = None
    autopilot: Autopilot | None = None
    heartbeat_autopilot: int | None = None
    mav_type: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    last_heartbeat: float | None = None
    last_rx: float | None = None
    heartbeats: int = 0
    heartbeat_signed: bool | None = None
    position: Position | None = None
    local: LocalPosition | None = None
    gps_fix_type: int | None = None
    gps_satellites: int | None = None
    battery_remaining: int | None = None
    """percent, None until known; -1 as the vehicle reports 'unknown'"""
    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    landed_state: int | None = None
    home: GeoPoint | None = None
    origin: GeoPoint | None = None
    statustexts: list[str] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    """parameters read from the vehicle (:class:`gcs_tau.mavlink.params.ParamClient`), by name"""

    @property
    def armed(self) -> bool:
        """True when the last HEARTBEAT had MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        """Flight-mode name from the last HEARTBEAT (``?`` before one arrived)."""
        if self.autopilot is None or self.last_heartbeat is None:
            return "?"
        return mode_name(self.autopilot, self.custom_mode)
