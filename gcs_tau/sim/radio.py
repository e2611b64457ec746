"""A half-duplex telemetry radio as a pure model: bytes in, delivery times out.

Both directions share one channel of ``baud / BITS_PER_BYTE`` B/s (a SiK-style radio: ground
station and vehicles take turns on one air channel; the serial baud bounds what it carries). A
packet offered at time ``now`` waits for the packets before it (either direction: first come,
first on the air), takes ``len / rate`` s on the air and arrives ``latency`` s after that. Each
end has its own bounded buffer of what waits to go on the air (``buffer_bytes`` each: the ground
radio's for ``up``, the air side's for ``down``, as a SiK radio's serial receive buffer): a
packet that would overflow its end's buffer is dropped whole. A packet that went on the air is
lost with probability ``loss`` (seeded: it used its airtime, then failed its CRC).

The ground station reaches its radio over a serial port of the same baud: the uplink enters the
ground radio no faster than ``baud / 10`` B/s (a burst of commands waits in the ground station's
serial driver, whose writes block rather than lose: pymavlink's serial port), so the ground radio's
buffer fills only while the downlink holds the channel. The downlink is not paced: what the air side
cannot take is dropped (an autopilot skips the messages its link has no room for).

Time scale: ``speedup`` S runs the radio S times faster than real time, for a simulated fleet
whose clock runs at S x wall time: the times given and returned are wall seconds, the channel
carries ``S x baud / 10`` wall B/s and ``latency`` is in radio (vehicle) seconds, so that per
second of vehicle time the radio carries what a real one carries per second. The figures
(:meth:`Radio.figures`) are in radio seconds. Used by :mod:`gcs_tau.sim.transport` between a
ground station and the simulated fleet (``gcs-tau sim --radio BAUD``, ``fly --sim --sim-radio BAUD``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gcs_tau.mavlink.traffic import BITS_PER_BYTE

Direction = Literal["up", "down"]
"""``up``: ground station to vehicle; ``down``: vehicle to ground station."""

DEFAULT_BAUD = 57600
"""A SiK radio's default serial speed (``SERIAL_SPEED`` 57, its air speed ``AIR_SPEED`` 64 kbps)."""
DEFAULT_BUFFER = 1850
"""Bytes each end queues before it drops: a SiK radio's serial receive buffer (``RX_BUFF_MAX`` 1850 on the
Si1000 boards, SiK ``Firmware/radio/serial.c``), what waits there to go on the air."""
MIN_BUFFER = 280
"""The smallest buffer: one MAVLink 2 packet at its largest (signed) fits."""
WAIT_BIN_S = 0.001
WAIT_BINS = 2000
"""The queue delays kept per direction: a histogram of 1-ms bins (radio time) up to 2 s (the last bin: longer)."""


@dataclass
class _End:
    """One end's queue: (air start, air end, bytes) of its packets not yet fully on the air, and its figures."""

    queue: deque[tuple[float, float, int]] = field(default_factory=deque)
    packets: int = 0
    bytes: int = 0
    dropped: int = 0
    dropped_bytes: int = 0
    lost: int = 0
    wait_hist: np.ndarray = field(default_factory=lambda: np.zeros(WAIT_BINS, dtype=np.int64))
    """packets by the time they waited for the channel (radio s, :data:`WAIT_BIN_S` bins)"""
    peak_wait: float = 0.0
    """radio s the longest one of its packets waited for the channel"""

    def wait_quantile(self, q: float) -> float:
        """Radio s: the ``q`` quantile of the time its packets waited for the channel (to a bin; 0 without packets)."""
        total = int(self.wait_hist.sum())
        if total == 0:
            return 0.0
        k = int(np.searchsorted(np.cumsum(self.wait_hist), q * total, side="left"))
        return min((k + 1) * WAIT_BIN_S, self.peak_wait)

    def waiting(self, now: float, rate: float) -> float:
        """Bytes offered at this end and not yet on the air at ``now`` (wall s)."""
        while self.queue and self.queue[0][1] <= now:
            self.queue.popleft()
        return sum(n if start >= now else (end - now) * rate for start, end, n in self.queue)


