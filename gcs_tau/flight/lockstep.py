"""The ground station's side of a lock-stepped simulated fleet (``fly --sim``; the protocol: :mod:`gcs_tau.mavlink.lockstep`).

:class:`FleetLockstep` marks each setpoint of the mission with the vehicle time it is valid at and,
when the GCS wakes up past the last horizon it sent, tells how long the fleet stood still waiting for
it, moving every vehicle's clock map on by as much (:meth:`gcs_tau.flight.clock.VehicleClockMap.shift`).
The streamer moves its mission clock on by the same amount (the stall's ticks are not skipped), the flight loop its
reference of the vehicles' clock (so it does not follow the wait twice) and the session its measure of
a silent fleet (a fleet waiting for the GCS is not a lost link). Mission time as a function of vehicle
time is unchanged by a wait: only its place on the wall clock moves.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from gcs_tau.flight.clock import VehicleClockMap
from gcs_tau.mavlink.lockstep import LOCKSTEP_WAIT, horizon


class FleetLockstep:
    """Horizons and waits of one flight against a lock-stepped fleet.

    ``clockmap(vid)`` the clock map of vehicle ``vid`` (None before it reported its clock), ``vehicles()``
    the ids whose maps move on with a wait, ``speedup`` the fleet's (vehicle s per wall s); ``before_wait()`` is
    called before the clocks move on (the rows stamped with wall times get their mission times first)."""

    def __init__(self, clockmap: Callable[[str], VehicleClockMap | None], vehicles: Callable[[], list[str]],
                 speedup: float, before_wait: Callable[[], object] = lambda: None) -> None:
        self.clockmap = clockmap
        self.vehicles = vehicles
        self.speedup = float(speedup)
        self.before_wait = before_wait
        self.horizon_wall: float | None = None
        """Monotonic s at which the fleet's clock reaches the horizon last sent (None: none sent since the last wait)."""
        self.held = 0.0
        """Wall s the fleet stood still waiting for the GCS, in all."""
        self.waits = 0
        self.released = -math.inf
        """Monotonic s of the end of the latest wait."""

    def horizon(self, valid_at: float, period: float) -> float:
        """Monotonic s at which the fleet's clock reaches the horizon of setpoints valid at ``valid_at`` (monotonic
        s): one tick ``period`` (wall s) and :data:`HORIZON_MARGIN` periods more, as the fleet reckons it (:func:`gcs_tau.mavlink.lockstep.horizon`)."""
        return horizon(valid_at, period)

    def mark_ms(self, vid: str, wall: float, latency: float) -> int:
        """``time_boot_ms`` of monotonic time ``wall`` in vehicle ``vid``'s clock (0: its clock not known yet, no mark).
        The clock map dates a message on its arrival, one link ``latency`` (wall s) after it was sent, as
        :meth:`gcs_tau.flight.telemetry.LiveTelemetry.on_message` takes it off: here it is put back."""
        cm = self.clockmap(vid)
        if cm is None or cm.offset is None:
            return 0
        return max(0, round((wall + latency - cm.offset) * self.speedup * 1000.0))

    def sent(self, horizon_wall: float | None) -> None:
        """A tick went out with horizon ``horizon_wall`` (None: unmarked, the fleet does not wait for it)."""
        self.horizon_wall = horizon_wall

    def wait_before(self, now: float) -> float:
        """Wall s the fleet has stood still at the last horizon by monotonic time ``now`` (0 when not past it;
        at most :data:`LOCKSTEP_WAIT`, after which it ran free); moves every vehicle's clock map on by as much."""
        if self.horizon_wall is None or now <= self.horizon_wall:
            return 0.0
        waited = min(now - self.horizon_wall, LOCKSTEP_WAIT)
        self.before_wait()
        for vid in self.vehicles():
            cm = self.clockmap(vid)
            if cm is not None:
                cm.shift(waited)
        self.horizon_wall = None
        self.held += waited
        self.waits += 1
        self.released = now
        return waited
