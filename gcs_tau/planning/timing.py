"""The timing pre-check: is ``arrival_time`` long enough for every route within the limits?

:func:`segment_min_time` is the shortest rest-to-rest duration of a segment within the
per-axis limits of Eq. 14 (the planner also uses it to split the arrival time over the
legs of a route and to bound the delays). :func:`pass_min_time` is a lower bound of the
time of any motion through a route that passes its via points within a tolerance.
:func:`route_min_times` gives, per vehicle, the bound for its ``via_mode``;
:func:`precheck_timing` refuses a mission whose ``arrival_time`` is shorter than some
vehicle's bound, and :func:`arrival_bound` is the largest of them (where
``arrival_time: auto`` starts its search).
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core import tau
from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import Mission, law_of
from gcs_tau.planning.cost import PeakTable
from gcs_tau.planning.tuning import Tuning, k_bounds

Array = NDArray[np.float64]


def segment_min_time(delta: Array, limits_v: float, limits_a: float, table: PeakTable, *, straight: bool) -> Array:
    """Shortest duration (s) of rest-to-rest segments ``delta`` ``(..., 3)`` within the limits.

    Per axis the duration needed with coefficient k is ``max(|d| pv(k)/vmax,
    sqrt(|d| pa(k)/amax))``; with ``straight`` the same k serves every axis (minimised
    jointly), otherwise each axis takes its best k.
    """
    d = np.abs(np.asarray(delta, dtype=float))[..., None, :]  # (..., 1, 3)
    pv = table.pv[:, None]
    pa = table.pa[:, None]
    need = np.maximum(d * pv / limits_v, np.sqrt(d * pa / limits_a))  # (..., G, 3)
    if straight:
        return need.max(axis=-1).min(axis=-1)
    return need.min(axis=-2).max(axis=-1)


def rest_to_rest_time(distance: Array, vmax: float, amax: float) -> Array:
    """Shortest time (s) to move ``distance`` (m, >= 0, any shape) from rest to rest with
    ``|v| <= vmax`` and ``|a| <= amax`` on one axis (bang-bang, with a cruise at ``vmax``
    when ``distance >= vmax^2 / amax``)."""
    d = np.maximum(np.asarray(distance, dtype=float), 0.0)
    return np.where(d >= vmax * vmax / amax, d / vmax + vmax / amax, 2.0 * np.sqrt(d / amax))


def pass_min_time(route: Array, vmax: float, amax: float, tolerance: float) -> float:
    """A lower bound (s) of the duration of *any* motion from rest at ``route[0]`` to rest at
    ``route[-1]`` that passes within ``tolerance`` (m) of every via point ``route[1:-1]`` in
    order, within the per-axis limits.

    Per axis, the route's legs are grouped into maximal monotone runs; where a run ends
    at a via point the axis turns back, so its velocity is 0 at a coordinate within
    ``tolerance`` of the via point's. Each run is therefore at least a rest-to-rest motion
    of its length less ``tolerance`` at each via-point end (:func:`rest_to_rest_time`),
    and the axis needs at least the sum over its runs; the bound is the slowest axis.
    ``route`` ``(m+1, 3)`` (m).
    """
    pts = np.asarray(route, dtype=float)
    last = len(pts) - 1
    need = 0.0
    for axis in range(3):
        x = pts[:, axis]
        ends = [0]
        direction = 0.0
        for j in range(1, last + 1):
            step = np.sign(x[j] - x[j - 1])
            if step != 0.0 and direction != 0.0 and step != direction:
                ends.append(j - 1)
            if step != 0.0:
                direction = step
        ends.append(last)
        total = 0.0
        for a, b in itertools.pairwise(ends):
            slack = tolerance * ((a != 0) + (b != last))
            total += float(rest_to_rest_time(abs(x[b] - x[a]) - slack, vmax, amax))
        need = max(need, total)
    return need


def route_min_times(mission: Mission, strategy: str, tuning: Tuning | None = None) -> list[tuple[float, Array]]:
    """Per vehicle: the timing bound of its route (s) and, for ``stop`` vehicles, the fastest
    time of each leg (``(m,)``; empty for ``pass`` vehicles).

    ``stop``: the sum of its legs' fastest admissible rest-to-rest tau motions (the law's
    exact peak factors; the same k on every axis for ``oaat``). ``pass``: :func:`pass_min_time`.
    """
    tuning = tuning or Tuning()
    law = law_of(strategy)
    table = _exact_table(law, tuning)
    lim = mission.limits
    out = []
    for v in mission.vehicles:
        if v.via_mode == "pass":
            out.append((pass_min_time(v.route, lim.vmax, lim.amax, mission.via_tolerance), np.zeros(0)))
            continue
        tmin = segment_min_time(np.diff(v.route, axis=0), lim.vmax, lim.amax, table, straight=strategy == "oaat")
        out.append((float(tmin.sum()), tmin))
    return out


def arrival_bound(mission: Mission, strategy: str, tuning: Tuning | None = None) -> float:
    """The shortest arrival time (s) that :func:`precheck_timing` lets through: the largest route bound."""
    return max(b for b, _ in route_min_times(mission, strategy, tuning))


def _exact_table(law: str, tuning: Tuning) -> PeakTable:
    return _sampled_table(law, *k_bounds(law, tuning))


@lru_cache(maxsize=16)
def _sampled_table(law: str, lo: float, hi: float) -> PeakTable:
    """The sampled peak factors of ``law`` on 1025 k in ``[lo, hi]`` (cached: a campaign plans many missions)."""
    k = np.linspace(lo, hi, 1025)
    pv, pa = tau.peak_factors_sampled(law, k)  # never above the exact peaks: a lower bound of the time
    return PeakTable(law, k, pv, pa)


def precheck_timing(mission: Mission, strategy: str, tuning: Tuning | None = None) -> None:
    """Raise ``InputError`` if ``arrival_time`` is too short for some vehicle's route.

    The bound (:func:`route_min_times`) for a ``stop`` vehicle is the fastest admissible
    trajectory of the strategy's law on every route segment (the vehicle stops at each
    via point): per axis for the tau laws, on the straight line for ``oaat``; for a
    ``pass`` vehicle, the fastest motion of any kind through its route (:func:`pass_min_time`).
    """
    law = law_of(strategy)
    problems = []
    for i, (v, (need, tmin)) in enumerate(zip(mission.vehicles, route_min_times(mission, strategy, tuning), strict=True)):
        if need <= mission.arrival_time * (1.0 + 1e-9):
            continue
        lim = f"within vmax={mission.limits.vmax:g} m/s, amax={mission.limits.amax:g} m/s^2"
        if v.via_mode == "pass":
            problems.append(
                f"vehicles[{i}] ({v.id!r}): arrival_time {mission.arrival_time:g} s is too short; even the fastest "
                f"motion through its route (passing its via points within {mission.via_tolerance:g} m) needs "
                f"{need:.3g} s {lim}"
            )
            continue
        worst = int(np.argmax(tmin))
        names = ["start"] + [f"via[{j}]" for j in range(len(v.via))] + ["goal"]
        problems.append(
            f"vehicles[{i}] ({v.id!r}): arrival_time {mission.arrival_time:g} s is too short; even the fastest "
            f"{'straight ' if strategy == 'oaat' else ''}{law} trajectory through its route needs {need:.3g} s "
            f"{lim} (longest leg {names[worst]} -> {names[worst + 1]}: {tmin[worst]:.3g} s)"
        )
    if problems:
        raise InputError("arrival_time: " + ("\n  ".join(["", *problems]) if len(problems) > 1 else problems[0]))
