"""Tracking when flown: per vehicle-flight figures from a track and its plan, and the paired table
of methods flown on the same cases (pure numpy; the flying is :mod:`gcs_tau.study.flyrun`).

Per vehicle-flight (:func:`flown_figures`; mission frame, mission clock, the mission ``[0, T]``):

- ``rms``, ``max``: RMS and largest tracking error (m), the distance from the reported position
  to where the plan is at the report's time (:func:`gcs_tau.flight.monitor.tracking_errors`,
  the measure the flight's summary and its live monitor use);
- ``rms_start``: the RMS tracking error over the first :data:`START_WINDOW` s of the mission,
  where tau-G asks for an acceleration step and tau-H for none;
- ``accel_start``: the largest per-axis |acceleration| the vehicle flew in the first
  :data:`ACCEL_START_WINDOW` s (the step tau-G asks for at once; tau-H's acceleration rises from 0,
  to its peak later), ``accel_peak`` over the mission (m/s^2): its reported velocity
  resampled at :data:`ACCEL_RATE` Hz and differenced over :data:`ACCEL_WINDOW` s (a central
  difference: a step the controller could fly at once would show as ``step / 1`` spread over the window);
- ``plan_accel_start``: the plan's own (:func:`gcs_tau.study.flyability.trajectory_flyability`);
- ``track_gap``: the longest gap between two reports in the mission (s; 0.1 s at ArduCopter's 10 Hz).
  A flight with a vehicle's gap above :data:`MAX_TRACK_GAP` was starved of CPU (the ground station
  or the simulator fell behind on a loaded machine: its vehicles then fly setpoints late or out of
  order), so its tracking is not the plan's; so was one whose ground station paused longer than that
  between two setpoints (the summary's ``setpoint_timing.gap_max_ms``): :func:`usable` leaves such flights out, and says how many.

The paired table (:func:`paired_table`) takes one record per vehicle-flight (``case``, ``vehicle``,
``method`` and the figures), averages each figure over a case's vehicles (the case is the unit:
the vehicles of one flight share its plan and its moment), and gives per method the mean over
cases with its 95 % bootstrap interval, and per pair of methods the mean paired difference with
its interval and the Wilcoxon signed-rank test on the cases both flew (:mod:`gcs_tau.study.stats`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.study import stats
from gcs_tau.study.report_stats import fmt_ci, fmt_p

Array = NDArray[np.float64]

MAX_TRACK_GAP = 0.5
"""s: the longest gap between a vehicle's reports in a flight that counts (:func:`usable`)."""
START_WINDOW = 2.0
"""s: the start of the mission over which ``rms_start`` is taken."""
ACCEL_START_WINDOW = 0.5
"""s: the start of the mission over which ``accel_start`` is taken."""
ACCEL_RATE = 20.0
"""Hz: the grid the reported velocity is resampled on."""
ACCEL_WINDOW = 0.4
"""s: the span of the central difference giving the flown acceleration."""
FIGURES: tuple[str, ...] = ("rms", "max", "rms_start", "accel_start", "accel_peak", "plan_accel_start", "within_tolerance")
"""The figures of a vehicle-flight (m, m, m, m/s^2, m/s^2, m/s^2, and 1/0: its largest tracking error within
the mission's tracking tolerance, which the caller adds)."""
LABELS: dict[str, str] = {
    "rms": "RMS tracking error (m)", "max": "max tracking error (m)",
    "rms_start": f"RMS tracking error, first {START_WINDOW:g} s (m)",
    "accel_start": f"flown peak acceleration, first {ACCEL_START_WINDOW:g} s (m/s^2)",
    "accel_peak": "flown peak acceleration (m/s^2)", "plan_accel_start": "planned initial acceleration (m/s^2)",
    "within_tolerance": "share of vehicle-flights within the mission's tracking tolerance",
}  # fmt: skip


