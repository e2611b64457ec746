"""The one place gcs-tau imports pymavlink.

pymavlink selects MAVLink 1 or 2 from the ``MAVLINK20`` environment variable when it
is first imported; gcs-tau speaks MAVLink 2 everywhere (signing needs it), so this
module sets the variable before importing. Import ``mavutil`` and ``mavlink`` (the
ardupilotmega dialect, a superset of common.xml) from here, never from pymavlink
directly.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

mavutil.set_dialect("ardupilotmega")

__all__ = ["enum_name", "mavlink", "mavutil", "message_id"]


def message_id(name: str) -> int:
    """MAVLink message id of ``name`` (e.g. ``GLOBAL_POSITION_INT`` -> 33)."""
    return int(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"))


def enum_name(enum: str, value: int) -> str:
    """Name of ``value`` in the MAVLink enum ``enum`` (e.g. ``MAV_CMD``, 22 -> ``MAV_CMD_NAV_TAKEOFF``); the number as text if unknown."""
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else str(value)
