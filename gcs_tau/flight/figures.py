"""Figures of a flown log beyond the summary's (pure): how far behind its plan a vehicle flew (time lag),
how well it held still before the start (hold error), how long its climb took.

They are what ``benchmarks/bench_sim_vs_real.py`` compares between the real flight stacks and the
simulator, and what the real-stack tests report. The summary's arrival time (the first time within
0.5 m of the goal, :func:`gcs_tau.flight.summary.vehicle_figures`) is exact for a vehicle whose
estimate is steady; :func:`time_lag` uses the whole flight, so a position estimate that wanders
0.3-0.5 m (PX4 SIH with PX4's default EKF2 noise settings) does not make it jump by seconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.log import Track
from gcs_tau.flight.monitor import tracking_errors


def time_lag(track: Track, plan: Trajectory, t_end: float, span: float = 2.0, step: float = 0.01) -> float | None:
    """The time shift ``d`` (s, positive = late) minimising the RMS tracking error against ``plan(t - d)`` over
    the mission ``[0, t_end]`` (``d`` within ``+-span``, on a ``step`` grid); None for < 10 samples."""
    sel = (track.t >= 0.0) & (track.t <= t_end)
    if sel.sum() < 10:
        return None
    t, p = track.t[sel], track.pos[sel]
    shifts = np.arange(-span, span + step / 2, step)
    rms = [_rms(tracking_errors(t - d, p, plan)) for d in shifts]
    return float(shifts[int(np.argmin(rms))])


def hold_error(track: Track, plan: Trajectory, t0: float) -> float | None:
    """RMS distance (m) of the track from the plan's start over mission times ``[t0, 0)``: the vehicle
    holding a constant setpoint before the synchronised start (the plan is at its start then, so this
    is the monitor's tracking error, :func:`gcs_tau.flight.monitor.tracking_errors`). None for < 5 samples."""
    sel = (track.t >= t0) & (track.t < 0.0)
    if sel.sum() < 5:
        return None
    return _rms(tracking_errors(track.t[sel], track.pos[sel], plan))


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2)))


def climb_times(events: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Per vehicle, wall seconds from the takeoff command to the first setpoint at its start
    (within 1 m of the start altitude, :mod:`gcs_tau.flight.phases.climb`), from a log's events."""
    takeoff = next((e["t"] for e in events if e["event"] == "takeoff"), None)
    if takeoff is None:
        return {}
    return {e["vehicle"]: float(e["t"] - takeoff) for e in events if e["event"] == "holding start"}
