"""The climb's watch: each vehicle's hold error fed to :class:`gcs_tau.flight.holdwatch.HoldWatch` once it follows
setpoints at its start, and the abort as soon as one will not pass, or at the climb's timeout, explained."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gcs_tau.core.errors import FlightAborted
from gcs_tau.flight.holdwatch import HoldFigures, HoldWatch, among, cannot_hold_reason, limit_origin, timeout_reason
from gcs_tau.flight.monitor import Sample
from gcs_tau.flight.options import HOLD_SETTLE
from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import ReadyVehicle


class ClimbWatch:
    """Judges the climb of ``vehicles`` (the flight's, past the checks) on vehicle time: call :meth:`check` with the
    vehicle clock's ``now`` (s) after each look at the links; the climb's timeout (``climb_timeout``) runs from ``start``."""

    def __init__(self, s: Session, vehicles: Mapping[str, ReadyVehicle], start: float) -> None:
        self.s = s
        self.vehicles = vehicles
        self.watch = HoldWatch(s.limits.hold, HOLD_SETTLE)
        self.deadline = start + s.opts.climb_timeout
        self._seen: dict[str, Sample] = {}
        self.origin = limit_origin(max_tracking_error=s.opts.max_tracking_error, tracking_tolerance=float(s.mission.tracking_tolerance))

    def check(self, now: float) -> None:
        """Record every new hold error; ``FlightAborted`` when a vehicle will not pass or the timeout is reached."""
        for v in self.vehicles.values():
            latest = self.s.telemetry[v.id].latest
            if v.offboard and latest is not None and latest is not self._seen.get(v.id):
                self._seen[v.id] = latest
                self.watch.add(v.id, now, float(np.linalg.norm(latest.pos - v.plan.start)))
        tunable: dict[str, list[str]] = {}
        for v in self.vehicles.values():
            if v.ap.hold_profile is not None:
                tunable.setdefault(v.ap.hold_profile, []).append(v.id)
        failing = self.watch.failing(now)
        if failing:
            others = self.watch.outside(now, but=[f.vehicle for f in failing], mostly=True)
            self.s.event("hold cannot pass", figures=_record(failing), outside=_record(others), limit_m=self.watch.limit)
            raise FlightAborted(cannot_hold_reason(failing, self.watch.limit, self.watch.settle, self.origin,
                                                   among(tunable, {f.vehicle for f in (*failing, *others)}), others))
        if now >= self.deadline:
            raise FlightAborted(timeout_reason(self.s.opts.climb_timeout, self.watch, now, self._not_following(), self.origin, tunable))

    def _not_following(self) -> dict[str, str]:
        """``{vehicle: why}`` of the vehicles not following setpoints at their starts yet."""
        out = {}
        for v in self.vehicles.values():
            if v.offboard:
                continue
            p = v.link.state.position
            if not self.s.delivery.delivering(v.id):
                where = f" (at {p.alt - v.takeoff_alt:+.1f} m from it)" if p is not None else ""
                out[v.id] = f"did not reach its start altitude{where}"
            else:
                out[v.id] = f"did not take its setpoints (mode {v.link.state.mode})"
        return out


def _record(figures: list[HoldFigures]) -> dict[str, dict[str, float]]:
    """Hold figures as the event records them (m, s)."""
    return {f.vehicle: {"median_m": f.median, "min_m": f.minimum, "window_s": f.span, "longest_within_s": f.longest_within}
            for f in figures}
