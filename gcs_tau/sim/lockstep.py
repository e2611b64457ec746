"""One simulated vehicle's side of lock-step (:mod:`gcs_tau.mavlink.lockstep`): its setpoint stream on the stream's clock.

A lock-stepped GCS stamps each setpoint with the vehicle time at which it is valid (``time_boot_ms``: when it
reaches the vehicle, the row moved on to there). :class:`StreamMarks` applies each setpoint at that time,
not when the engine got round to reading it (an engine starved on a loaded machine reads a burst of them
late: applied as fresh, each would pull its vehicle back by as long as it waited), and gives the stream's
horizon: its latest mark plus one setpoint period (the median spacing of its recent marks) and
:data:`gcs_tau.mavlink.lockstep.HORIZON_MARGIN` more, which the engine's clock does not pass. Behind a simulated
radio the mark passes through the radio: a setpoint that waited for the radio's channel is acted on that much
after its mark (the GCS reckoned with the link's bare latency), and its horizon moves with it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from itertools import pairwise

from gcs_tau.mavlink.lockstep import horizon
from gcs_tau.sim.autopilot.base import Setpoint

MARKS_KEPT = 6
"""Recent marks whose spacing gives the stream's period (the median: a lost or late setpoint does not set it)."""
LONGEST_PERIOD = 1.0
"""Vehicle s: a longer spacing of two marks is a gap in the stream, not its period."""


class StreamMarks:
    """The marks of one vehicle's setpoint stream; ``horizon`` (sim s) None before two marks or once dropped."""

    def __init__(self) -> None:
        self.horizon: float | None = None
        self._marks: deque[float] = deque(maxlen=MARKS_KEPT)
        self._pending: deque[Setpoint] = deque()

    def period(self) -> float:
        """Sim s between two setpoints of the stream (0 before two marks)."""
        gaps = sorted(b - a for a, b in pairwise(self._marks) if 0.0 < b - a <= LONGEST_PERIOD)
        return gaps[len(gaps) // 2] if gaps else 0.0

    def take(self, sp: Setpoint, mark_ms: int, now: float, queued: float = 0.0) -> Setpoint | None:
        """A setpoint received at sim time ``now`` with mark ``mark_ms`` (0: none), after ``queued`` sim s waiting for
        a radio's channel: the setpoint to act on now (dated at its mark plus ``queued`` when that has passed), or
        None when it waits for it (:meth:`due`)."""
        if not mark_ms:
            return sp
        mark = mark_ms / 1000.0 + queued
        self._marks.append(mark)
        period = self.period()
        if period > 0.0:  # a first mark alone has no period: the clock is not held on it (it would wait a period)
            self.horizon = horizon(mark, period)
        sp = replace(sp, t=mark)
        if mark > now:
            self._pending.append(sp)
            return None
        return sp

    def due(self, now: float) -> list[Setpoint]:
        """The setpoints waiting whose marks sim time ``now`` reached, oldest first."""
        out = []
        while self._pending and self._pending[0].t <= now:
            out.append(self._pending.popleft())
        return out
