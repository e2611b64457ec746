"""How gentle a plan is to fly: initial and final acceleration and peak jerk (pure numpy).

Per trajectory, on the mission clock:

- ``accel_start``: largest per-axis |acceleration| at the first instant of motion
  (closed form: :meth:`~gcs_tau.core.trajectory.Trajectory.state` at ``t_start``, i.e.
  the laws' ``s = 0`` limit; the vehicle was at rest just before, so this is the step a
  flight controller is asked for at take-off of the move). tau-H (and OAAT, flown with
  tau-H) gives 0; tau-G ``2 |x0| / (k T^2)``; tau-J 0.
- ``accel_end``: the same at the arrival (the ``s = 1`` limit; 0 for every admissible k).
- ``accel_step``: largest per-axis |acceleration| step at any leg start or end (with
  ``stop`` the vehicle rests between two legs; with ``pass`` a leg that starts adds its
  own ``s = 0`` acceleration to the moving sum): a leg's own acceleration at its ends.
- ``peak_jerk``: largest per-axis |d acceleration / dt| inside the legs: the analytic
  acceleration of ``trajectory.py`` differenced on :data:`JERK_SAMPLES` points per piece
  (a piece: a time interval with a fixed set of moving legs), first differences, so
  acceleration steps at leg boundaries are not counted here (they are ``accel_step``).
  For tau-G with ``k > 1/3`` (tau-J: ``k > 1/3`` too) the jerk grows without bound near the
  end of a leg (``g''' ~ (1-s)^(1/k - 3)``), so the figure is then the value on this grid
  (it grows with the grid): read it as "unbounded" beside tau-H's finite jerk
  (``g = h^(1/k)``, ``k <= 1``: ``g''' ~ (1-s)^(3/k - 3)``, bounded).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable

import numpy as np

from gcs_tau.core.trajectory import Trajectory

JERK_SAMPLES = 2001
"""Points per piece on which the acceleration is differenced (peak jerk)."""

FLYABILITY_COLUMNS: tuple[str, ...] = ("accel_start", "accel_end", "accel_step", "peak_jerk")
"""The record columns :func:`plan_flyability` fills (m/s^2, m/s^2, m/s^2, m/s^3)."""

_EPS = 1e-9
"""Relative shortening of a piece's end, so a sample never falls on the next leg's start."""


def _pieces(tr: Trajectory) -> list[tuple[float, float]]:
    cuts = np.unique(np.concatenate([[s.t0 for s in tr.segments], [s.t1 for s in tr.segments]]))
    return [(float(a), float(b)) for a, b in itertools.pairwise(cuts) if b > a]


def trajectory_flyability(tr: Trajectory, samples: int = JERK_SAMPLES) -> dict[str, float]:
    """:data:`FLYABILITY_COLUMNS` of one trajectory (see the module docstring)."""
    a0 = float(np.max(np.abs(tr.state(tr.t_start)[2])))
    a1 = float(np.max(np.abs(tr.state(tr.t_end)[2])))
    step = a0
    for seg in tr.segments:  # each leg alone, at its own ends
        _, _, acc = seg.state(np.array([seg.t0, seg.t1]))
        step = max(step, float(np.max(np.abs(acc))))
    jerk = 0.0
    x = np.linspace(0.0, 1.0 - _EPS, samples)
    for lo, hi in _pieces(tr):
        t = lo + (hi - lo) * x
        acc = tr.state(t)[2]
        j = np.abs(np.diff(acc, axis=0)) / np.diff(t)[:, None]
        jerk = max(jerk, float(np.max(j)))
    return {"accel_start": a0, "accel_end": a1, "accel_step": step, "peak_jerk": jerk}


def plan_flyability(trajectories: Iterable[Trajectory]) -> dict[str, float]:
    """Fleet-wide :data:`FLYABILITY_COLUMNS`: the largest over the plan's vehicles."""
    out = dict.fromkeys(FLYABILITY_COLUMNS, 0.0)
    for tr in trajectories:
        for k, v in trajectory_flyability(tr).items():
            out[k] = max(out[k], v)
    return out
