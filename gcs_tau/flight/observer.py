"""What a flight tells an observer besides its log (the live view, ``gcs-tau fly --view``): the interface only.

The flight calls an observer from its own thread: :meth:`FlightObserver.status` after every
run of the monitor (the observer decides how often it does anything, and must return at once
otherwise), :meth:`FlightObserver.event` for every logged event. An observer never blocks and
never changes the flight.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from gcs_tau.flight.loop import FlightLoop
    from gcs_tau.flight.monitor import Assessment


class FlightObserver(Protocol):
    """Told the flight's status and events, on the flight's thread (see the module docstring)."""

    def status(self, loop: FlightLoop, a: Assessment) -> None:
        """After each run of the monitor: the loop (its session, vehicles) and what the monitor saw."""
        ...

    def event(self, name: str, vehicle: str | None, mission_time: float | None, detail: Mapping[str, Any]) -> None:
        """An event as logged (``mission_time`` s, None before the synchronised start)."""
        ...
