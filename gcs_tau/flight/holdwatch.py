"""Will the hold before the synchronised start pass? (pure)

Before the start every vehicle must hold within the hold limit (m) of its start for ``settle`` s, all
at once. :class:`HoldWatch` is fed each vehicle's hold error (m, its distance from its start) over
vehicle time (s) from the moment it follows setpoints at its start, and calls a vehicle that will not
pass (:func:`will_not_pass`) as soon as its figures show it, instead of waiting for the climb's timeout.
A vehicle is called when, over the last :data:`HOLD_WINDOW` s, after :data:`CONVERGE_GRACE` s of
converging, all of these hold:

- it was outside the limit at least :data:`OUTSIDE_SHARE` of the window (its errors' 25 % quantile
  is above the limit), and is outside now;
- it never stayed within the limit for ``settle`` s (it could not have passed in the window);
- the trend of its error (least squares over the window) is still above the limit
  :data:`TREND_HORIZON` s ahead (a vehicle still converging is left to converge).

A PX4 SIH with PX4's default estimator (position wander 0.3-0.5 m RMS, 5 s correlation) is called
against a 0.125 m limit; one tuned with ``gcs-tau tune --profile px4-sih``, holding at 0.08-0.10 m RMS, is
not: it is within the limit most of the time, for seconds at a time. On synthetic Gauss-Markov wanders
(``tests/test_holdwatch.py``, three vehicles, 0.125 m limit): PX4's default wander is called 10-14 s after
following, every time; a tuned one at 0.08 m RMS is never called and passes.
:func:`cannot_hold_reason` and :func:`timeout_reason` are the abort reasons, in the user's words.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

HOLD_WINDOW = 8.0
"""Vehicle s of hold error judged (the latest ones)."""
OUTSIDE_SHARE = 0.75
"""Share of the window a vehicle must have been outside the limit to be called."""
CONVERGE_GRACE = 4.0
"""Vehicle s after a vehicle starts following setpoints at its start before its window begins (the climb's end settling)."""
TREND_HORIZON = 3.0
"""Vehicle s ahead the error's trend must still be above the limit for the vehicle to be called."""
MIN_SAMPLES = 10
"""Fewest hold-error samples in the window for a verdict (a silent link is the monitor's to judge)."""


@dataclass(frozen=True)
class HoldFigures:
    """One vehicle's hold over a window of ``span`` vehicle s: the ``median`` and ``minimum`` error (m),
    the longest time it stayed within the limit (``longest_within``, s)."""

    vehicle: str
    median: float
    minimum: float
    span: float
    longest_within: float


def longest_within(t: np.ndarray, e: np.ndarray, limit: float) -> float:
    """The longest time (s) the samples ``e`` (m) at times ``t`` (s) stayed within ``limit`` in a row
    (from the first sample within to the last one of the run, as the hold is timed)."""
    inside = e <= limit
    best, start = 0.0, None
    for k in range(len(t)):
        if inside[k]:
            start = t[k] if start is None else start
            best = max(best, float(t[k] - start))
        else:
            start = None
    return best


def hold_figures(vehicle: str, t: np.ndarray, e: np.ndarray, limit: float) -> HoldFigures:
    """:class:`HoldFigures` of the samples ``e`` (m) at vehicle times ``t`` (s), both (n,), n >= 1."""
    return HoldFigures(vehicle, float(np.median(e)), float(e.min()), float(t[-1] - t[0]), longest_within(t, e, limit))


def will_not_pass(t: Sequence[float] | np.ndarray, e: Sequence[float] | np.ndarray, now: float, limit: float, settle: float,
                  *, window: float = HOLD_WINDOW, grace: float = CONVERGE_GRACE, horizon: float = TREND_HORIZON) -> bool:
    """Whether a vehicle's hold errors ``e`` (m) at vehicle times ``t`` (s, ascending, the first when it began
    following setpoints at its start) show at ``now`` that it will not hold within ``limit`` (m) for ``settle`` s
    (the module's rules)."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    if len(t) == 0 or now - t[0] < grace + window:
        return False
    sel = t >= now - window
    tw, ew = t[sel], e[sel]
    if len(tw) < MIN_SAMPLES or ew[-1] <= limit or np.quantile(ew, 1.0 - OUTSIDE_SHARE) <= limit:
        return False
    if longest_within(tw, ew, limit) >= settle:
        return False
    slope, level = np.polyfit(tw - now, ew, 1)
    return bool(level + slope * horizon > limit)


class HoldWatch:
    """The hold errors of a flight's vehicles since each began following setpoints at its start, and the
    verdict on them (:func:`will_not_pass`) against ``limit`` (m) held for ``settle`` s."""

    def __init__(self, limit: float, settle: float) -> None:
        self.limit = float(limit)
        self.settle = float(settle)
        self._t: dict[str, list[float]] = {}
        self._e: dict[str, list[float]] = {}

    def add(self, vehicle: str, t: float, error: float) -> None:
        """One hold error (m) of ``vehicle`` at vehicle time ``t`` (s, not before its last)."""
        self._t.setdefault(vehicle, []).append(float(t))
        self._e.setdefault(vehicle, []).append(float(error))

    def following(self) -> list[str]:
        """The vehicles with hold errors, in the order they began."""
        return list(self._t)

    def failing(self, now: float) -> list[HoldFigures]:
        """The figures over the last :data:`HOLD_WINDOW` s of every vehicle that will not pass (none: [])."""
        return [self.figures(v, now) for v in self._t if will_not_pass(self._t[v], self._e[v], now, self.limit, self.settle)]

    def figures(self, vehicle: str, now: float) -> HoldFigures:
        """``vehicle``'s figures over the last :data:`HOLD_WINDOW` s (all its samples when fewer)."""
        t, e = np.asarray(self._t[vehicle]), np.asarray(self._e[vehicle])
        sel = t >= now - HOLD_WINDOW
        if not sel.any():
            sel = np.ones(len(t), bool)
        return hold_figures(vehicle, t[sel], e[sel], self.limit)

    def outside(self, now: float, but: Sequence[str] = (), *, mostly: bool = False) -> list[HoldFigures]:
        """The figures of the vehicles (other than ``but``) whose latest hold error is outside the limit
        (``mostly``: and their median over the last :data:`HOLD_WINDOW` s)."""
        out = [self.figures(v, now) for v in self._t if v not in but and not self.holding(v)]
        return [f for f in out if f.median > self.limit] if mostly else out

    def holding(self, vehicle: str) -> bool:
        """Whether ``vehicle``'s latest hold error is within the limit."""
        e = self._e.get(vehicle, [])
        return len(e) > 0 and e[-1] <= self.limit


def limit_origin(*, max_tracking_error: float | None, tracking_tolerance: float) -> str:
    """Where the hold limit comes from, in the user's words (:class:`gcs_tau.flight.options.FlightLimits`)."""
    if max_tracking_error is not None:
        return f"half --max-tracking-error {max_tracking_error:g} m"
    return f"half the mission's tracking_tolerance {tracking_tolerance:g} m"


def remedies(origin: str, tunable: Mapping[str, Sequence[str]]) -> str:
    """What to do about vehicles that cannot hold within the limit of ``origin`` (:func:`limit_origin`);
    ``tunable``: ``gcs-tau tune`` profile name -> those of them it helps (their autopilot's ``hold_profile``)."""
    from gcs_tau.flight.vehicle_setup import PROFILES

    out = []
    for name, vehicles in tunable.items():
        if vehicles:
            note = PROFILES[name].hold_note
            what, _, why = note.partition(": ")
            out.append(f"run `gcs-tau tune --profile {name}` on {what or 'the vehicles'} ({', '.join(vehicles)})"
                       + (f": {why}" if why else ""))
    if "--max-tracking-error" in origin:
        out.append("fly with a larger --max-tracking-error (the hold limit is half of it), within the mission's tracking_tolerance")
    else:
        out.append("give the mission a larger tracking_tolerance (the hold limit is half of it) and a PAZ large enough for it "
                   "(the plan keeps every pair safe_distance + 2 x tracking_tolerance apart)")
    return "; or ".join(out)


def among(tunable: Mapping[str, Sequence[str]], vehicles: set[str]) -> dict[str, list[str]]:
    """``tunable`` (profile -> vehicles) kept to ``vehicles``."""
    return {name: [v for v in vs if v in vehicles] for name, vs in tunable.items()}


def _figures_text(figures: Sequence[HoldFigures], limit: float) -> str:
    """``uav2 0.80 m (median; at best 0.48 m, never within the limit), uav1 ...``."""
    return ", ".join(f"{f.vehicle} {f.median:.2f} m (median; at best {f.minimum:.2f} m" + (", never within the limit)" if f.minimum > limit else ")")
                     for f in figures)


def _span(figures: Sequence[HoldFigures]) -> str:
    return f"{max(f.span for f in figures):.0f} s"


def cannot_hold_reason(failing: Sequence[HoldFigures], limit: float, settle: float, origin: str,
                       tunable: Mapping[str, Sequence[str]],
                       others: Sequence[HoldFigures] = ()) -> str:
    """The abort reason when :meth:`HoldWatch.failing` called ``failing`` (``others``: vehicles mostly outside the limit
    too, not called yet): per vehicle the error seen, the limit and where it comes from, what to do (``tunable``: profile
    -> the vehicles among them it helps, :func:`remedies`)."""
    who = ", ".join(f.vehicle for f in failing)
    also = f"; mostly outside the limit too: {_figures_text(others, limit)}" if others else ""
    return (f"{who} cannot hold still at {'its start' if len(failing) == 1 else 'their starts'}: distance from the start over "
            f"the last {_span(failing)}: {_figures_text(failing, limit)}{also}; the hold limit is {limit:g} m ({origin}), and "
            f"every vehicle must hold within it for {settle:g} s before the start. To fly: {remedies(origin, tunable)}")


def timeout_reason(timeout: float, watch: HoldWatch, now: float, not_following: Mapping[str, str], origin: str,
                   tunable: Mapping[str, Sequence[str]]) -> str:
    """The abort reason when the climb and hold were not done within ``timeout`` (vehicle s): ``not_following``
    ``{vehicle: why}`` for those not yet following setpoints at their starts, and the hold figures of those outside the
    limit now."""
    parts = [f"{vid} {why}" for vid, why in not_following.items()]
    outside = watch.outside(now)
    if outside:
        parts.append(f"outside the hold limit at the end, distance from the start over the last {_span(outside)}: "
                     f"{_figures_text(outside, watch.limit)}")
    text = f"timeout: climb to the start points and hold there not done within {timeout:g} s"
    if parts:
        text += ": " + "; ".join(parts)
    if outside:
        text += (f"; the hold limit is {watch.limit:g} m ({origin}), held for {watch.settle:g} s. "
                 f"To fly: {remedies(origin, among(tunable, {f.vehicle for f in outside}))}")
    return text
