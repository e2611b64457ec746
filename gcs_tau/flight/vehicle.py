"""One vehicle of a flight, typed by how far the flight got with it.

:class:`PlannedVehicle` (its plan and fleet entry) -> :class:`ConnectedVehicle` (its link
is up) -> :class:`ReadyVehicle` (past the pre-flight checks: autopilot, frame and
setpoint table known; arming and climb progress). :class:`AbortOutcome` is what the
abort action did to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.mavlink.autopilots import AUTOPILOTS, Autopilot, AutopilotType
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.link import VehicleLink

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PlannedVehicle:
    """A plan vehicle: its fleet ``entry`` and trajectory; ``start``/``goal`` (3,) mission frame, m."""

    id: str
    entry: FleetEntry
    traj: Trajectory
    start: Array
    goal: Array

    @classmethod
    def of(cls, vid: str, entry: FleetEntry, traj: Trajectory) -> PlannedVehicle:
        return cls(vid, entry, traj, np.asarray(traj.start, float), np.asarray(traj.goal, float))


@dataclass(frozen=True)
class ConnectedVehicle:
    """A vehicle whose HEARTBEAT arrived over ``link``; ``autopilot`` as the link knows it
    then (None when neither the HEARTBEAT nor ``--autopilot`` tells); ``opened`` the
    monotonic time (s) its link was opened."""

    plan: PlannedVehicle
    link: VehicleLink
    autopilot: Autopilot | None
    opened: float = 0.0

    @property
    def id(self) -> str:
        return self.plan.id


@dataclass
class ReadyVehicle:
    """A vehicle past the pre-flight checks.

    ``frame`` converts between the mission frame and its MAVLink frames, ``link`` is its
    link (the plan reaches it through the session's delivery), ``takeoff_alt`` the altitude of its
    plan start (m AMSL). The flags record the flight's progress with it: armed by us,
    took off, and following setpoints in its offboard mode (GUIDED / OFFBOARD).
    """

    plan: PlannedVehicle
    autopilot: Autopilot
    frame: sp.VehicleFrame
    link: VehicleLink
    takeoff_alt: float
    armed_by_us: bool = False
    took_off: bool = False
    offboard: bool = False

    @property
    def id(self) -> str:
        return self.plan.id

    @property
    def ap(self) -> AutopilotType:
        """Its autopilot's rules."""
        return AUTOPILOTS[self.autopilot]


@dataclass(frozen=True)
class AbortOutcome:
    """What the abort did to one vehicle: ``action`` (hold|land|rtl|disarm, or none when it
    was not armed), the ``command`` sent (None for none), whether the vehicle was seen
    doing it (``confirmed``) and its ``mode`` at the end."""

    action: str
    command: PendingCommand | None = None
    confirmed: bool = False
    mode: str = ""

    def record(self) -> dict[str, Any]:
        """The summary's ``abort_action`` of the vehicle."""
        c = self.command
        if c is None:
            return {"action": "none", "detail": "not armed"}
        return {"action": self.action, "command": c.describe(), "acknowledged": c.acknowledged,
                "accepted": c.accepted, "confirmed": self.confirmed, "mode": self.mode, "attempts": c.attempts}
