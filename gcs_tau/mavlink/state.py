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


SENSOR_NAMES: dict[int, str] = {
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO: "gyro",
    mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL: "accelerometer",
    mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG: "compass",
    mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE: "barometer",
    mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE: "airspeed",
    mavlink.MAV_SYS_STATUS_SENSOR_GPS: "GPS",
    mavlink.MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW: "optical flow",
    mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION: "vision position",
    mavlink.MAV_SYS_STATUS_SENSOR_LASER_POSITION: "laser position",
    mavlink.MAV_SYS_STATUS_SENSOR_EXTERNAL_GROUND_TRUTH: "external ground truth",
    mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL: "rate control",
    mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION: "attitude control",
    mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION: "yaw control",
    mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL: "altitude control",
    mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL: "position control",
    mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS: "motor outputs",
    mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER: "RC receiver",
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO2: "gyro 2",
    mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL2: "accelerometer 2",
    mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG2: "compass 2",
    mavlink.MAV_SYS_STATUS_GEOFENCE: "geofence",
    mavlink.MAV_SYS_STATUS_AHRS: "AHRS",
    mavlink.MAV_SYS_STATUS_TERRAIN: "terrain",
    mavlink.MAV_SYS_STATUS_REVERSE_MOTOR: "reverse motor",
    mavlink.MAV_SYS_STATUS_LOGGING: "logging",
    mavlink.MAV_SYS_STATUS_SENSOR_BATTERY: "battery",
    mavlink.MAV_SYS_STATUS_SENSOR_PROXIMITY: "proximity",
    mavlink.MAV_SYS_STATUS_SENSOR_SATCOM: "satellite link",
    mavlink.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE: "obstacle avoidance",
    mavlink.MAV_SYS_STATUS_SENSOR_PROPULSION: "propulsion",
}
"""Short names of SYS_STATUS ``onboard_control_sensors_*`` bits (all but ``PREARM_CHECK``, which is
not a sensor), in bit order."""


def unhealthy_sensors(present: int, enabled: int, health: int) -> list[str]:
    """Names (:data:`SENSOR_NAMES`) of the sensors a SYS_STATUS reports present and enabled but
    unhealthy, in bit order. Healthy ArduCopter 4.6 SITL and PX4 1.15 SIH vehicles report none
    (measured over the tlogs of the real-stack benchmark)."""
    bad = present & enabled & ~health
    return [name for bit, name in SENSOR_NAMES.items() if bad & bit]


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
    def unhealthy_sensors(self) -> list[str]:
        """What the last SYS_STATUS reports present and enabled but unhealthy (:func:`unhealthy_sensors`)."""
        return unhealthy_sensors(self.sensors_present, self.sensors_enabled, self.sensors_health)

    @property
    def mode(self) -> str:
        """Flight-mode name from the last HEARTBEAT (``?`` before one arrived)."""
        if self.autopilot is None or self.last_heartbeat is None:
            return "?"
        return mode_name(self.autopilot, self.custom_mode)