@dataclass
class Radio:
    """One shared half-duplex channel; :meth:`offer` schedules a packet or drops it."""

    baud: int = DEFAULT_BAUD
    buffer_bytes: int = DEFAULT_BUFFER
    latency: float = 0.0
    """radio s added to every packet after its airtime"""
    loss: float = 0.0
    """probability a packet on the air is lost"""
    speedup: float = 1.0
    seed: int = 0
    busy_until: float = 0.0
    """wall s when the channel has sent everything offered so far"""
    serial_free: float = 0.0
    """wall s when the ground station's serial port has passed everything offered up to the ground radio"""
    first_offer: float | None = None
    """wall s of the first packet offered (the start of :meth:`figures`' mean rates)"""
    ends: dict[str, _End] = field(default_factory=lambda: {"up": _End(), "down": _End()})
    last_wait: float = 0.0
    """radio s the packet last offered waited for the channel (0 when it was dropped at a full buffer)"""
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.baud > 0:
            raise ValueError(f"radio baud must be > 0, got {self.baud}")
        if self.buffer_bytes < MIN_BUFFER:
            raise ValueError(f"radio buffer must be at least {MIN_BUFFER} bytes (one MAVLink 2 packet), got {self.buffer_bytes}")
        if self.latency < 0:
            raise ValueError(f"radio latency must be >= 0, got {self.latency}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"radio loss must be within [0, 1), got {self.loss}")
        if not self.speedup > 0:
            raise ValueError(f"radio speedup must be > 0, got {self.speedup}")
        self._rng = np.random.default_rng(self.seed)

    @property
    def rate(self) -> float:
        """Wall B/s both directions together (``speedup x baud / 10``)."""
        return self.speedup * self.baud / BITS_PER_BYTE

    @property
    def sent(self) -> int:
        """Packets put on the air (both directions)."""
        return sum(e.packets for e in self.ends.values())

    @property
    def dropped(self) -> int:
        """Packets dropped at a full buffer (both directions)."""
        return sum(e.dropped for e in self.ends.values())

    @property
    def dropped_bytes(self) -> int:
        return sum(e.dropped_bytes for e in self.ends.values())

    def waiting(self, now: float, direction: Direction | None = None) -> float:
        """Bytes offered but not yet on the air at ``now`` (wall s) at one end, or at both (None)."""
        names = ("up", "down") if direction is None else (direction,)
        return sum(self.ends[d].waiting(now, self.rate) for d in names)

    def offer(self, nbytes: int, now: float, direction: Direction = "down") -> float | None:
        """Wall time the packet of ``nbytes`` offered at wall ``now`` arrives, or None when its end's
        buffer is full (dropped) or it was lost on the air."""
        if nbytes <= 0:
            raise ValueError(f"a packet has at least one byte, got {nbytes}")
        end = self.ends[direction]
        if self.first_offer is None:
            self.first_offer = now
        entry = now
        if direction == "up":  # the ground station's serial port paces it into the ground radio
            entry = max(now, self.serial_free)
            self.serial_free = entry + nbytes / self.rate
        self.last_wait = 0.0
        if end.waiting(entry, self.rate) + nbytes > self.buffer_bytes:
            end.dropped += 1
            end.dropped_bytes += nbytes
            return None
        start = max(entry, self.busy_until)
        wait = (start - now) * self.speedup
        self.last_wait = wait
        end.peak_wait = max(end.peak_wait, wait)
        end.wait_hist[min(WAIT_BINS - 1, int(wait / WAIT_BIN_S))] += 1
        self.busy_until = start + nbytes / self.rate
        end.queue.append((start, self.busy_until, nbytes))
        end.packets += 1
        end.bytes += nbytes
        if self.loss > 0.0 and bool(self._rng.random() < self.loss):
            end.lost += 1
            return None
        return self.busy_until + self.latency / self.speedup

    @property
    def peak_wait(self) -> float:
        """Radio s the longest a packet (either direction) waited for the channel."""
        return max(e.peak_wait for e in self.ends.values())

    def figures(self, now: float | None = None) -> dict[str, object]:
        """JSON-ready figures: ``baud``, ``capacity_Bps`` (radio time), ``peak_queue_s`` (radio s the
        longest a packet waited for the channel), per direction ``packets`` and ``bytes`` taken for the air (sent or queued),
        ``dropped`` (full buffer) and ``lost`` packets, the queue delay's ``queue_p50_s``, ``queue_p99_s``
        and ``peak_queue_s``; with ``now`` (wall s) also the mean ``Bps`` per direction (radio time) and
        ``busy`` (fraction of the time on the air), from the first packet offered to ``now`` or, if later,
        to when what was offered is all on the air."""
        out: dict[str, object] = {"baud": self.baud, "capacity_Bps": self.baud / BITS_PER_BYTE, "buffer_bytes": self.buffer_bytes,
                                  "latency_s": self.latency, "loss": self.loss, "speedup": self.speedup,
                                  "peak_queue_s": round(self.peak_wait, 4)}
        span = None if now is None or self.first_offer is None else max(now, self.busy_until) - self.first_offer
        for name, e in self.ends.items():
            d: dict[str, object] = {"packets": e.packets, "bytes": e.bytes, "dropped": e.dropped,
                                    "dropped_bytes": e.dropped_bytes, "lost": e.lost,
                                    "queue_p50_s": round(e.wait_quantile(0.5), 4), "queue_p99_s": round(e.wait_quantile(0.99), 4),
                                    "peak_queue_s": round(e.peak_wait, 4)}
            if span:
                d["Bps"] = round(e.bytes / (span * self.speedup), 1)
            out[name] = d
        if span:
            out["busy"] = round(sum(e.bytes for e in self.ends.values()) / (span * self.rate), 3)
        return out


def figures_line(fig: Mapping[str, Any]) -> str:
    """A radio's figures (:meth:`Radio.figures`, e.g. from a summary) in one line: bytes, drops, losses, queue delay."""
    up, down = fig["up"], fig["down"]
    rate = f" ({up.get('Bps', 0):.0f}/{down.get('Bps', 0):.0f} B/s mean, channel busy {fig.get('busy', 0):.0%})" if "busy" in fig else ""
    return (f"{up['bytes']} B up / {down['bytes']} B down{rate}; dropped at a full buffer {up['dropped']} up / "
            f"{down['dropped']} down, lost on the air {up['lost']} / {down['lost']}; queue delay p99 {up.get('queue_p99_s', 0):.3f} s up / "
            f"{down.get('queue_p99_s', 0):.3f} s down, peak {fig['peak_queue_s']:.3f} s")
