"""The fleet view of a flight in progress (``gcs-tau fly --view``): :class:`LiveState`, a
:class:`~gcs_tau.view.state.ViewState` fed with :class:`LiveFrame` s.

A :class:`LiveFrame` is what the flight loop already has, compact and plain (the latest reported
position of each vehicle in the mission frame, its link's mode, armed state, age, battery and B/s,
the monitor's largest tracking error since the last frame, its closest pair):
:class:`~gcs_tau.view.feed.LiveFeed` takes one at most every
:data:`~gcs_tau.view.feed.PUBLISH_PERIOD` s on the flight's thread and sends it to the view's child
process, where :meth:`LiveState.update` turns it into the page's snapshot (the planned positions
now, display coordinates, the planned closest pair) and replaces the published one with a single
assignment under a lock. :meth:`LiveState.event` keeps the last events. The server's threads only
read: :meth:`snapshot` copies the published reference and the events under the lock. The layout
is built once, at construction.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.style import xyz_array
from gcs_tau.view.replay import EVENTS_SHOWN, PHASES, event_text
from gcs_tau.view.state import min_separation, plan_layout, planned_positions

PLANNED_STEP = 0.05
"""Mission s between the samples of each plan kept for the planned position now (linear between them:
a few mm off for the accelerations a plan has; evaluating the plan itself took ~2 ms per snapshot
for 5 vehicles on a loaded 2-core machine)."""


@dataclass(frozen=True)
class VehicleReport:
    """One vehicle in a :class:`LiveFrame`: ``pos`` its latest reported position (mission frame, m;
    None before its first), its link's ``mode``, ``armed``, ``link_age`` (vehicle s since the last
    message), ``battery`` (%) and ``bytes_per_s`` (both ways; a shared link's whole), and
    ``tracking_error`` the largest the monitor saw since the last frame (m; None outside the mission)."""

    pos: tuple[float, float, float] | None
    mode: str | None = None
    armed: bool | None = None
    link_age: float | None = None
    battery: int | None = None
    bytes_per_s: int | None = None
    tracking_error: float | None = None


@dataclass(frozen=True)
class LiveFrame:
    """The fleet now, as the flight loop has it: ``t`` mission time (s; None before the synchronised
    start), the flight's ``phase``, one :class:`VehicleReport` per vehicle in the plan's order, and
    the monitor's ``min_separation`` (m, and the pair's ids; None with fewer than two reports)."""

    t: float | None
    phase: str
    vehicles: tuple[VehicleReport, ...]
    min_separation: tuple[float, str, str] | None = None


def _xyz(frame: str, p: Any) -> list[float]:
    return list(np.round(xyz_array(frame, np.asarray(p, float)), 3).tolist())


def _finite(x: float, digits: int) -> float | None:
    return round(float(x), digits) if math.isfinite(x) else None


class LiveState:
    """The view's source during a flight of ``plan`` (see the module docstring).

    ``t_span`` the mission times the altitude strip shows (s), ``tracking_limit`` (m) the abort
    limit the page marks."""

    def __init__(self, plan: Plan, t_span: tuple[float, float], tracking_limit: float | None = None) -> None:
        self.plan = plan
        self.ids = list(plan.trajectories)
        self.frame = plan.mission.frame
        self._layout = plan_layout(plan, f"live: the flight of {plan.mission.name}", t_span,
                                   {"source": "live", "tracking_limit": tracking_limit})
        self._lock = threading.Lock()
        self._events: deque[str] = deque(maxlen=EVENTS_SHOWN)
        self._abort: str | None = None
        self._status = "connecting"
        start = planned_positions(plan, -math.inf)
        trajs = list(plan.trajectories.values())
        t0, t1 = min(tr.t_start for tr in trajs), max(tr.t_end for tr in trajs)
        self._grid = np.linspace(t0, t1, max(2, math.ceil((t1 - t0) / PLANNED_STEP) + 1))
        self._planned = np.stack([tr.state(np.clip(self._grid, tr.t_start, tr.t_end))[0] for tr in trajs])  # (N, S, 3)
        self._last: dict[str, Any] = {
            "t": float(t_span[0]),
            "vehicles": [{"id": vid, "planned": _xyz(self.frame, start[k]), "reported": None, "phase": "connecting",
                          "mode": None, "armed": None, "tracking_error": None} for k, vid in enumerate(self.ids)],
            "min_separation": None,
            "planned_min_separation": min_separation(self.ids, start),
        }

    # ------------------------------------------------------------------ the server's side (its threads)

    def layout(self) -> dict[str, Any]:
        return self._layout

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            last, events, abort, status = self._last, list(self._events), self._abort, self._status
        return {**last, "events": events, "abort_reason": abort, "status": status}

    # ------------------------------------------------------------------ the feed's side (one thread)

    def event(self, name: str, vehicle: str | None, mission_time: float | None, detail: Mapping[str, Any]) -> None:
        """A logged event: its line in the event log; a fleet event's phase becomes the status; the abort's reason."""
        line = event_text({"event": name, "vehicle": vehicle, **detail}, mission_time)
        with self._lock:
            self._events.append(line)
            if vehicle is None and name in PHASES:
                self._status = PHASES[name]
            if name == "abort":
                self._abort = str(detail.get("reason", "abort"))

    def update(self, frame: LiveFrame) -> None:
        """Publish the snapshot of ``frame`` (its vehicles in the plan's order)."""
        snap = self._build(frame)
        with self._lock:
            self._last = snap

    def planned_at(self, t: float) -> NDArray[np.float64]:
        """Every vehicle's planned position (N, 3) at mission time ``t`` (s), mission frame, from the
        samples kept every :data:`PLANNED_STEP` s (the start before them, the goal after)."""
        g = self._grid
        i = int(np.clip(np.searchsorted(g, t), 1, len(g) - 1))
        w = float(np.clip((t - g[i - 1]) / (g[i] - g[i - 1]), 0.0, 1.0))
        return np.asarray(self._planned[:, i - 1] * (1.0 - w) + self._planned[:, i] * w, np.float64)

    def _build(self, f: LiveFrame) -> dict[str, Any]:
        t = float(f.t) if f.t is not None else self._last["t"]
        planned = self.planned_at(t if f.t is not None else -math.inf)
        shown = np.round(xyz_array(self.frame, planned), 3).tolist()
        vehicles = []
        for k, (vid, r) in enumerate(zip(self.ids, f.vehicles, strict=True)):
            vehicles.append({
                "id": vid, "planned": shown[k], "reported": _xyz(self.frame, r.pos) if r.pos is not None else None,
                "phase": f.phase, "mode": r.mode, "armed": r.armed,
                "tracking_error": _finite(r.tracking_error, 3) if r.tracking_error is not None else None,
                "link_age": _finite(r.link_age, 2) if r.link_age is not None else None,
                "battery": r.battery, "bytes_per_s": r.bytes_per_s,
            })
        sep = f.min_separation
        return {
            "t": round(t, 3), "vehicles": vehicles,
            "min_separation": {"value": round(sep[0], 3), "pair": [sep[1], sep[2]]} if sep is not None else None,
            "planned_min_separation": min_separation(self.ids, planned),
        }
