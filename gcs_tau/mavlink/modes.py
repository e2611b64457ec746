"""Flight-mode numbers of ArduPilot Copter and PX4, shared by the GCS side and the simulator.

ArduPilot Copter: ``custom_mode`` is the Copter mode number (GUIDED = 4, ...), the
table pymavlink ships as ``mavutil.mode_mapping_acm``.
PX4: ``custom_mode = (main_mode << 16) | (sub_mode << 24)`` (``px4_custom_mode.h``),
the table pymavlink ships as ``mavutil.px4_map``; names as pymavlink/QGroundControl use
them (``OFFBOARD``, ``LOITER`` = AUTO.LOITER, ``LAND`` = AUTO.LAND, ``TAKEOFF`` = AUTO.TAKEOFF,
``RTL`` = AUTO.RTL, ``POSCTL``, ...).
"""

from __future__ import annotations

from typing import Literal

from gcs_tau.mavlink.dialect import mavlink, mavutil

Autopilot = Literal["ardupilot", "px4"]

ARDUPILOT_MODES: dict[str, int] = {name: num for num, name in mavutil.mode_mapping_acm.items()}
"""ArduPilot Copter mode name -> custom_mode."""

PX4_MODES: dict[str, int] = {
    name: (main << 16) | (sub << 24) for name, (_flags, main, sub) in mavutil.px4_map.items()
}
"""PX4 mode name -> custom_mode (main mode in bits 16-23, sub mode in bits 24-31)."""
PX4_TERMINATION = 10 << 16
"""PX4's custom_mode in flight termination (``PX4_CUSTOM_MAIN_MODE_TERMINATION`` = 10, not in
pymavlink's table): the motors are off (PX4 1.15 SIH, terminated 3 m up, left it by itself 5 s
after it fell and disarmed). Named ``TERMINATION``; not a mode a ground station can set."""

MAV_AUTOPILOT: dict[Autopilot, int] = {
    "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    "px4": mavlink.MAV_AUTOPILOT_PX4,
}

OFFBOARD_MODE: dict[str, str] = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}
"""The mode in which each autopilot follows external position/velocity setpoints."""

PX4_ARMABLE_MODES: tuple[str, ...] = ("LOITER", "POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "ACRO", "MISSION")
"""PX4 modes a landed vehicle can be armed in without anything else (no OFFBOARD stream, not
LAND/RTL/TAKEOFF): PX4 1.15 falls back to OFFBOARD after a landing commanded from it, and
refuses to arm there until setpoints stream."""
HOLD_MODE: dict[str, str] = {"ardupilot": "BRAKE", "px4": "LOITER"}
LAND_MODE: dict[str, str] = {"ardupilot": "LAND", "px4": "LAND"}
RTL_MODE: dict[str, str] = {"ardupilot": "RTL", "px4": "RTL"}


def autopilot_of(heartbeat_autopilot: int) -> Autopilot | None:
    """``ardupilot``/``px4`` from a HEARTBEAT's ``autopilot`` field, None for anything else."""
    for name, value in MAV_AUTOPILOT.items():
        if value == heartbeat_autopilot:
            return name
    return None


def mode_number(autopilot: Autopilot, name: str) -> int:
    """custom_mode for a mode name; ``KeyError`` naming the known modes if unknown."""
    table = ARDUPILOT_MODES if autopilot == "ardupilot" else PX4_MODES
    try:
        return table[name.upper()]
    except KeyError:
        raise KeyError(f"{autopilot} has no mode {name!r}; known: {', '.join(sorted(table))}") from None


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """Mode name for a HEARTBEAT custom_mode (``UNKNOWN(n)`` if not in the table)."""
    if autopilot == "ardupilot":
        return mavutil.mode_mapping_acm.get(custom_mode, f"UNKNOWN({custom_mode})")
    if custom_mode & 0x00FF0000 == PX4_TERMINATION:
        return "TERMINATION"
    name = mavutil.interpret_px4_mode(0, custom_mode)
    return name if name != "UNKNOWN" else f"UNKNOWN({custom_mode})"
