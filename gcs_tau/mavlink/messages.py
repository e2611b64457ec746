"""SET_POSITION_TARGET_* messages: type masks and builders, shared by the GCS and the simulator.

``type_mask(autopilot, frame, ...)`` gives the ``type_mask`` each autopilot accepts
(bits set = field ignored); ``mask_uses(mask)`` reads one back as the receiving
autopilot does; ``local_ned_message`` / ``global_int_message`` build one row of a
vehicle's setpoint table as a pymavlink message. Frames: ``docs/frames.md``.
"""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from gcs_tau.mavlink.autopilots import autopilot_type
from gcs_tau.mavlink.dialect import mavlink

POS_IGNORE = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL_IGNORE = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
ACC_IGNORE = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
YAW_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


# --------------------------------------------------------------------------- type masks


def type_mask(
    autopilot: str,
    frame: Literal["local", "global"] = "local",
    *,
    position: bool = True,
    velocity: bool = True,
    acceleration: bool = True,
    yaw: bool = True,
    yaw_rate: bool = False,
) -> int:
    """SET_POSITION_TARGET_* ``type_mask`` (bits set = ignored) the autopilot accepts.

    ArduPilot Copter (GUIDED; ``GCS_Mavlink.cpp``, "Copter Commands in Guided Mode"):
    LOCAL_NED accepts position, velocity, acceleration, pos+vel, vel+acc and
    pos+vel+acc; any other combination (e.g. position+acceleration) makes it *stop*
    (``mode_guided.init()``), so it is refused here with ``ValueError``. Its
    GLOBAL_INT handler uses pos, vel or pos+vel only and drops acceleration, so the
    acceleration bits are set (ignored) on the global path.
    PX4 (OFFBOARD) uses every non-empty combination of position/velocity/acceleration
    (acceleration as feed-forward). Yaw and yaw rate are independent bits.
    """
    ap = autopilot_type(str(autopilot))
    if frame not in ("local", "global"):
        raise ValueError(f"frame must be 'local' or 'global', got {frame!r}")
    position, velocity, acceleration = ap.setpoint_fields(frame, position, velocity, acceleration)
    mask = 0
    if not position:
        mask |= POS_IGNORE
    if not velocity:
        mask |= VEL_IGNORE
    if not acceleration:
        mask |= ACC_IGNORE
    if not yaw:
        mask |= YAW_IGNORE
    if not yaw_rate:
        mask |= YAW_RATE_IGNORE
    return mask


def mask_uses(mask: int) -> tuple[bool, bool, bool]:
    """(position, velocity, acceleration) a receiving autopilot uses under ``mask``.

    A group is used only when none of its three axis bits is set: ArduPilot Copter
    (``GCS_Mavlink.cpp``: ``pos_ignore = type_mask & POS_IGNORE``) drops the whole group
    when any of them is.
    """
    return (not mask & POS_IGNORE, not mask & VEL_IGNORE, not mask & ACC_IGNORE)


# --------------------------------------------------------------------------- messages


class SetpointRows(Protocol):
    """A vehicle's setpoint table in its own MAVLink frames (``flight.setpoints.VehicleSetpoints``).

    ``ned``, ``vel``, ``acc`` (n, 3): LOCAL_NED m, m/s, m/s^2 from the vehicle's EKF
    origin; ``yaw`` (n,) rad; ``lat``, ``lon`` (n,) deg; ``alt`` (n,) m AMSL.
    """

    @property
    def ned(self) -> NDArray[np.float64]: ...
    @property
    def vel(self) -> NDArray[np.float64]: ...
    @property
    def acc(self) -> NDArray[np.float64]: ...
    @property
    def yaw(self) -> NDArray[np.float64]: ...
    @property
    def lat(self) -> NDArray[np.float64]: ...
    @property
    def lon(self) -> NDArray[np.float64]: ...
    @property
    def alt(self) -> NDArray[np.float64]: ...


def local_ned_message(
    sp: SetpointRows,
    i: int,
    *,
    time_boot_ms: int,
    target_system: int,
    target_component: int = 1,
    mask: int,
    ahead: float = 0.0,
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) for row ``i`` of ``sp``, moved ``ahead`` s (vehicle
    time) along its own kinematics (position by velocity and acceleration, velocity by acceleration): a row
    sent that late says where the plan is when it is sent."""
    p, v, a = sp.ned[i], sp.vel[i], sp.acc[i]
    if ahead > 0.0:
        p, v = p + v * ahead + 0.5 * a * ahead * ahead, v + a * ahead
    return mavlink.MAVLink_set_position_target_local_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF,
        int(target_system),
        int(target_component),
        mavlink.MAV_FRAME_LOCAL_NED,
        int(mask),
        float(p[0]), float(p[1]), float(p[2]),
        float(v[0]), float(v[1]), float(v[2]),
        float(a[0]), float(a[1]), float(a[2]),
        float(sp.yaw[i]),
        0.0,
    )


def global_int_message(
    sp: SetpointRows,
    i: int,
    *,
    time_boot_ms: int,
    target_system: int,
    target_component: int = 1,
    mask: int,
) -> mavlink.MAVLink_set_position_target_global_int_message:
    """SET_POSITION_TARGET_GLOBAL_INT (MAV_FRAME_GLOBAL_INT, alt AMSL) for row ``i`` of ``sp``."""
    v, a = sp.vel[i], sp.acc[i]
    return mavlink.MAVLink_set_position_target_global_int_message(
        int(time_boot_ms) & 0xFFFFFFFF,
        int(target_system),
        int(target_component),
        mavlink.MAV_FRAME_GLOBAL_INT,
        int(mask),
        round(float(sp.lat[i]) * 1e7),
        round(float(sp.lon[i]) * 1e7),
        float(sp.alt[i]),
        float(v[0]), float(v[1]), float(v[2]),
        float(a[0]), float(a[1]), float(a[2]),
        float(sp.yaw[i]),
        0.0,
    )
