"""The fleet view of a flight in progress (``gcs-tau fly --view``): :class:`LiveState`, a
:class:`~gcs_tau.view.state.ViewState` fed by the flight loop.

The flight loop calls :meth:`LiveState.status` after every run of its monitor; at most every
:data:`PUBLISH_PERIOD` wall s it builds one plain snapshot from what the loop already has (the
latest telemetry sample of each vehicle, its link's mode, armed state, age, battery and B/s, the
monitor's tracking errors and closest pair) and replaces the published one with a single
assignment under a lock. :meth:`LiveState.event` keeps the last events. The server's threads
only read: :meth:`snapshot` copies the published reference and the events under the lock, and
the JSON encoding happens in the server's thread. The layout is built once, at construction.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.style import xyz_array
from gcs_tau.view.replay import EVENTS_SHOWN, PHASES, event_text
from gcs_tau.view.state import min_separation, plan_layout, planned_positions

if TYPE_CHECKING:
    from gcs_tau.flight.loop import FlightLoop
    from gcs_tau.flight.monitor import Assessment
    from gcs_tau.mavlink.traffic import Traffic

PUBLISH_PERIOD = 0.1
"""Wall s between two snapshots built by the flight loop (10 Hz: the page polls at 10 Hz)."""
PLANNED_STEP = 0.05
"""Mission s between the samples of each plan kept for the planned position now (linear between them:
a few mm off for the accelerations a plan has; evaluating the plan itself took ~2 ms per snapshot
for 5 vehicles on a loaded 2-core machine, a fifth of a setpoint period at --speedup 5)."""


def _xyz(frame: str, p: Any) -> list[float]:
    return list(np.round(xyz_array(frame, np.asarray(p, float)), 3).tolist())


def _finite(x: float, digits: int) -> float | None:
    return round(float(x), digits) if math.isfinite(x) else None


class LiveState:
    """The view's source during a flight of ``plan`` (see the module docstring).

    ``t_span`` the mission times the altitude strip shows (s), ``tracking_limit`` (m) the abort
    limit the page marks; ``clock`` (monotonic s) is injectable for tests."""

    def __init__(self, plan: Plan, t_span: tuple[float, float], tracking_limit: float | None = None,
                 period: float = PUBLISH_PERIOD, clock: Any = time.monotonic) -> None:
        self.plan, self.period, self.clock = plan, float(period), clock
        self.ids = list(plan.trajectories)
        self.frame = plan.mission.frame
        self._layout = plan_layout(plan, f"live: the flight of {plan.mission.name}", t_span,
                                   {"source": "live", "tracking_limit": tracking_limit})
        self._lock = threading.Lock()
        self._events: deque[str] = deque(maxlen=EVENTS_SHOWN)
        self._abort: str | None = None
        self._status = "connecting"
        self._next = -math.inf
        self._errors: dict[str, float] = {}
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

    # ------------------------------------------------------------------ the flight's side (its thread)

    def event(self, name: str, vehicle: str | None, mission_time: float | None, detail: Mapping[str, Any]) -> None:
        """A logged event: its line in the event log; a fleet event's phase becomes the status; the abort's reason."""
        line = event_text({"event": name, "vehicle": vehicle, **detail}, mission_time)
        with self._lock:
            self._events.append(line)
            if vehicle is None and name in PHASES:
                self._status = PHASES[name]
            if name == "abort":
                self._abort = str(detail.get("reason", "abort"))

    def status(self, loop: FlightLoop, a: Assessment) -> None:
        """After a run of the flight's monitor: keep its tracking errors; at most every ``period`` s
        build and publish the snapshot (returns at once otherwise)."""
        for vid, e in a.errors.items():
            self._errors[vid] = max(e, self._errors.get(vid, 0.0))
        now = self.clock()
        if now < self._next:
            return
        self._next = now + self.period
        snap = self._build(loop, a)
        with self._lock:
            self._last = snap

    def planned_at(self, t: float) -> NDArray[np.float64]:
        """Every vehicle's planned position (N, 3) at mission time ``t`` (s), mission frame, from the
        samples kept every :data:`PLANNED_STEP` s (the start before them, the goal after)."""
        g = self._grid
        i = int(np.clip(np.searchsorted(g, t), 1, len(g) - 1))
        w = float(np.clip((t - g[i - 1]) / (g[i] - g[i - 1]), 0.0, 1.0))
        return np.asarray(self._planned[:, i - 1] * (1.0 - w) + self._planned[:, i] * w, np.float64)

    def _build(self, loop: FlightLoop, a: Assessment) -> dict[str, Any]:
        s = loop.s
        fixed = s.clock.fixed
        t = float(a.t) if fixed else self._last["t"]
        planned = self.planned_at(t if fixed else -math.inf)
        shown = np.round(xyz_array(self.frame, planned), 3).tolist()
        vehicles = []
        for k, vid in enumerate(self.ids):
            latest = s.telemetry[vid].latest if vid in s.telemetry else None
            link = s.links.get(vid)
            error = self._errors.pop(vid, None)
            v: dict[str, Any] = {
                "id": vid, "planned": shown[k],
                "reported": _xyz(self.frame, latest.pos) if latest is not None else None,
                "phase": s.phase, "mode": None, "armed": None,
                "tracking_error": round(error, 3) if error is not None else None,
            }
            if link is not None:
                v.update(mode=link.state.mode, armed=bool(link.state.armed),
                         link_age=_finite(link.rx_age() * s.opts.speedup, 2), battery=link.state.battery_remaining,
                         bytes_per_s=_link_rate(link.port.traffic))
            vehicles.append(v)
        sep = a.min_sep
        return {
            "t": round(t, 3), "vehicles": vehicles,
            "min_separation": {"value": round(sep[0], 3), "pair": list(sep[1])} if sep is not None else None,
            "planned_min_separation": min_separation(self.ids, planned),
        }


def _link_rate(traffic: Traffic) -> int:
    """B/s both ways over the last closed window of the vehicle's link (shared links: the whole link's)."""
    now = time.monotonic()
    return round(traffic.up.recent(now) + traffic.down.recent(now))
