"""ArduPilot Copter as the ground station flies it: GUIDED before arming, NAV_TAKEOFF relative to home."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from gcs_tau.mavlink.autopilots.base import Autopilot, AutopilotType
from gcs_tau.mavlink.dialect import mavlink, mavutil


class ArduPilot(AutopilotType):
    """ArduPilot Copter: custom_mode is the Copter mode number (pymavlink's ``mode_mapping_acm``)."""

    name: ClassVar[Autopilot] = "ardupilot"
    label: ClassVar[str] = "ArduPilot"
    mav_autopilot: ClassVar[int] = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes: ClassVar[dict[str, int]] = {name: num for num, name in mavutil.mode_mapping_acm.items()}
    offboard_mode: ClassVar[str] = "GUIDED"
    arming_mode: ClassVar[str | None] = "GUIDED"
    """It takes off with NAV_TAKEOFF in GUIDED only."""
    hold_mode: ClassVar[str] = "BRAKE"
    refusal_prefixes: ClassVar[tuple[str, ...]] = ("PreArm", "Arm:")
    auto_disarm_param: ClassVar[str] = "DISARM_DELAY"
    setpoint_timeout_param: ClassVar[str] = "GUID_TIMEOUT"
    """3 s by default: until then GUIDED moves the last target on with its velocity and acceleration."""
    unrequested_hz: ClassVar[dict[str, float]] = {}
    """Nothing: ArduCopter 4.6 SITL sends only its HEARTBEAT on the link until a stream is asked for (and
    answers TIMESYNC, counted apart), so only what the flight requests (docs/benchmarks.md, "Bytes per link")."""
    extrapolates_setpoints: ClassVar[bool] = True
    """ArduCopter 4.6 GUIDED ``posvelaccel_control_run``: ``input_pos_vel_accel_NE_cm`` advances the last
    target by its velocity and acceleration every loop (``update_pos_vel_accel``) until the next one."""
    min_setpoint_hz: ClassVar[float] = 4.0
    """Measured on ArduCopter 4.6 SITL, three vehicles through their via points at speed (pass legs): at 2 Hz
    aborted at 0.54 m (the extrapolation model predicted 0.05 m between setpoints), at 4 Hz RMS 0.18-0.22 m,
    max 0.28-0.32 m, at 20 Hz 0.17-0.20 / 0.23-0.26 m (docs/benchmarks.md); and two setpoints lost in a row
    leave it extrapolating 0.75 s, within the 1 s GUID_TIMEOUT a flight sets (:mod:`gcs_tau.flight.phases.timeout`)."""

    def mode_name(self, custom_mode: int) -> str:
        return str(mavutil.mode_mapping_acm.get(custom_mode, f"UNKNOWN({custom_mode})"))

    def set_mode_params(self, custom_mode: int) -> tuple[float, ...]:
        return (custom_mode,)

    def takeoff_params(self, altitude_amsl: float, home_alt: float | None) -> tuple[float, ...]:
        """param7 relative to home (ArduPilot resets home when arming)."""
        if home_alt is None:
            raise ValueError("home position unknown; cannot compute takeoff altitude")
        return (0, 0, 0, math.nan, 0, 0, altitude_amsl - home_alt)

    def setpoint_fields(self, frame: Literal["local", "global"], position: bool, velocity: bool,
                        acceleration: bool) -> tuple[bool, bool, bool]:
        """GUIDED (``GCS_Mavlink.cpp``, "Copter Commands in Guided Mode"): LOCAL_NED follows position,
        velocity, acceleration, pos+vel, vel+acc, pos+vel+acc, and *stops* on position+acceleration
        (refused here); GLOBAL_INT uses pos, vel or pos+vel and drops acceleration (ignored)."""
        if frame == "global":
            acceleration = False
            if not (position or velocity):
                raise ValueError("ArduPilot's SET_POSITION_TARGET_GLOBAL_INT needs position and/or velocity")
        super().setpoint_fields(frame, position, velocity, acceleration)
        if position and acceleration and not velocity:
            raise ValueError("ArduPilot Copter stops on position+acceleration without velocity; send velocity too")
        return position, velocity, acceleration
