"""What the fleet view shows: the source interface the server reads, and the parts every source shares (pure).

A source gives the server two JSON-ready dicts:

- ``layout()`` once per page load: what does not move (vehicle ids and colours, each plan
  from above and its altitude over time, the PAZ, the mission's time span);
- ``snapshot()`` at every look of the page's event stream (10 Hz, :mod:`gcs_tau.view.stream`): the fleet now.

Positions in both are *display* coordinates ``[east, north, up]`` in metres (the mission
frame turned as a map, :func:`gcs_tau.plot.style.xyz`), times on the mission clock (s).
A snapshot is ``{"t", "vehicles": [{"id", "planned", "reported", "phase", "mode",
"armed", "tracking_error"}], "min_separation": {"value", "pair"} | None,
"planned_min_separation": ..., "events": [str], "abort_reason": str | None, "status": str}``;
``reported``, ``mode``, ``armed``, ``tracking_error`` are None where the source has no such data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import stack_states
from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.series import time_grid
from gcs_tau.plot.style import vehicle_colors_hex, xyz_array

Array = NDArray[np.float64]

LAYOUT_SAMPLES = 201
"""Samples of each plan drawn by the page."""


class ViewState(Protocol):
    """A source of the fleet view: a replayed log now, the flight loop later (see docs/architecture.md)."""

    def layout(self) -> dict[str, Any]:
        """What does not move (see the module docstring)."""
        ...

    def snapshot(self) -> dict[str, Any]:
        """The fleet now (see the module docstring); called from the server's threads."""
        ...


def _rounded(a: Array, digits: int = 3) -> list[Any]:
    return list(np.round(np.asarray(a, float), digits).tolist())


def plan_layout(plan: Plan, title: str, t_span: tuple[float, float], extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``layout()`` of a plan: ids, colours, each plan's top view (``east``, ``north``) and altitude
    (``t``, ``up``) on :data:`LAYOUT_SAMPLES` samples, the PAZ and safe distance, ``t_span`` (s) the
    times the source will show, and ``extra`` (source-specific fields)."""
    m = plan.mission
    ids = list(plan.trajectories)
    t_end = max([m.arrival_time] + [tr.t_end for tr in plan.trajectories.values()])
    t = time_grid(t_end, max_samples=LAYOUT_SAMPLES, step=0.1)
    p = xyz_array(m.frame, stack_states([plan.trajectories[i] for i in ids], t)[0])  # (N, S, 3)
    return {
        "title": title,
        "frame": m.frame,
        "ids": ids,
        "colors": vehicle_colors_hex(len(ids)),
        "plan_t": _rounded(t),
        "plans": [{"east": _rounded(p[k, :, 0]), "north": _rounded(p[k, :, 1]), "up": _rounded(p[k, :, 2])} for k in range(len(ids))],
        "arrival_time": float(m.arrival_time),
        "t_span": [float(t_span[0]), float(t_span[1])],
        "paz": {"diameter": float(m.paz.diameter), "height": float(m.paz.height)},
        "safe_distance": float(m.safe_distance),
        **(dict(extra) if extra else {}),
    }


def planned_positions(plan: Plan, t: float) -> Array:
    """Every vehicle's planned position (N, 3) at mission time ``t``, mission frame (the start before 0,
    the goal after the end)."""
    at = np.array([float(t)])
    return np.stack([tr.state(np.clip(at, tr.t_start, tr.t_end))[0][0] for tr in plan.trajectories.values()])


def min_separation(ids: Sequence[str], pos: Array) -> dict[str, Any] | None:
    """The smallest distance (m) between two of the positions ``pos`` (N, 3) (rows of NaN skipped):
    ``{"value", "pair"}``, or None with fewer than two positions."""
    ok = np.flatnonzero(np.isfinite(pos).all(axis=1))
    if ok.size < 2:
        return None
    q = pos[ok]
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    d[np.arange(len(ok)), np.arange(len(ok))] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    a, b = sorted((int(ok[i]), int(ok[j])))
    return {"value": round(float(d[i, j]), 3), "pair": [ids[a], ids[b]]}
