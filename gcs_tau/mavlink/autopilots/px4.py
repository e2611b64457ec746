"""PX4 as the ground station flies it: OFFBOARD once setpoints stream, bytewise integer parameters."""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING, ClassVar

from gcs_tau.mavlink.autopilots.base import INT_PARAM_TYPES, Autopilot, AutopilotType
from gcs_tau.mavlink.dialect import mavlink, mavutil

if TYPE_CHECKING:
    from gcs_tau.mavlink.state import VehicleState

PX4_TERMINATION = 10 << 16
"""custom_mode in flight termination (``PX4_CUSTOM_MAIN_MODE_TERMINATION`` = 10, not in pymavlink's
table), named ``TERMINATION``; not a mode a ground station can set."""
PX4_ARMABLE_MODES: tuple[str, ...] = ("LOITER", "POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "ACRO", "MISSION")
"""Modes a landed PX4 arms in without more (PX4 1.15 falls back to OFFBOARD after a landing commanded
from it and refuses to arm there until setpoints stream)."""


class PX4(AutopilotType):
    """PX4: ``custom_mode = main << 16 | sub << 24`` (``px4_custom_mode.h``, pymavlink's ``px4_map``)."""

    name: ClassVar[Autopilot] = "px4"
    label: ClassVar[str] = "PX4"
    mav_autopilot: ClassVar[int] = mavlink.MAV_AUTOPILOT_PX4
    modes: ClassVar[dict[str, int]] = {name: (main << 16) | (sub << 24) for name, (_flags, main, sub) in mavutil.px4_map.items()}
    offboard_mode: ClassVar[str] = "OFFBOARD"
    stream_before_offboard: ClassVar[float | None] = 1.0
    """It refuses OFFBOARD without a setpoint stream."""
    hold_mode: ClassVar[str] = "LOITER"
    refusal_prefixes: ClassVar[tuple[str, ...]] = ("Arming denied", "Preflight Fail", "Preflight check")
    arming_fallback: ClassVar[str | None] = "LOITER"
    hold_profile: ClassVar[str | None] = "px4-sih"
    auto_disarm_param: ClassVar[str] = "COM_DISARM_PRFLT"
    setpoint_timeout_param: ClassVar[str] = "COM_OF_LOSS_T"
    """1 s by default: then it leaves OFFBOARD for its failsafe (``COM_OBL_RC_ACT``)."""
    min_setpoint_hz: ClassVar[float] = 4.0
    """PX4 1.15 OFFBOARD needs setpoints above 2 Hz (its commander's offboard timeout is 0.5 s): at 4 Hz one
    lost setpoint still leaves a gap of 0.5 s at most."""
    quiet_streams: ClassVar[dict[str, float]] = {
        **dict.fromkeys(("ODOMETRY", "HIGHRES_IMU", "POSITION_TARGET_LOCAL_NED", "POSITION_TARGET_GLOBAL_INT",
                         "SERVO_OUTPUT_RAW", "ATTITUDE_TARGET", "ATTITUDE_QUATERNION", "ALTITUDE", "DISTANCE_SENSOR",
                         "TIMESYNC", "ESTIMATOR_STATUS", "SCALED_PRESSURE", "VIBRATION", "PING",
                         "OPEN_DRONE_ID_LOCATION", "OPEN_DRONE_ID_SYSTEM", "UTM_GLOBAL_POSITION", "GPS2_RAW",
                         "NAV_CONTROLLER_OUTPUT", "ADSB_VEHICLE", "COLLISION"), 0.0),
        "VFR_HUD": 2.0,
    }
    """PX4 1.15's offboard link (``mavlink start -m onboard``, udp 14540+i) streams ~16.7 kB/s before any
    request (measured on SIH: ODOMETRY 30 Hz 7.5 kB/s, HIGHRES_IMU 50 Hz 3.8 kB/s, ...); these are off
    for the flight but VFR_HUD (the thrust of the flight plots) at 2 Hz. TIMESYNC here is PX4's own
    request stream; it still answers the ground station's."""
    restores_defaults: ClassVar[bool] = True
    unrequested_hz: ClassVar[dict[str, float]] = {"VFR_HUD": 2.0, "SYSTEM_TIME": 1.0, "HOME_POSITION": 0.5,
                                                  "MISSION_CURRENT": 1.0}
    """Left after the quieting (measured on SIH; also ~1 Hz of LINK_NODE_STATUS and CURRENT_MODE and ~0.5 Hz
    of message ids 380 and 411, ~90 B/s, outside the dialect gcs-tau uses)."""

    def mode_name(self, custom_mode: int) -> str:
        if custom_mode & 0x00FF0000 == PX4_TERMINATION:
            return "TERMINATION"
        name = mavutil.interpret_px4_mode(0, custom_mode)
        return name if name != "UNKNOWN" else f"UNKNOWN({custom_mode})"

    def set_mode_params(self, custom_mode: int) -> tuple[float, ...]:
        return ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def cannot_arm_in(self, state: VehicleState) -> bool:
        return (state.last_heartbeat is not None and not state.armed and state.mode not in PX4_ARMABLE_MODES
                and not self.in_termination(state))

    def takeoff_params(self, altitude_amsl: float, home_alt: float | None) -> tuple[float, ...]:
        """param7 AMSL, lat/lon NaN: take off where it stands."""
        return (-1, 0, 0, math.nan, math.nan, math.nan, altitude_amsl)

    def encode_param(self, value: float, param_type: int) -> float:
        """Integers are sent bytewise in the float (PX4's PARAM_SET)."""
        if param_type in INT_PARAM_TYPES:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)

    def decode_param(self, raw: float, param_type: int) -> float:
        if param_type in INT_PARAM_TYPES:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    def prearm_reported(self, state: VehicleState) -> bool:
        """PX4 1.15 sets the health bit when its arming checks pass but never the present bit."""
        return True

    def in_termination(self, state: VehicleState) -> bool:
        return super().in_termination(state) or state.mode == "TERMINATION"
