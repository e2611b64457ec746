"""Intervals and paired tests of a campaign's records (pure; the numbers behind summary.md's statistics).

Units of inference: a *case* (fleet size, case index). With several PSO seeds per case
(``--seeds K``) a case's value is the mean over its seeds (intervals, Wilcoxon) and the
McNemar tests use the first seed (replicate 0, one binary pair per case); the seeds
themselves give the variance components. Intervals: 95 %, percentile bootstrap over cases
for means and Table 1, exact Clopper-Pearson for rates (:mod:`gcs_tau.study.stats`).
Paired comparisons of methods ``a`` and ``b`` (every pair, in the order of the paper's
figures) run per fleet size and pooled over all fleet sizes (``ALL``).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs_tau.study import scenario, stats
from gcs_tau.study.flyability import FLYABILITY_COLUMNS
from gcs_tau.study.job import Record

ALL = 0
"""The fleet-size key of figures pooled over every fleet size."""

MEAN_COLUMNS: dict[str, tuple[str, ...]] = {
    "whole": ("iter_global", "min_separation", "total_length", "peak_velocity", "peak_acceleration",
              *FLYABILITY_COLUMNS),
    "convergence": ("time100", "first_collision_free", "final_cost"),
    "arrival": ("min_arrival_time",),
}
"""Per experiment, the columns given as means with intervals (``iter_global``: every run;
the plan figures: solved runs; ``time100``: seconds of 100 global iterations)."""

RATES: tuple[str, ...] = ("global", "cr-dst", "cr-iiw", "unsolved", "solved")
"""The whole-method rates with intervals: the stage that solved a case, and solved at all."""

PAIRED: tuple[tuple[str, str, str], ...] = (
    ("whole", "solved", "mcnemar"),
    ("whole", "solved_global", "mcnemar"),
    ("whole", "iter_global", "wilcoxon"),
    ("whole", "total_length", "wilcoxon"),
    ("whole", "accel_start", "wilcoxon"),
    ("whole", "peak_jerk", "wilcoxon"),
    ("convergence", "iter90", "wilcoxon"),
    ("convergence", "final_cost", "wilcoxon"),
    ("convergence", "first_collision_free", "wilcoxon"),
    ("arrival", "min_arrival_time", "wilcoxon"),
)
"""The paired comparisons: (experiment, metric, test). ``solved_global``: solved by the global
PSO; ``iter90``: a run's first iteration with its own normalised cost <= 0.1. Wilcoxon runs
on the cases both methods solved (convergence: the runs that found a collision-free solution
for ``first_collision_free``, every run otherwise)."""

COMPONENT_METRICS: tuple[tuple[str, str], ...] = (("whole", "iter_global"), ("whole", "solved"),
                                                   ("whole", "total_length"), ("convergence", "final_cost"),
                                                   ("convergence", "iter90"))
"""Metrics split into between- and within-case variance when a campaign has several seeds."""


@dataclass
class Inference:
    """``table1[s][n]``; ``means[(exp, col)][s][n]``; ``rates[stage][s][n]`` (fractions);
    ``paired[(exp, metric)][(a, b)][n]``; ``components[(exp, metric)][s][n]`` (seeds > 1 only)."""

    table1: dict[str, dict[int, stats.Interval]] = field(default_factory=dict)
    means: dict[tuple[str, str], dict[str, dict[int, stats.Interval]]] = field(default_factory=dict)
    rates: dict[str, dict[str, dict[int, stats.Interval]]] = field(default_factory=dict)
    paired: dict[tuple[str, str], dict[tuple[str, str], dict[int, stats.Paired]]] = field(default_factory=dict)
    components: dict[tuple[str, str], dict[str, dict[int, stats.Components]]] = field(default_factory=dict)
    seeds: int = 1
    iterations: int = 0
    """Length of the convergence curves - 1 (a Table 1 interval bound equal to it: never reached)."""


def _f(v: Any) -> float:
    return float(v) if v not in ("", None) else math.nan


def run_value(r: Record, metric: str) -> float:
    """A run's value of ``metric`` (nan where it does not apply)."""
    if metric == "solved":
        return float(bool(r.get("solved")))
    if metric == "solved_global":
        return float(r.get("stage") == "global")
    if metric == "time100":
        return _f(r.get("global_time_s")) * 100.0 / max(int(r.get("global_iterations") or 1), 1)
    if metric == "iter90":
        h = r.get("history") or []
        if not h:
            return math.nan
        it = scenario.iterations_to_drop(scenario.normalised_costs([h], len(h))[0])
        return math.nan if it is None else float(it)
    return _f(r.get(metric))


