"""What the fleet view shows: the source interface the server reads, and the parts every source shares (pure).

A source gives the server two JSON-ready dicts:

- ``layout()`` once per page load: what does not move (vehicle ids and colours, each plan
  from above and its altitude over time, the PAZ, the mission's time span);
- ``snapshot()`` at every poll (a live flight's page polls at 10 Hz): the fleet now;
- a source that knows every frame in advance (a replay, :class:`FrameSource`) also gives
  ``frames()``, fetched once: the page then draws them by its own clock and polls nothing.

Positions in both are *display* coordinates ``[east, north, up]`` in metres (the mission
frame turned as a map, :func:`gcs_tau.plot.style.xyz`), times on the mission clock (s).
A snapshot is ``{"t", "vehicles": [{"id", "planned", "reported", "phase", "mode",
"armed", "tracking_error"}], "min_separation": {"value", "pair"} | None,
"planned_min_separation": ..., "events": [str], "abort_reason": str | None, "status": str}``;
``reported``, ``mode``, ``armed``, ``tracking_error`` are None where the source has no such data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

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


@runtime_checkable
class FrameSource(Protocol):
    """A source that knows every frame in advance (a replay): the page fetches them once from
    ``/frames.json`` and plays them by its own clock (see :meth:`gcs_tau.view.replay.LogReplay.frames`)."""

    def frames(self) -> dict[str, Any]:
        """Every frame and the events once (JSON-ready; see :meth:`gcs_tau.view.replay.ReplaySource.frames`)."""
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
    return min_separations(ids, np.asarray(pos, float)[None])[0]


SEPARATION_CHUNK = 256
"""Frames per block of :func:`min_separations` (bounds its (F, N, N) distances)."""


def min_separations(ids: Sequence[str], pos: Array) -> list[dict[str, Any] | None]:
    """:func:`min_separation` of each frame of ``pos`` (F, N, 3), at once (numpy, :data:`SEPARATION_CHUNK`
    frames at a time)."""
    out: list[dict[str, Any] | None] = []
    n = pos.shape[1]
    for c in range(0, pos.shape[0], SEPARATION_CHUNK):
        q = pos[c:c + SEPARATION_CHUNK]
        ok: NDArray[np.bool_] = np.asarray(np.isfinite(q).all(axis=-1))  # (C, N)
        d = np.linalg.norm(q[:, :, None, :] - q[:, None, :, :], axis=-1)
        d[~(ok[:, :, None] & ok[:, None, :])] = np.inf
        d[:, np.arange(n), np.arange(n)] = np.inf
        flat = d.reshape(len(q), -1).argmin(axis=1)
        for j, m in enumerate(flat):
            i, k = divmod(int(m), n)
            if ok[j].sum() < 2:
                out.append(None)
                continue
            a, b = sorted((i, k))
            out.append({"value": round(float(d[j, i, k]), 3), "pair": [ids[a], ids[b]]})
    return out
