"""Flight-mode names and numbers of ArduPilot Copter and PX4 by autopilot name, shared by the GCS
side and the simulator (the tables and rules are the autopilot classes', :mod:`gcs_tau.mavlink.autopilots`).

Names as pymavlink/QGroundControl use them (``OFFBOARD``, ``LOITER`` = AUTO.LOITER, ``LAND`` =
AUTO.LAND, ``RTL`` = AUTO.RTL, ``GUIDED``, ``BRAKE``, ...).
"""

from __future__ import annotations

from gcs_tau.mavlink.autopilots import AUTOPILOTS, ArduPilot, Autopilot, autopilot_of
from gcs_tau.mavlink.autopilots.px4 import PX4, PX4_ARMABLE_MODES, PX4_TERMINATION

ARDUPILOT_MODES: dict[str, int] = ArduPilot.modes
"""ArduPilot Copter mode name -> custom_mode."""
PX4_MODES: dict[str, int] = PX4.modes
"""PX4 mode name -> custom_mode (main mode in bits 16-23, sub mode in bits 24-31)."""
MAV_AUTOPILOT: dict[Autopilot, int] = {n: ap.mav_autopilot for n, ap in AUTOPILOTS.items()}
OFFBOARD_MODE: dict[str, str] = {n: ap.offboard_mode for n, ap in AUTOPILOTS.items()}
"""The mode in which each autopilot follows external position/velocity setpoints."""
HOLD_MODE: dict[str, str] = {n: ap.hold_mode for n, ap in AUTOPILOTS.items()}
LAND_MODE: dict[str, str] = {n: ap.land_mode for n, ap in AUTOPILOTS.items()}
RTL_MODE: dict[str, str] = {n: ap.rtl_mode for n, ap in AUTOPILOTS.items()}


def mode_number(autopilot: Autopilot, name: str) -> int:
    """custom_mode for a mode name; ``KeyError`` naming the known modes if unknown."""
    return AUTOPILOTS[autopilot].mode_number(name)


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """Mode name for a HEARTBEAT custom_mode (``UNKNOWN(n)`` if not in the table)."""
    return AUTOPILOTS[autopilot].mode_name(custom_mode)


__all__ = ["ARDUPILOT_MODES", "HOLD_MODE", "LAND_MODE", "MAV_AUTOPILOT", "OFFBOARD_MODE", "PX4_ARMABLE_MODES", "PX4_MODES",
           "PX4_TERMINATION", "RTL_MODE", "Autopilot", "autopilot_of", "mode_name", "mode_number"]