def central_rate(t: Array, values: Array) -> tuple[Array, Array]:
    """``(times, rates (m, k))`` of reported ``values`` (n, k) at times ``t`` (n,): resampled at
    :data:`ACCEL_RATE` Hz, central differences over :data:`ACCEL_WINDOW` s (units of ``values`` per s).
    Empty arrays when the reports span less than the window."""
    t = np.asarray(t, float)
    v = np.asarray(values, float)
    v = v[:, None] if v.ndim == 1 else v
    if len(t) < 2 or t[-1] - t[0] < ACCEL_WINDOW:
        return np.zeros(0), np.zeros((0, v.shape[1]))
    grid = np.arange(t[0], t[-1], 1.0 / ACCEL_RATE)
    vg = np.stack([np.interp(grid, t, v[:, k]) for k in range(v.shape[1])], axis=-1)
    h = max(1, round(ACCEL_WINDOW * ACCEL_RATE / 2))
    rate = (vg[2 * h:] - vg[:-2 * h]) / (2 * h / ACCEL_RATE)
    return grid[h:-h], rate


def flown_acceleration(t: Array, vel: Array) -> tuple[Array, Array]:
    """``(times, accelerations (m, 3))`` of a reported velocity ``vel`` (n, 3) at times ``t`` (n,)
    (:func:`central_rate`)."""
    return central_rate(t, np.asarray(vel, float).reshape(-1, 3))


def flown_figures(t: Array, pos: Array, vel: Array, plan: Trajectory, t_end: float) -> dict[str, float]:
    """:data:`FIGURES` of one vehicle-flight (see the module docstring); ``nan`` for a figure with
    no sample in its window. ``t`` mission s, ``pos``/``vel`` (n, 3) mission frame, ``t_end`` s."""
    from gcs_tau.flight.monitor import tracking_errors
    from gcs_tau.study.flyability import trajectory_flyability

    t = np.asarray(t, float)
    pos = np.asarray(pos, float)
    sel = (t >= 0.0) & (t <= t_end)
    err = tracking_errors(t[sel], pos[sel], plan)
    start = err[t[sel] <= START_WINDOW]
    ta, acc = flown_acceleration(t, vel)
    mission = (ta >= 0.0) & (ta <= t_end)
    first = mission & (ta <= ACCEL_START_WINDOW)
    nan = math.nan
    ts = t[sel]
    return {
        "rms": float(np.sqrt(np.mean(err**2))) if err.size else nan,
        "max": float(err.max()) if err.size else nan,
        "rms_start": float(np.sqrt(np.mean(start**2))) if start.size else nan,
        "accel_start": float(np.abs(acc[first]).max()) if first.any() else nan,
        "accel_peak": float(np.abs(acc[mission]).max()) if mission.any() else nan,
        "plan_accel_start": trajectory_flyability(plan, samples=11)["accel_start"],
        "track_gap": float(np.diff(np.concatenate([[0.0], ts, [t_end]])).max()) if ts.size else nan,
    }


def usable(records: Sequence[Mapping[str, Any]]) -> tuple[list[Mapping[str, Any]], list[tuple[Any, str]]]:
    """``(kept, starved)``: the records of completed flights whose every vehicle's ``track_gap``, and
    the flight's longest pause between two setpoints (``gap_max_ms``, when given), are at most
    :data:`MAX_TRACK_GAP`, and the ``(case, method)`` of the completed flights left out."""
    bad = {(r["case"], r["method"]) for r in records
           if r.get("status") == "completed" and not (float(r.get("track_gap", math.inf)) <= MAX_TRACK_GAP
                                                      and float(r.get("gap_max_ms") or 0.0) <= 1000.0 * MAX_TRACK_GAP)}
    kept = [r for r in records if r.get("status") == "completed" and (r["case"], r["method"]) not in bad]
    return kept, sorted(bad, key=str)


@dataclass(frozen=True)
class PairRow:
    """Methods ``a`` and ``b`` on one figure: the mean of ``a - b`` over the cases both flew, with
    its 95 % bootstrap interval, and the Wilcoxon signed-rank test of the same pairs."""

    a: str
    b: str
    diff: stats.Interval
    test: stats.Paired


