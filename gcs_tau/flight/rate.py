"""The setpoint rate a plan needs (pure): the lowest rate at which what the autopilot does between two
setpoints keeps its vehicle well inside the mission's tracking tolerance (issue 25 item 4).

What each autopilot does between two SET_POSITION_TARGET_LOCAL_NED (position, velocity, acceleration):

- **ArduCopter 4.6 GUIDED** moves the last target on with its velocity and acceleration every loop
  (``ModeGuided::posvelaccel_control_run`` -> ``AC_PosControl::input_pos_vel_accel_NE_cm`` ->
  ``update_pos_vel_accel``): after ``tau`` s it aims at ``p + v tau + a tau^2 / 2``, so it is off the plan
  by about ``max|jerk| tau^3 / 6``.
- **PX4 1.15 OFFBOARD** holds the position setpoint, its velocity fed forward: the velocity command is
  ``v_ff + K (p_held - p)``, so the vehicle follows the held staircase of positions, which lags the plan
  by ``|p(t + tau) - p(t)|``; the velocity term moves it on, the position term pulls it back: in steady
  flight it settles on the staircase's mean lag, about ``|v| dt / 2`` (measured on PX4 1.15 SIH: RMS
  0.39 m at 20 Hz, 0.60 m at 5 Hz on one crossing at ~4 m/s, docs/benchmarks.md).
- **The monitor** extrapolates a position report with its velocity (:func:`gcs_tau.flight.monitor.predicted`):
  off by ``|p(t + tau) - p(t) - v tau|`` (about ``max|a| tau^2 / 2``) until the next report
  (:func:`gcs_tau.flight.streamrates.position_rate`).

:func:`autopilot_error` evaluates these on the plan's trajectories (every tick of the grid,
:data:`SUBSTEPS` points of each period, vectorised), steps of the acceleration (a tau-G start, a joint)
included. **The rule** (:func:`choose_rate`): the lowest rate of :data:`LADDER_HZ`, at or above
every autopilot's ``min_setpoint_hz``, at which that error stays within :data:`ERROR_SHARE` (20 %) of
the mission's tracking tolerance for every vehicle; the top of the ladder when none does.

The fleet streams on one tick grid (one clock, :class:`gcs_tau.flight.table.TickGrid`), so it gets
one rate: the highest any of its vehicles needs. A vehicle whose autopilot is not known before
connecting counts as the one of :data:`gcs_tau.mavlink.autopilots.AUTOPILOTS` that needs the most.
Times in mission (vehicle) seconds, distances in metres of the mission frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.mavlink.autopilots import AUTOPILOTS, AutopilotType

Array = NDArray[np.float64]

LADDER_HZ: tuple[float, ...] = (4.0, 5.0, 10.0, 20.0)
"""Setpoint rates (Hz) the choice picks from; 20 Hz, gcs-tau's rate before the choice, is the top."""
ERROR_SHARE = 0.2
"""The between-setpoint error may use this share of the tracking tolerance (the rest is the vehicle's own)."""
SUBSTEPS = 9
"""Points of each setpoint period at which the error is evaluated (both ends included)."""


def _over_periods(tr: Trajectory, rate_hz: float) -> tuple[Array, tuple[Array, Array, Array], Array]:
    """``tau`` (:data:`SUBSTEPS` offsets over one period, s), the state ``(p, v, a)`` of ``tr`` at each tick
    ``k / rate_hz`` (``(K, 3)`` each) and its position ``tau`` later (``(K, SUBSTEPS, 3)``, m)."""
    period = 1.0 / float(rate_hz)
    tau = np.linspace(0.0, period, SUBSTEPS)
    ticks = np.arange(0.0, float(tr.t_end) + period, period)
    p0, v0, a0 = tr.state(ticks)
    later = tr.state((ticks[:, None] + tau[None, :]).ravel())[0].reshape(len(ticks), len(tau), 3)
    return tau, (p0, v0, a0), later


def between_setpoints_error(trajectories: Sequence[Trajectory], rate_hz: float, extrapolates: bool) -> float:
    """The largest distance (m) between the plan and what is aimed at between two setpoints (or reports)
    sent at ``rate_hz`` on the mission's tick grid (ticks at ``k / rate_hz`` s), over ``trajectories``:
    ``extrapolates`` the target moved on with the last velocity and acceleration (ArduCopter), else
    the position moved on with the last velocity alone (the monitor's extrapolation of a report)."""
    worst = 0.0
    for tr in trajectories:
        tau, (p0, v0, a0), later = _over_periods(tr, rate_hz)
        aimed = p0[:, None, :] + v0[:, None, :] * tau[None, :, None]
        if extrapolates:
            aimed = aimed + 0.5 * a0[:, None, :] * (tau * tau)[None, :, None]
        worst = max(worst, float(np.linalg.norm(later - aimed, axis=-1).max()))
    return worst


