"""One class per autopilot (:class:`ArduPilot`, :class:`PX4`): what the ground station does
differently for each; :func:`autopilot_type` is the one place a name becomes its class."""

from __future__ import annotations

from gcs_tau.mavlink.autopilots.ardupilot import ArduPilot
from gcs_tau.mavlink.autopilots.base import Autopilot, AutopilotType
from gcs_tau.mavlink.autopilots.px4 import PX4

AUTOPILOTS: dict[Autopilot, AutopilotType] = {ap.name: ap for ap in (ArduPilot(), PX4())}
REFUSAL_PREFIXES: tuple[str, ...] = tuple(p for ap in AUTOPILOTS.values() for p in ap.refusal_prefixes)
"""STATUSTEXT starts saying why a vehicle cannot arm, of any autopilot (a vehicle's autopilot may not be known yet)."""


def autopilot_type(name: str) -> AutopilotType:
    """The class of autopilot ``name`` (``ardupilot``/``px4``, any case); ``ValueError`` otherwise."""
    try:
        return AUTOPILOTS[name.lower()]  # type: ignore[index]
    except KeyError:
        raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {name!r}") from None


def autopilot_of(heartbeat_autopilot: int) -> Autopilot | None:
    """``ardupilot``/``px4`` from a HEARTBEAT's ``autopilot`` field, None for anything else."""
    for ap in AUTOPILOTS.values():
        if ap.mav_autopilot == heartbeat_autopilot:
            return ap.name
    return None


__all__ = ["AUTOPILOTS", "PX4", "REFUSAL_PREFIXES", "ArduPilot", "Autopilot", "AutopilotType", "autopilot_of", "autopilot_type"]
