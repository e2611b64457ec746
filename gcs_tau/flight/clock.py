"""The clocks of a flight: the mission clock and each vehicle's clock map.

Everything the vehicles do is expressed in *vehicle time* (seconds as the vehicle's own
clock counts them). For real vehicles that is the wall clock; against the simulated
fleet with ``speedup`` S the vehicles' time runs S times faster, so the mission clock
does too: ``mission_time = (monotonic() - epoch) * S``. Setpoint ticks are at mission
times ``k / rate`` exactly (no accumulated sleep drift); a tick that is missed is
skipped, never sent late in a burst (against a lock-stepped simulated fleet, which waited for it,
the mission clock moves on by the wait, and a stall's ticks are not skipped: :mod:`gcs_tau.flight.lockstep`). A COMMAND_ACK wait is at least twice the link's
measured round trip in wall seconds (it measures the link, not only the vehicle). With the
simulated fleet (one clock for every vehicle) timeouts are measured on that clock, as its
vehicles report it (:meth:`gcs_tau.flight.session.Session.vehicle_clock`).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class MissionClock:
    """Mission time from the monotonic clock: ``(wall - epoch) * speedup`` (s).

    The epoch is provisional until :meth:`fix` is called (the synchronised start)."""

    def __init__(self, speedup: float = 1.0, now: Callable[[], float] = time.monotonic) -> None:
        self.speedup = float(speedup)
        self.now = now
        self.epoch = now()
        self.fixed = False

    def mission_time(self, wall: float | None = None) -> float:
        """Mission time (s) at monotonic time ``wall`` (default now)."""
        return ((self.now() if wall is None else wall) - self.epoch) * self.speedup

    def wall_at(self, t: float) -> float:
        """Monotonic time at which mission time is ``t``."""
        return self.epoch + t / self.speedup

    def wall_span(self, seconds: float) -> float:
        """Wall seconds for ``seconds`` of vehicle time."""
        return seconds / self.speedup

    def delay(self, wall_seconds: float) -> None:
        """Move the epoch ``wall_seconds`` later (mission time goes back by ``wall_seconds * speedup``)."""
        self.epoch += wall_seconds

    def fix(self, epoch: float) -> None:
        """Set the final epoch (monotonic s)."""
        self.epoch = float(epoch)
        self.fixed = True


class VehicleClockMap:
    """Maps a vehicle's boot clock (``time_boot_ms``) to the GCS monotonic clock.

    ``offset`` is the smallest ``rx - boot_s / speedup`` (``rx`` monotonic s of arrival) over the
    last ``window`` vehicle s and at least the last ``min_messages`` messages, so a message's time is
    ``boot_s / speedup + offset`` without the receive jitter, and a vehicle clock falling behind is
    followed within one window. A reboot (boot time going back) resets the map; a message read late
    (``prompt`` False, :attr:`gcs_tau.mavlink.link.VehicleLink.read_delay`) does not move the offset.
    Why ``min_messages``: docs/simulator.md, "Flight-side constants".
    """

    def __init__(self, speedup: float = 1.0, window: float = 0.5, min_messages: int = 10) -> None:
        self.speedup = float(speedup)
        self.window = float(window) / self.speedup
        self.min_messages = int(min_messages)
        self.offset: float | None = None
        self._recent: deque[tuple[float, float, int]] = deque()
        self._count = 0
        self.last_boot: float | None = None
        """Vehicle s: the newest ``time_boot`` seen (None before the first message)."""
        self.last_rx: float | None = None
        """Monotonic s: when the message of :attr:`last_boot` arrived."""

    def shift(self, wall_seconds: float) -> None:
        """The vehicle's clock stood still for ``wall_seconds`` (a lock-stepped fleet waiting for the GCS,
        :mod:`gcs_tau.mavlink.lockstep`): its boot clock now maps that much later onto the monotonic clock."""
        if self.offset is not None:
            self.offset += wall_seconds
        self._recent = deque((rx, cand + wall_seconds, n) for rx, cand, n in self._recent)

    def update(self, boot_s: float, rx: float, prompt: bool = True) -> float:
        """Add one message; return its time on the GCS monotonic clock."""
        cand = rx - boot_s / self.speedup
        if self.last_boot is not None and boot_s < self.last_boot:
            self._recent.clear()
            self.offset = None
        self.last_boot = boot_s
        self.last_rx = rx
        if not prompt and self.offset is not None:
            return boot_s / self.speedup + self.offset
        self._count += 1
        while self._recent and self._recent[0][0] < rx - self.window and self._recent[0][2] <= self._count - self.min_messages:
            self._recent.popleft()
        while self._recent and self._recent[-1][1] >= cand:  # monotonic deque: the front is the window's minimum
            self._recent.pop()
        self._recent.append((rx, cand, self._count))
        self.offset = self._recent[0][1]
        return boot_s / self.speedup + self.offset
