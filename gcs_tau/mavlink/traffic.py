"""Byte and packet counters of a link, one direction each: totals, mean and peak rate.

The peak is the most bytes counted in one window of :data:`WINDOW` wall seconds (windows
aligned on the first packet), as bytes per second. Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WINDOW = 1.0
"""Wall s of one peak window."""
BITS_PER_BYTE = 10
"""A serial byte on the wire: start bit, 8 data bits, stop bit (a serial link or radio carries baud / 10 B/s)."""


@dataclass
class RateMeter:
    """Bytes and packets of one direction of a link (or of one vehicle on it)."""

    bytes: int = 0
    packets: int = 0
    first: float = math.nan
    last: float = math.nan
    peak: float = 0.0
    """B/s: the most bytes of one closed :data:`WINDOW`."""
    last_window: float = 0.0
    """B/s of the last closed :data:`WINDOW` (the live figure)."""
    _window_start: float = math.nan
    _window_bytes: int = 0

    def add(self, nbytes: int, now: float) -> None:
        """Count one packet of ``nbytes`` at monotonic ``now``."""
        if math.isnan(self.first):
            self.first = self._window_start = now
        if now - self._window_start >= WINDOW:
            self.peak = max(self.peak, self._window_bytes / WINDOW)
            skipped = math.floor((now - self._window_start) / WINDOW)
            self.last_window = self._window_bytes / WINDOW if skipped == 1 else 0.0
            self._window_start += skipped * WINDOW
            self._window_bytes = 0
        self._window_bytes += nbytes
        self.bytes += nbytes
        self.packets += 1
        self.last = now

    def mean(self, since: float | None = None, until: float | None = None) -> float:
        """B/s over [first packet (or ``since``), ``until`` (or the last packet)]; 0 before a span exists."""
        start = self.first if since is None else since
        end = self.last if until is None else until
        span = end - start
        return self.bytes / span if span > 0 and self.bytes else 0.0

    def recent(self, now: float) -> float:
        """B/s of the last closed window before ``now`` (0 once a whole window passed without a packet)."""
        if math.isnan(self._window_start) or now - self._window_start >= 2 * WINDOW:
            return 0.0
        if now - self._window_start >= WINDOW:  # the open window has ended: it is the last one
            return self._window_bytes / WINDOW
        return self.last_window

    def peak_rate(self) -> float:
        """B/s: the peak window, the open one counted as if it were closed now (a short flight has one window)."""
        return max(self.peak, self._window_bytes / WINDOW)

    def figures(self, since: float | None = None, until: float | None = None) -> dict[str, float]:
        """``bytes``, ``packets``, ``mean_Bps``, ``peak_Bps`` (JSON-ready)."""
        return {"bytes": self.bytes, "packets": self.packets, "mean_Bps": round(self.mean(since, until), 1),
                "peak_Bps": round(self.peak_rate(), 1)}


@dataclass
class Traffic:
    """Both directions: ``up`` what the GCS sent, ``down`` what it received."""

    up: RateMeter
    down: RateMeter

    @classmethod
    def new(cls) -> Traffic:
        return cls(RateMeter(), RateMeter())

    def figures(self, since: float | None = None, until: float | None = None) -> dict[str, dict[str, float]]:
        return {"up": self.up.figures(since, until), "down": self.down.figures(since, until)}

    def snapshot(self) -> tuple[int, int]:
        """(up bytes, down bytes) so far: the difference of two snapshots is a span's traffic."""
        return self.up.bytes, self.down.bytes


def span_rates(start: tuple[float, int, int] | None, end: tuple[float, int, int] | None) -> dict[str, float] | None:
    """``{"up_Bps", "down_Bps", "seconds"}`` between two marks ``(monotonic s, up bytes, down bytes)`` (None without both)."""
    if start is None or end is None or end[0] <= start[0]:
        return None
    dt = end[0] - start[0]
    return {"up_Bps": round((end[1] - start[1]) / dt, 1), "down_Bps": round((end[2] - start[2]) / dt, 1), "seconds": round(dt, 2)}
