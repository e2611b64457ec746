"""A flight log replayed as a :class:`~gcs_tau.view.state.ViewState` (``gcs-tau view LOGDIR``).

:class:`LogReplay` reads the log once and answers "what did the fleet look like at mission
time t" (pure after loading): each vehicle's planned position, its last reported position
at or before t (``track/<id>.csv``) with its mode and armed state, its tracking error
(during the mission), its phase from the events, the fleet's minimum separation, the
events so far and the abort reason once the abort happened. :class:`ReplaySource` moves t
with a clock at ``speed`` times the mission clock, from the first telemetry to the last,
and holds the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.flight.log import PLAN, SUMMARY, Track, read_events, read_summary, read_track
from gcs_tau.flight.logfolder import mission_clock
from gcs_tau.planning.planfile import Plan, load_plan
from gcs_tau.plot.style import xyz_array
from gcs_tau.view.state import min_separation, plan_layout, planned_positions

Array = NDArray[np.float64]

EVENTS_SHOWN = 40
"""The most recent events a snapshot carries."""

PHASES: dict[str, str] = {
    "start": "connecting", "all ready": "pre-flight checks", "checks passed": "arming", "armed": "climbing",
    "holding start": "holding start", "mission start": "mission", "mission complete": "mission complete",
    "end action": "end action", "landed": "landed", "abort": "aborted", "refused": "refused", "log closed": "ended",
}
"""Event name -> the phase it begins (fleet-wide events for every vehicle, a vehicle's own for it)."""

_QUIET = {"t", "mission_time", "vehicle", "event", "options", "sim", "targets", "home", "ekf_origin", "version"}


@dataclass(frozen=True)
class _Event:
    t: float | None  # mission time, s (None when the flight never reached its epoch)
    vehicle: str | None
    name: str
    text: str


def event_text(ev: Mapping[str, Any], t: float | None) -> str:
    """One line of the event log shown by the view: mission time, who, the event and its plain details."""
    detail = ", ".join(f"{k}={v}" for k, v in ev.items() if k not in _QUIET and not isinstance(v, (dict, list)))
    when = f"{t:+8.2f} s" if t is not None else "       - "
    return f"{when}  {ev.get('vehicle') or 'fleet'}: {ev.get('event')}" + (f" ({detail})" if detail else "")


class LogReplay:
    """A flight log folder, read once, asked for the fleet at any mission time (:meth:`state_at`)."""

    def __init__(self, logdir: str | Path) -> None:
        root = Path(logdir)
        if not (root / PLAN).is_file():
            raise InputError(f"{logdir}: not a flight log folder (no {PLAN}; see gcs-tau fly --log)")
        self.plan: Plan = load_plan(root / PLAN)
        self.summary: dict[str, Any] = read_summary(root) if (root / SUMMARY).exists() else {}
        events = read_events(root)
        clock = mission_clock(events, self.summary)
        self.ids = list(self.plan.trajectories)
        self.tracks: dict[str, Track] = {}
        for vid in self.ids:
            p = root / "track" / f"{vid}.csv"
            if p.exists():
                tr = read_track(p)
                if len(tr.t):
                    self.tracks[vid] = tr
        self.events = [self._event(ev, clock) for ev in events]
        starts = [float(tr.t[0]) for tr in self.tracks.values()]
        ends = [float(tr.t[-1]) for tr in self.tracks.values()]
        t_plan = float(self.plan.mission.arrival_time)
        self.t_span = (min([*starts, 0.0]), max(ends) if ends else t_plan)
        self.frame = self.plan.mission.frame
        self.t_end = max([t_plan] + [tr.t_end for tr in self.plan.trajectories.values()])

    @staticmethod
    def _event(ev: Mapping[str, Any], clock: tuple[float, float] | None) -> _Event:
        t: float | None = None
        unix = ev.get("t")
        if clock is not None and isinstance(unix, (int, float)) and math.isfinite(unix):
            t = (float(unix) - clock[0]) * clock[1]
        elif isinstance(ev.get("mission_time"), (int, float)):
            t = float(ev["mission_time"])
        vehicle = ev.get("vehicle") if isinstance(ev.get("vehicle"), str) else None
        return _Event(t, vehicle, str(ev.get("event")), event_text(ev, t))

    def layout(self) -> dict[str, Any]:
        """The view's :meth:`~gcs_tau.view.state.ViewState.layout` of this log."""
        limit = self.summary.get("tracking_limit")
        return plan_layout(self.plan, f"replay of the flight of {self.plan.mission.name}", self.t_span,
                           {"source": "replay", "tracking_limit": limit if isinstance(limit, (int, float)) else None})

    def _happened(self, t: float) -> list[_Event]:
        """Events up to mission time ``t`` (all of them when the log has no mission clock)."""
        return [e for e in self.events if e.t is None or e.t <= t]

    def state_at(self, t: float) -> dict[str, Any]:
        """The fleet at mission time ``t`` (s), as :meth:`~gcs_tau.view.state.ViewState.snapshot`."""
        planned = planned_positions(self.plan, t)
        reported = np.full((len(self.ids), 3), np.nan)
        happened = self._happened(t)
        fleet_phase = "-"
        own: dict[str, str] = {}
        for e in happened:
            phase = PHASES.get(e.name)
            if phase is None:
                continue
            if e.vehicle is None:
                fleet_phase, own = phase, {}
            else:
                own[e.vehicle] = phase
        vehicles = []
        for k, vid in enumerate(self.ids):
            tr = self.tracks.get(vid)
            mode: str | None = None
            armed: bool | None = None
            if tr is not None:
                i = int(np.searchsorted(tr.t, t, side="right")) - 1
                if i >= 0:
                    reported[k] = tr.pos[i]
                    mode = tr.mode[i] if i < len(tr.mode) else None
                    armed = bool(tr.armed[i]) if tr.armed is not None and i < len(tr.armed) else None
            error = None
            if np.isfinite(reported[k]).all() and 0.0 <= t <= self.t_end:
                error = round(float(np.linalg.norm(reported[k] - planned[k])), 3)
            rep = reported[k]
            vehicles.append({
                "id": vid,
                "planned": np.round(xyz_array(self.frame, planned[k]), 3).tolist(),
                "reported": np.round(xyz_array(self.frame, rep), 3).tolist() if np.isfinite(rep).all() else None,
                "phase": own.get(vid, fleet_phase), "mode": mode, "armed": armed, "tracking_error": error,
            })
        aborts = [e for e in happened if e.name == "abort"]
        reason = None
        if aborts:
            reason = str(self.summary.get("abort_reason") or aborts[-1].text)
        status = str(self.summary.get("status", "-")) if t >= self.t_span[1] else ("aborted" if aborts else "replaying")
        return {
            "t": round(float(t), 3),
            "vehicles": vehicles,
            "min_separation": min_separation(self.ids, reported),
            "planned_min_separation": min_separation(self.ids, planned),
            "events": [e.text for e in happened[-EVENTS_SHOWN:]],
            "abort_reason": reason,
            "status": status,
        }


class ReplaySource:
    """A :class:`LogReplay` played at ``speed`` x the mission clock from mission time ``start`` (s; default
    its first telemetry, and never before it), holding the end (a :class:`~gcs_tau.view.state.ViewState`).
    ``clock`` (s, monotonic) is injectable for tests."""

    def __init__(self, replay: LogReplay, speed: float = 1.0, start: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise InputError(f"--speed: expected a positive number, got {speed:g}")
        t0, t1 = replay.t_span
        if start is not None and not (math.isfinite(start) and start <= t1):
            raise InputError(f"--start: expected a mission time up to the log's last telemetry {t1:.2f} s, got {start:g}")
        self.replay, self.speed, self.clock = replay, float(speed), clock
        self.t_start = t0 if start is None else max(t0, float(start))
        self.started = clock()

    def now(self) -> float:
        """The replayed mission time (s)."""
        return min(self.replay.t_span[1], self.t_start + (self.clock() - self.started) * self.speed)

    def layout(self) -> dict[str, Any]:
        return {**self.replay.layout(), "speed": self.speed}

    def snapshot(self) -> dict[str, Any]:
        return self.replay.state_at(self.now())
