"""The timing pre-check: is ``arrival_time`` long enough for every route within the limits?

:func:`segment_min_time` is the shortest rest-to-rest duration of a segment within the
per-axis limits of Eq. 14 (the planner also uses it to split the arrival time over the
legs of a route and to bound the delays); :func:`precheck_timing` refuses a mission whose
``arrival_time`` is shorter than the fastest admissible trajectory of some route.
"""

from __future__ import annotations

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


def _exact_table(law: str, tuning: Tuning) -> PeakTable:
    lo, hi = k_bounds(law, tuning)
    k = np.linspace(lo, hi, 1025)
    pv, pa = tau.peak_factors_sampled(law, k)  # never above the exact peaks: a lower bound of the time
    return PeakTable(law, k, pv, pa)


def precheck_timing(mission: Mission, strategy: str, tuning: Tuning | None = None) -> None:
    """Raise ``InputError`` if ``arrival_time`` is too short for some vehicle's route.

    The bound is the fastest admissible trajectory of the strategy's law on every route
    segment (the vehicle stops at each via point): per axis for the tau laws, on the
    straight line for ``oaat``.
    """
    tuning = tuning or Tuning()
    law = law_of(strategy)
    table = _exact_table(law, tuning)
    problems = []
    for i, v in enumerate(mission.vehicles):
        route = v.route
        tmin = segment_min_time(
            np.diff(route, axis=0), mission.limits.vmax, mission.limits.amax, table, straight=strategy == "oaat"
        )
        need = float(tmin.sum())
        if need > mission.arrival_time * (1.0 + 1e-9):
            worst = int(np.argmax(tmin))
            names = ["start"] + [f"via[{j}]" for j in range(len(v.via))] + ["goal"]
            problems.append(
                f"vehicles[{i}] ({v.id!r}): arrival_time {mission.arrival_time:g} s is too short; even the fastest "
                f"{'straight ' if strategy == 'oaat' else ''}{law} trajectory through its route needs {need:.3g} s "
                f"within vmax={mission.limits.vmax:g} m/s, amax={mission.limits.amax:g} m/s^2 "
                f"(longest leg {names[worst]} -> {names[worst + 1]}: {tmin[worst]:.3g} s)"
            )
    if problems:
        raise InputError("arrival_time: " + ("\n  ".join(["", *problems]) if len(problems) > 1 else problems[0]))
