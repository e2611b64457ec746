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

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

mavutil.set_dialect("ardupilotmega")

__all__ = ["mavutil", "mavlink"]
