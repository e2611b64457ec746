"""Figures of a flown log beyond the summary's (pure): how well a vehicle held still before the start
(hold error), how long its climb took.

``gcs-tau report`` prints them (its "before the start" line); ``benchmarks/bench_sim_vs_real.py``
compares them between the real flight stacks and the simulator.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.log import Track
from gcs_tau.flight.monitor import tracking_errors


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