@dataclass(frozen=True)
class PairedTable:
    """Per figure: each method's mean over cases (``means[figure][method]``) and every pair's row."""

    methods: tuple[str, ...]
    figures: tuple[str, ...]
    means: dict[str, dict[str, stats.Interval]]
    pairs: dict[str, list[PairRow]]
    vehicle_flights: dict[str, int]
    cases: dict[str, int]


UNITS: tuple[str, ...] = ("case", "vehicle")
"""What is paired and resampled: the case (its vehicles averaged), or the vehicle-flight (``(case, vehicle)``)."""


def case_values(records: Sequence[Mapping[str, Any]], method: str, figure: str, unit: str = "case") -> dict[Any, float]:
    """``{case: mean of figure over the case's vehicle-flights}`` of ``method`` (non-finite values left
    out); with ``unit="vehicle"`` ``{(case, vehicle): figure}``."""
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {', '.join(UNITS)}, got {unit!r}")
    by: dict[Any, list[float]] = {}
    for r in records:
        v = r.get(figure)
        if r.get("method") == method and isinstance(v, (int, float)) and math.isfinite(float(v)):
            by.setdefault(r["case"] if unit == "case" else (r["case"], r["vehicle"]), []).append(float(v))
    return {c: float(np.mean(vs)) for c, vs in by.items()}


def paired_table(records: Sequence[Mapping[str, Any]], methods: Sequence[str], figures: Sequence[str] = FIGURES,
                 unit: str = "case") -> PairedTable:
    """The paired table of ``records`` (one per vehicle-flight; see the module docstring), paired and
    resampled by ``unit`` (:data:`UNITS`)."""
    means: dict[str, dict[str, stats.Interval]] = {}
    pairs: dict[str, list[PairRow]] = {}
    for f in figures:
        per = {m: case_values(records, m, f, unit) for m in methods}
        means[f] = {m: stats.mean_ci([per[m][c] for c in sorted(per[m], key=str)]) for m in methods}
        rows = []
        for a, b in itertools.combinations(methods, 2):
            both = sorted(set(per[a]) & set(per[b]), key=str)
            x = np.array([per[a][c] for c in both])
            y = np.array([per[b][c] for c in both])
            rows.append(PairRow(a, b, stats.mean_ci(x - y), stats.wilcoxon_paired(x, y)))
        pairs[f] = rows
    flights = {m: sum(1 for r in records if r.get("method") == m) for m in methods}
    cases = {m: len({r["case"] for r in records if r.get("method") == m}) for m in methods}
    return PairedTable(tuple(methods), tuple(figures), means, pairs, flights, cases)


def table_markdown(tab: PairedTable, nd: int = 3, labels: Mapping[str, str] = LABELS) -> str:
    """Markdown: a row per figure (named by ``labels``), each method's mean [95 % interval], then each
    pair's mean difference [interval] with its Wilcoxon p-value and the number of paired cases."""
    pairs = list(itertools.combinations(tab.methods, 2))
    head = "| figure | " + " | ".join(tab.methods) + " | " + " | ".join(f"{a} - {b}" for a, b in pairs) + " |"
    lines = [head, "|---|" + "---|" * (len(tab.methods) + len(pairs))]
    for f in tab.figures:
        cells = [fmt_ci(tab.means[f][m], nd) for m in tab.methods]
        cells += [f"{fmt_ci(r.diff, nd)}, {fmt_p(r.test.p)} ({r.test.pairs})" for r in tab.pairs[f]]
        lines.append(f"| {labels.get(f, f)} | " + " | ".join(cells) + " |")
    lines.append("| vehicle-flights (cases) | " + " | ".join(f"{tab.vehicle_flights[m]} ({tab.cases[m]})" for m in tab.methods)
                 + " |" + " |" * len(pairs))
    return "\n".join(lines)
