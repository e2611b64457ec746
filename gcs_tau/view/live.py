"""The fleet view of a flight in progress (``gcs-tau fly --view``): :class:`LiveState`, a
:class:`~gcs_tau.view.state.ViewState` fed by what the flight hands over.

It lives in the view's own process (:mod:`gcs_tau.view.process`), not the flight's: the flight
sends the plain data of the fleet at most every 0.1 wall s (:class:`~gcs_tau.view.feed.FleetNow`,
from :mod:`gcs_tau.view.feed`) and each logged event; :meth:`LiveState.update` turns the fleet into
the page's snapshot (the planned positions now, display coordinates, the closest planned pair) and
replaces the published one with a single assignment under a lock, :meth:`LiveState.event` keeps the
last events. The server's threads only read: :meth:`snapshot` copies the published reference and
the events under the lock, and the JSON encoding happens in the server's thread. The layout is
built once, at construction.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.style import xyz_array
from gcs_tau.view.feed import FleetNow
from gcs_tau.view.replay import EVENTS_SHOWN, PHASES, event_text
from gcs_tau.view.state import min_separation, plan_layout, planned_positions

PLANNED_STEP = 0.05
"""Mission s between the samples of each plan kept for the planned position now (linear between them:
a few mm off for the accelerations a plan has; evaluating the plan itself took ~2 ms per snapshot
for 5 vehicles on a loaded 2-core machine, when it was done in the flight's process)."""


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

    def update(self, fleet: FleetNow) -> None:
        """The fleet as the flight handed it over (:class:`~gcs_tau.view.feed.FleetNow`): build and publish
        the snapshot (mission time held at the last known before the synchronised start)."""
        snap = self._build(fleet)
        with self._lock:
            self._last = snap

    def planned_at(self, t: float) -> NDArray[np.float64]:
        """Every vehicle's planned position (N, 3) at mission time ``t`` (s), mission frame, from the
        samples kept every :data:`PLANNED_STEP` s (the start before them, the goal after)."""
        g = self._grid
        i = int(np.clip(np.searchsorted(g, t), 1, len(g) - 1))
        w = float(np.clip((t - g[i - 1]) / (g[i] - g[i - 1]), 0.0, 1.0))
        return np.asarray(self._planned[:, i - 1] * (1.0 - w) + self._planned[:, i] * w, np.float64)

    def _build(self, f: FleetNow) -> dict[str, Any]:
        fixed = f.t is not None
        t = float(f.t) if f.t is not None else self._last["t"]
        planned = self.planned_at(t if fixed else -math.inf)
        shown = np.round(xyz_array(self.frame, planned), 3).tolist()
        given = {v.id: v for v in f.vehicles}
        vehicles = []
        for k, vid in enumerate(self.ids):
            n = given.get(vid)
            v: dict[str, Any] = {"id": vid, "planned": shown[k], "reported": None, "phase": f.phase, "mode": None,
                                 "armed": None, "tracking_error": None}
            if n is not None:
                v.update(reported=_xyz(self.frame, n.pos) if n.pos is not None else None,
                         tracking_error=round(n.tracking_error, 3) if n.tracking_error is not None else None)
                if n.link_age is not None:
                    v.update(mode=n.mode, armed=n.armed, link_age=_finite(n.link_age, 2), battery=n.battery,
                             bytes_per_s=n.bytes_per_s)
            vehicles.append(v)
        sep = f.min_sep
        return {
            "t": round(t, 3), "vehicles": vehicles,
            "min_separation": {"value": round(sep[0], 3), "pair": list(sep[1])} if sep is not None else None,
            "planned_min_separation": min_separation(self.ids, planned),
        }
