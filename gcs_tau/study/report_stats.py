"""The statistics sections of ``summary.md``: values with 95 % intervals, paired tests,
variance components and sweeps, as Markdown (from :mod:`gcs_tau.study.inference`)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcs_tau.study import stats
from gcs_tau.study.inference import ALL, PAIRED, SWEEPS, Inference, SweepPoint
from gcs_tau.study.scenario import STRATEGY_LABELS

METRIC_LABELS: dict[tuple[str, str], str] = {
    ("whole", "solved"): "solved by the whole method (McNemar: a only / b only, p)",
    ("whole", "solved_global"): "solved by the global PSO (Fig. 12a; McNemar: a only / b only, p)",
    ("whole", "iter_global"): "global PSO iterations (Fig. 12b; Wilcoxon, cases both solved: median a - b, p)",
    ("whole", "total_length"): "fleet path length, m (Wilcoxon, cases both solved: median a - b, p)",
    ("whole", "accel_start"): "initial acceleration, m/s^2 (Wilcoxon: median a - b, p)",
    ("whole", "peak_jerk"): "peak jerk, m/s^3 (Wilcoxon: median a - b, p)",
    ("convergence", "iter90"): "iterations until the run's own normalised cost <= 0.1 (Wilcoxon: median a - b, p)",
    ("convergence", "final_cost"): "best cost after the convergence run (Eq. 16; Wilcoxon: median a - b, p)",
    ("convergence", "first_collision_free"): "first collision-free global iteration (Wilcoxon: median a - b, p)",
    ("arrival", "min_arrival_time"): "shortest verified arrival time, s (Wilcoxon: median a - b, p)",
}


def label(s: str) -> str:
    return STRATEGY_LABELS.get(s, s)


def fmt_ci(iv: stats.Interval | None, nd: int = 2, scale: float = 1.0) -> str:
    """``value [low, high]`` (``-`` when there is no value)."""
    if iv is None or not math.isfinite(iv.value):
        return "-"
    if not math.isfinite(iv.low):
        return f"{iv.value * scale:.{nd}f}"
    return f"{iv.value * scale:.{nd}f} [{iv.low * scale:.{nd}f}, {iv.high * scale:.{nd}f}]"


def fmt_p(p: float) -> str:
    """``p=0.014``, ``p<0.001``, ``p=-`` (no test)."""
    if not math.isfinite(p):
        return "p=-"
    return f"p={p:.2g}" if p >= 0.001 else "p<0.001"


def _cols(sizes: Sequence[int]) -> list[int]:
    return [*sizes, ALL]


def _head(title: str, sizes: Sequence[int]) -> list[str]:
    cols = _cols(sizes)
    return [f"| {title} | " + " | ".join("all" if n == ALL else str(n) for n in cols) + " |",
            "|---|" + "---|" * len(cols)]


def interval_table(table: dict[str, dict[int, stats.Interval]], methods: Sequence[str], sizes: Sequence[int],
                   nd: int = 2, scale: float = 1.0, pooled: bool = True) -> str:
    """One row per method, ``value [low, high]`` per fleet size (and pooled, ``all``)."""
    cols = _cols(sizes) if pooled else list(sizes)
    rows = ["| method \\ N_UAV | " + " | ".join("all" if n == ALL else str(n) for n in cols) + " |",
            "|---|" + "---|" * len(cols)]
    for s in methods:
        if s in table:
            rows.append(f"| {label(s)} | " + " | ".join(fmt_ci(table[s].get(n), nd, scale) for n in cols) + " |")
    return "\n".join(rows)


def _paired_cell(p: stats.Paired | None, nd: int) -> str:
    if p is None or p.pairs == 0:
        return "-"
    if p.test == "mcnemar":
        return f"{p.a_only}/{p.b_only}, {fmt_p(p.p)}"
    return f"{p.median_diff:+.{nd}f}, {fmt_p(p.p)} ({p.pairs})"


def paired_markdown(inf: Inference, sizes: Sequence[int]) -> list[str]:
    """Every paired comparison of the campaign: one table per metric, a row per method pair."""
    L = ["## Paired comparisons between methods on the same cases", "",
         "Two-sided p-values, not corrected for the number of tests (a table has up to 10 per row; "
         "read p < 0.005 as clear, 0.005-0.05 as suggestive). McNemar: exact binomial test on the "
         "discordant cases (a only / b only); Wilcoxon signed-rank on the per-case values of the cases "
         "both methods solved (median of a - b, number of pairs in brackets). 'all': every fleet size "
         "pooled, one pair per case.", ""]
    for exp, metric, _test in PAIRED:
        table = inf.paired.get((exp, metric))
        if not table:
            continue
        nd = 3 if metric in ("accel_start", "final_cost") else 1
        L += [f"{METRIC_LABELS[(exp, metric)]}", "", *_head("a vs b", sizes)]
        for (a, b), cells in table.items():
            L.append(f"| {label(a)} vs {label(b)} | " + " | ".join(_paired_cell(cells.get(n), nd)
                                                                    for n in _cols(sizes)) + " |")
        L.append("")
    return L


def components_markdown(inf: Inference, methods: Sequence[str], sizes: Sequence[int]) -> list[str]:
    """The variance components table (several seeds per case only)."""
    if inf.seeds < 2 or not inf.components:
        return []
    L = [f"## Within- and between-case variance ({inf.seeds} PSO seeds per case)", "",
         "One-way random-effects ANOVA per method and fleet size: between = variance of the case "
         "means beyond what the seeds explain, within = mean variance over a case's seeds; ICC = "
         "between / (between + within), the share due to the case (pooled 'all': fleet size counts as "
         "part of the case).", "",
         "| metric | method | N_UAV | cases | mean | SD between | SD within | ICC |", "|---|---|---|---|---|---|---|---|"]
    for (exp, metric), table in inf.components.items():
        for s in methods:
            for n in _cols(sizes):
                c = table.get(s, {}).get(n)
                if c is None or c.cases == 0:
                    continue
                L.append(f"| {exp} {metric} | {label(s)} | {'all' if n == ALL else n} | {c.cases} | {c.mean:.3g} | "
                         f"{math.sqrt(c.between):.3g} | {math.sqrt(c.within):.3g} | "
                         f"{'-' if not math.isfinite(c.icc) else f'{c.icc:.2f}'} |"
                         if math.isfinite(c.within) else
                         f"| {exp} {metric} | {label(s)} | {'all' if n == ALL else n} | {c.cases} | {c.mean:.3g} | - | - | - |")
    return [*L, ""]


def sweep_markdown(param: str, points: Sequence[SweepPoint], methods: Sequence[str], sizes: Sequence[int],
                   figure: str) -> list[str]:
    """Solve rate (%) against a swept parameter, with intervals and McNemar tests per value."""
    name = SWEEPS.get(param, param)
    L = [f"## Sweep: solve rate against the {name}", "",
         "% of cases solved by the whole method (exact 95 % interval), per fleet size and pooled; then by the "
         "global PSO alone.", ""]
    for title, get in (("solved by any stage", lambda p: p.solved), ("solved by the global PSO",
                                                                     lambda p: p.global_)):
        L += [f"{title}", "", f"| {name} | method | " + " | ".join("all" if n == ALL else str(n)
                                                                     for n in _cols(sizes)) + " |",
              "|---|---|" + "---|" * len(_cols(sizes))]
        for pt in points:
            table: dict[str, dict[int, stats.Interval]] = get(pt)
            for s in methods:
                if s in table:
                    L.append(f"| {pt.value:g} | {label(s)} | " + " | ".join(fmt_ci(table[s].get(n), 0, 100.0)
                                                                           for n in _cols(sizes)) + " |")
        L.append("")
    L += ["paired McNemar on 'solved by any stage', all fleet sizes pooled (a only / b only, p)", "",
          f"| {name} | " + " | ".join(f"{label(a)} vs {label(b)}" for a, b in _pairs(points)) + " |",
          "|---|" + "---|" * len(_pairs(points))]
    for pt in points:
        L.append(f"| {pt.value:g} | " + " | ".join(_paired_cell(pt.paired.get(ab, {}).get(ALL), 0)
                                                   for ab in _pairs(points)) + " |")
    return [*L, "", f"![sweep of the {name}]({figure})", ""]


def _pairs(points: Sequence[SweepPoint]) -> list[tuple[str, str]]:
    seen: dict[tuple[str, str], None] = {}
    for pt in points:
        seen.update(dict.fromkeys(pt.paired))
    return list(seen)