@dataclass(frozen=True)
class RateChoice:
    """The fleet's setpoint rate: ``rate_hz``; ``source`` ``plan`` (chosen here) or ``--rate`` (given);
    ``error_m`` the between-setpoint error at that rate (m, the worst autopilot of the fleet), ``limit_m``
    what the rule allows (m); ``decided_by`` the autopilot whose need set it; ``floor_hz`` its lowest rate."""

    rate_hz: float
    source: str
    error_m: float
    limit_m: float
    decided_by: str
    floor_hz: float

    def reason(self) -> str:
        """One line for the pre-flight output."""
        if self.source != "plan":
            return f"setpoints at {self.rate_hz:g} Hz (--rate); between setpoints {self.decided_by} is off the plan by up to {self.error_m:.3f} m"
        fits = self.error_m <= self.limit_m
        why = (f"the lowest rate at which {self.decided_by} stays within {self.error_m:.3f} m of the plan between setpoints "
               f"(<= {ERROR_SHARE:.0%} of the tracking tolerance: {self.limit_m:.3f} m; {self.decided_by} needs >= {self.floor_hz:g} Hz)")
        if not fits:
            why = f"the highest rate: even there {self.decided_by} is off the plan by {self.error_m:.3f} m between setpoints (> {self.limit_m:.3f} m)"
        return f"setpoints at {self.rate_hz:g} Hz, {why}; --rate to override"

    def record(self) -> dict[str, Any]:
        """JSON-ready (summary.json options)."""
        return {"rate_hz": self.rate_hz, "source": self.source, "error_m": round(self.error_m, 4), "limit_m": round(self.limit_m, 4),
                "decided_by": self.decided_by, "floor_hz": self.floor_hz}


def fleet_autopilots(autopilots: Mapping[str, AutopilotType | None]) -> list[AutopilotType]:
    """The distinct autopilots of a fleet ``{vehicle: autopilot or None}``; an unknown one stands for every autopilot."""
    known = {ap.name: ap for ap in autopilots.values() if ap is not None}
    if any(ap is None for ap in autopilots.values()) or not known:
        known.update({ap.name: ap for ap in AUTOPILOTS.values()})
    return [known[n] for n in sorted(known)]


def held_setpoint_lag(trajectories: Sequence[Trajectory], rate_hz: float) -> float:
    """The largest mean lag (m) of a held position setpoint over one period, over ``trajectories``: the
    mean over the period of ``|p(t_k + tau) - p(t_k)|``, the largest over the ticks ``t_k = k / rate_hz``
    (about ``max|v| / (2 rate_hz)``): where an autopilot that holds the position (PX4) settles."""
    worst = 0.0
    for tr in trajectories:
        _, (p0, _, _), later = _over_periods(tr, rate_hz)
        worst = max(worst, float(np.linalg.norm(later - p0[:, None, :], axis=-1).mean(axis=1).max()))
    return worst


def autopilot_error(trajectories: Sequence[Trajectory], rate_hz: float, ap: AutopilotType) -> float:
    """How far (m) ``ap`` is off the plan between setpoints at ``rate_hz``: :func:`between_setpoints_error`
    of an autopilot that extrapolates, else :func:`held_setpoint_lag`."""
    if ap.extrapolates_setpoints:
        return between_setpoints_error(trajectories, rate_hz, extrapolates=True)
    return held_setpoint_lag(trajectories, rate_hz)


def _need(trajectories: Sequence[Trajectory], ap: AutopilotType, limit: float) -> tuple[float, float]:
    """(rate Hz, error m) ``ap`` needs: the lowest ladder rate at or above its floor within ``limit``."""
    rates = [r for r in LADDER_HZ if r >= ap.min_setpoint_hz] or [LADDER_HZ[-1]]
    err = 0.0
    for r in rates:
        err = autopilot_error(trajectories, r, ap)
        if err <= limit:
            return r, err
    return rates[-1], err


def choose_rate(trajectories: Sequence[Trajectory], tolerance: float, autopilots: Mapping[str, AutopilotType | None],
                given: float | None = None) -> RateChoice:
    """The fleet's setpoint rate for ``trajectories`` (mission frame) and tracking ``tolerance`` (m):
    ``given`` (``--rate``) when not None, else the rule of this module over the fleet's ``autopilots``
    (``{vehicle: autopilot or None when not known yet}``)."""
    limit = ERROR_SHARE * float(tolerance)
    aps = fleet_autopilots(autopilots)
    if given is not None:
        errs = {ap.label: autopilot_error(trajectories, given, ap) for ap in aps}
        label = max(errs, key=lambda k: errs[k])
        floor = next(ap.min_setpoint_hz for ap in aps if ap.label == label)
        return RateChoice(float(given), "--rate", errs[label], limit, label, floor)
    needs = {ap.label: (*_need(trajectories, ap, limit), ap.min_setpoint_hz) for ap in aps}
    label = max(needs, key=lambda k: (needs[k][0], needs[k][1]))
    rate, err, floor = needs[label]
    return RateChoice(rate, "plan", err, limit, label, floor)
