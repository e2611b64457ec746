"""A half-duplex telemetry radio as a pure model: bytes in, delivery times out.

Both directions share one channel of ``baud / BITS_PER_BYTE`` B/s (a SiK-style radio: ground
station and vehicles take turns). A packet offered at wall time ``now`` waits for the packets
before it, takes ``len / rate`` s on the air and arrives ``latency`` s after that. What is
waiting (not yet on the air) may not exceed ``buffer_bytes``: a packet that would overflow it is
dropped whole. Times are wall seconds (the radio is the network, not the vehicle). Not yet
between ``fly`` and the simulated fleet (issue 25 item 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs_tau.flight.budget import BITS_PER_BYTE

DEFAULT_BUFFER = 2048
"""Bytes a radio queues before it drops (of the order of a SiK radio's serial buffer)."""


@dataclass
class Radio:
    """One shared half-duplex channel; :meth:`offer` schedules a packet or drops it."""

    baud: int
    buffer_bytes: int = DEFAULT_BUFFER
    latency: float = 0.0
    """s added to every packet after its airtime"""
    busy_until: float = 0.0
    """wall s when the channel has sent everything offered so far"""
    sent: int = 0
    dropped: int = 0
    dropped_bytes: int = field(default=0)

    @property
    def rate(self) -> float:
        """B/s both directions together."""
        return self.baud / BITS_PER_BYTE

    def waiting(self, now: float) -> float:
        """Bytes offered but not yet sent at ``now``."""
        return max(0.0, self.busy_until - now) * self.rate

    def offer(self, nbytes: int, now: float) -> float | None:
        """Wall time the packet of ``nbytes`` arrives, or None when the buffer is full (dropped)."""
        if nbytes <= 0:
            raise ValueError(f"a packet has at least one byte, got {nbytes}")
        if self.waiting(now) + nbytes > self.buffer_bytes:
            self.dropped += 1
            self.dropped_bytes += nbytes
            return None
        start = max(now, self.busy_until)
        self.busy_until = start + nbytes / self.rate
        self.sent += 1
        return self.busy_until + self.latency