def _needs_solved(exp: str, metric: str) -> bool:
    return exp in ("whole", "arrival") and metric not in ("solved", "solved_global", "iter_global")


def _by_case(records: Sequence[Record], exp: str) -> dict[str, dict[tuple[int, int], list[Record]]]:
    """``[method][(n, case)]`` -> the runs (seeds) of that case, replicate order."""
    out: dict[str, dict[tuple[int, int], list[Record]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if r["experiment"] == exp and not r.get("error"):
            out[r["strategy"]][(int(r["n_uav"]), int(r["case"]))].append(r)
    for cases in out.values():
        for runs in cases.values():
            runs.sort(key=lambda r: int(r.get("replicate") or 0))
    return out


def _case_mean(runs: Sequence[Record], exp: str, metric: str) -> float:
    vals = [run_value(r, metric) for r in runs if not _needs_solved(exp, metric) or r.get("solved")]
    vals = [v for v in vals if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


def _sizes(cases: dict[tuple[int, int], Any]) -> list[int]:
    return [*sorted({n for n, _ in cases}), ALL]


def _in(n: int, key: tuple[int, int]) -> bool:
    return n == ALL or key[0] == n


def _table1(runs_by_case: dict[tuple[int, int], list[Record]], n: int) -> stats.Interval:
    keys = [k for k in runs_by_case if k[0] == n]
    if not keys:
        return stats.NAN_INTERVAL
    length = max(len(r.get("history") or []) for k in keys for r in runs_by_case[k])
    if length == 0:
        return stats.NAN_INTERVAL
    curves = np.array([scenario.normalised_costs([r["history"] for r in runs_by_case[k]], length).mean(axis=0)
                       for k in keys])
    value = scenario.iterations_to_drop(curves.mean(axis=0))

    def first_below(idx: np.ndarray) -> np.ndarray:
        below = curves[idx].mean(axis=-2) <= 0.1 + 1e-12
        return np.where(below.any(axis=-1), np.argmax(below, axis=-1), length - 1).astype(float)

    lo, hi = stats.bootstrap_ci(first_below, len(keys))
    return stats.Interval(math.nan if value is None else float(value), lo, hi, len(keys))


def _paired(a: dict[tuple[int, int], list[Record]], b: dict[tuple[int, int], list[Record]], exp: str, metric: str,
            test: str, n: int) -> stats.Paired:
    keys = sorted(k for k in a if k in b and _in(n, k))
    if test == "mcnemar":
        pairs = [(run_value(a[k][0], metric), run_value(b[k][0], metric)) for k in keys]
        return stats.mcnemar_exact([x > 0.5 for x, _ in pairs], [y > 0.5 for _, y in pairs])
    xs, ys = [], []
    for k in keys:
        x, y = _case_mean(a[k], exp, metric), _case_mean(b[k], exp, metric)
        if math.isfinite(x) and math.isfinite(y):
            xs.append(x)
            ys.append(y)
    return stats.wilcoxon_paired(xs, ys)


def infer(records: Sequence[Record], methods: Sequence[str]) -> Inference:
    """Every interval and paired test of ``records`` (one sweep point; errors left out)."""
    inf = Inference()
    inf.seeds = max([int(r.get("replicate") or 0) + 1 for r in records] + [1])
    pairs = [(x, y) for i, x in enumerate(methods) for y in methods[i + 1:]]
    for exp in ("convergence", "whole", "arrival"):
        cases = _by_case(records, exp)
        if not cases:
            continue
        for s in methods:
            byc = cases.get(s, {})
            sizes = _sizes(byc)
            if exp == "convergence":
                inf.table1[s] = {n: _table1(byc, n) for n in sizes if n != ALL}
                inf.iterations = max([len(r.get("history") or []) - 1 for runs in byc.values() for r in runs]
                                     + [inf.iterations])
            for col in MEAN_COLUMNS[exp]:
                inf.means.setdefault((exp, col), {})[s] = {
                    n: stats.mean_ci([_case_mean(runs, exp, col) for k, runs in byc.items() if _in(n, k)])
                    for n in sizes}
            if exp == "whole":
                for stage in RATES:
                    inf.rates.setdefault(stage, {})[s] = {n: _rate(byc, n, stage) for n in sizes}
            if inf.seeds > 1:
                for e, metric in COMPONENT_METRICS:
                    if e == exp:
                        inf.components.setdefault((exp, metric), {})[s] = {
                            n: _components(byc, n, exp, metric, inf.seeds) for n in sizes}
        for e, metric, test in PAIRED:
            if e != exp:
                continue
            for a, b in pairs:
                if a in cases and b in cases:
                    sizes = _sizes(cases[a])
                    inf.paired.setdefault((exp, metric), {})[(a, b)] = {
                        n: _paired(cases[a], cases[b], exp, metric, test, n) for n in sizes}
    return inf


def _stage_hit(r: Record, stage: str) -> bool:
    return bool(r.get("solved")) if stage == "solved" else r.get("stage") == stage


def _rate(byc: dict[tuple[int, int], list[Record]], n: int, stage: str) -> stats.Interval:
    """Share of runs in ``stage``: exact interval with one seed, bootstrap over cases with several."""
    per_case = [[_stage_hit(r, stage) for r in runs] for k, runs in byc.items() if _in(n, k)]
    if not per_case:
        return stats.NAN_INTERVAL
    fractions = [float(np.mean(c)) for c in per_case]
    if all(len(c) == 1 for c in per_case) or all(f == fractions[0] and f in (0.0, 1.0) for f in fractions):
        # one seed, or every case all-or-nothing alike (a bootstrap would collapse): exact over cases
        return stats.proportion_ci(round(sum(fractions)), len(per_case))
    return stats.mean_ci(fractions)


def _components(byc: dict[tuple[int, int], list[Record]], n: int, exp: str, metric: str,
                seeds: int) -> stats.Components:
    rows = [[run_value(r, metric) for r in runs] for k, runs in byc.items() if _in(n, k) and len(runs) == seeds]
    rows = [row for row in rows if all(math.isfinite(v) for v in row)]
    return stats.variance_components(np.array(rows).reshape(len(rows), seeds))


# --------------------------------------------------------------------------- sweeps


@dataclass
class SweepPoint:
    """One value of a swept parameter: solve rates with intervals and paired McNemar tests
    (``solved``: by any stage; ``global``: by the global PSO), per method and fleet size."""

    value: float
    solved: dict[str, dict[int, stats.Interval]] = field(default_factory=dict)
    global_: dict[str, dict[int, stats.Interval]] = field(default_factory=dict)
    paired: dict[tuple[str, str], dict[int, stats.Paired]] = field(default_factory=dict)


SWEEPS: dict[str, str] = {"time_slack": "time slack", "k_low": "coupling floor k_low"}
"""The record columns a campaign may sweep, and their names in the report."""


def sweep_values(records: Sequence[Record], param: str) -> list[float]:
    """The distinct values of ``param`` in the records, ascending."""
    return sorted({float(r[param]) for r in records if r.get(param, "") != ""})


def sweep(records: Sequence[Record], param: str, methods: Sequence[str],
          select: Callable[[Record], bool] = lambda r: True) -> list[SweepPoint]:
    """Whole-method solve rates against ``param`` (one :class:`SweepPoint` per value)."""
    out = []
    pairs = [(x, y) for i, x in enumerate(methods) for y in methods[i + 1:]]
    for v in sweep_values(records, param):
        cases = _by_case([r for r in records if select(r) and float(r.get(param, math.nan)) == v], "whole")
        pt = SweepPoint(v)
        for s in methods:
            byc = cases.get(s, {})
            if byc:
                pt.solved[s] = {n: _rate(byc, n, "solved") for n in _sizes(byc)}
                pt.global_[s] = {n: _rate(byc, n, "global") for n in _sizes(byc)}
        for a, b in pairs:
            if a in cases and b in cases:
                pt.paired[(a, b)] = {n: _paired(cases[a], cases[b], "whole", "solved", "mcnemar", n)
                                     for n in _sizes(cases[a])}
        out.append(pt)
    return out
