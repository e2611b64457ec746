"""The report of a campaign: Table 1 beside the paper's, the tables behind Figs. 10-12,
statements computed from the numbers, and what differs from the paper (``summary.md``).

Everything here is computed from an :class:`~gcs_tau.study.records.Aggregate`; the
figures themselves are drawn by :mod:`gcs_tau.plot.study`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.study import report_stats as rs
from gcs_tau.study.inference import SWEEPS, Inference, SweepPoint, infer, sweep, sweep_values
from gcs_tau.study.job import Record
from gcs_tau.study.records import Aggregate, aggregate, cases_csv, histories_csv, sort_records
from gcs_tau.study.scenario import PAPER_TABLE1, STRATEGY_LABELS, UAV_COUNTS

FIGURES: dict[str, str] = {"fig10": "fig10_convergence.png", "fig11": "fig11_time.png", "fig12": "fig12_whole.png",
                           "time_slack": "fig13_sweep_time_slack.png", "k_low": "fig14_sweep_k_low.png"}
"""File names of the study figures in a campaign folder (linked from ``summary.md``)."""

DIFFERENCES: tuple[str, ...] = (
    "Cases: the paper does not publish its cases or how it made them; ours come from "
    "`gcs_tau.study.scenario.make_case` (seeded; documented in docs/benchmarks.md): by default slots around M "
    "(--scenario common-middle: one common middle point), all starts/goals/slots at least the spacing apart, "
    "arrival time = slack x the fastest straight-leg flight (--arrival per-law: each method's own shortest "
    "verified time x the slack). Absolute numbers therefore cannot match; the comparison is between methods.",
    "Normalised cost: per case (f(m) - f(IterMax)) / (f(0) - f(IterMax)), averaged over cases; Table 1 is the "
    "first iteration where that mean is <= 0.1. The paper cites [24] for its normalisation without restating it.",
    "PSO: swarm size, inertia schedule (0.9 -> 0.4), phi1 = phi2 = 2, velocity clamp and cost weights are the "
    "planner's documented defaults (gcs_tau.planning.tuning.Tuning); the paper does not give its values.",
    "OAAT-PSO: straight segments with the tau-H time law, delays optimised in its global stage (the paper's "
    "'global OAAT-PSO is a combination of the global optimisation and CR-DST'), so it has no CR-DST share.",
    "Timing: Python/numpy on this machine's cores (the campaign's worker processes share the CPU with each "
    "other), not MATLAB R2013a on a 2.6 GHz Core i5-3230M; Fig. 11 compares methods, not machines.",
    "Feasibility is decided on the planner's conservative grid and confirmed by the continuous-time "
    "verifier; a case counts as solved only when the verifier accepts the plan.",
)
"""What differs from the paper's study, listed in every ``summary.md``."""


def _fmt_int(v: int | None) -> str:
    return "-" if v is None else str(v)


def _fmt_f(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def _label(strategy: str) -> str:
    return STRATEGY_LABELS.get(strategy, strategy)


def _t1_cell(agg: Aggregate, inf: Inference | None, s: str, u: int) -> str:
    v = _fmt_int(agg.table1.get(s, {}).get(u))
    iv = inf.table1.get(s, {}).get(u) if inf else None
    if iv is None or not math.isfinite(iv.low):
        return v
    hi = f">{inf.iterations - 1}" if inf and iv.high >= inf.iterations else f"{iv.high:.0f}"
    return f"{v} [{iv.low:.0f}, {hi}]"


def table1_markdown(agg: Aggregate, inf: Inference | None = None) -> str:
    """Table 1, ours (with its 95 % bootstrap interval over cases when ``inf``) beside the paper's."""
    head = "| method | source | " + " | ".join(str(u) for u in agg.uavs) + " |"
    sep = "|---|---|" + "---|" * len(agg.uavs)
    rows = [head, sep]
    for s in agg.strategies:
        label = _label(s)
        rows.append(f"| {label} | gcs-tau | " + " | ".join(_t1_cell(agg, inf, s, u) for u in agg.uavs) + " |")
        if s in PAPER_TABLE1:
            paper = dict(zip(UAV_COUNTS, PAPER_TABLE1[s], strict=True))
            rows.append(f"| {label} | paper | " + " | ".join(_fmt_int(paper.get(u)) for u in agg.uavs) + " |")
    return "\n".join(rows)


def _table(agg: Aggregate, title: str, value: Callable[[str, int], str]) -> str:
    rows = [f"| {title} | " + " | ".join(str(u) for u in agg.uavs) + " |", "|---|" + "---|" * len(agg.uavs)]
    for s in agg.strategies:
        rows.append(f"| {_label(s)} | " + " | ".join(value(s, u) for u in agg.uavs) + " |")
    return "\n".join(rows)


def _share_table(agg: Aggregate, stage: str) -> str:
    return _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.shares.get(s, {}).get(u, {}).get(stage), 0))


def _reached_by_both(agg: Aggregate, a: str, b: str) -> dict[int, tuple[int, int]]:
    """Fleet size -> (Table 1 value of ``a``, of ``b``) for the sizes where both reached the 90 % drop."""
    out = {}
    for u in agg.uavs:
        va, vb = agg.table1[a].get(u), agg.table1[b].get(u)
        if va is not None and vb is not None:
            out[u] = (va, vb)
    return out


def comparison_notes(agg: Aggregate) -> list[str]:
    """Statements computed from the numbers (no hand-written verdicts)."""
    notes = []
    t1 = agg.table1
    if "tau-h" in t1 and "tau-g" in t1:
        both = _reached_by_both(agg, "tau-h", "tau-g")
        fewer = [u for u, (h, g) in both.items() if h < g]
        paper = [u for u in both if u in UAV_COUNTS and PAPER_TABLE1["tau-h"][u - 2] < PAPER_TABLE1["tau-g"][u - 2]]
        notes.append(f"Table 1: tau-H-PSO reached the 90 % cost reduction in fewer global iterations than tau-G-PSO "
                     f"for {len(fewer)} of {len(both)} fleet sizes (N_UAV = {', '.join(map(str, fewer)) or 'none'}); "
                     f"in the paper for {len(paper)} of {len(both)}.")
    if "tau-h" in t1 and "oaat" in t1:
        both = _reached_by_both(agg, "tau-h", "oaat")
        fewer = [u for u, (h, o) in both.items() if h < o]
        notes.append(f"Table 1: tau-H-PSO needed fewer iterations than OAAT-PSO for {len(fewer)} of {len(both)} "
                     f"fleet sizes (paper: tau-H-PSO fewer or equal for every size).")
    for s in agg.strategies:
        curve = agg.table1.get(s, {})
        vals = [curve[u] for u in agg.uavs if curve.get(u) is not None]
        if len(vals) >= 2:
            notes.append(f"Table 1: {_label(s)} needs {vals[0]} iterations at N_UAV = {agg.uavs[0]} "
                         f"and {vals[-1]} at N_UAV = {agg.uavs[-1]} (paper: iterations grow with N_UAV, then level off).")
    if agg.time100:
        for s in agg.strategies:
            t = agg.time100.get(s, {})
            if t:
                notes.append(f"Fig. 11: {_label(s)}: 100 global iterations take "
                             f"{_fmt_f(t.get(agg.uavs[0]))} s at N_UAV = {agg.uavs[0]} and "
                             f"{_fmt_f(t.get(agg.uavs[-1]))} s at N_UAV = {agg.uavs[-1]} (mean per case).")
    for s in agg.strategies:
        sh = agg.shares.get(s, {})
        if sh:
            g = [sh[u]["global"] for u in agg.uavs if u in sh]
            uns = sum(sh[u]["unsolved"] for u in agg.uavs if u in sh)
            notes.append(f"Fig. 12: {_label(s)} solved {min(g):.0f}-{max(g):.0f} % of the cases in "
                         f"the global PSO across fleet sizes; unsolved after every stage: "
                         f"{'none' if uns == 0 else 'some (see the table)'}.")
    return notes


def _figure_table(agg: Aggregate, experiment: str, column: str, nd: int = 2) -> str:
    fig = agg.figures.get(experiment, {})
    return _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(fig.get(f"{s}:{column}", {}).get(u), nd))


def beyond_markdown(agg: Aggregate) -> list[str]:
    """The section on what the paper does not measure: flying through the slots
    (``tau-h-pass``) and the shortest verified arrival time (the ``arrival`` experiment).
    Empty when the campaign has neither."""
    whole, arrival = agg.figures.get("whole", {}), agg.figures.get("arrival", {})
    if "tau-h-pass" not in agg.strategies and not arrival:
        return []
    L = ["## Beyond the paper: flying through the slots, and the shortest arrival time", "",
         "tau-H-PSO, pass: every vehicle flies through its slot within via_tolerance (1 m) without stopping "
         "(overlapping tau-H legs, docs/tau-guidance.md); the other methods stop at it (the paper's Eq. 11).", ""]
    if whole:
        L += ["Whole method at the case's arrival time, mean over the solved cases: largest per-axis peak speed "
              "(m/s)", "", _figure_table(agg, "whole", "peak_velocity"), "",
              "largest per-axis peak acceleration (m/s^2)", "", _figure_table(agg, "whole", "peak_acceleration"), "",
              "total path length of the fleet (m)", "", _figure_table(agg, "whole", "total_length", 1), ""]
        if any(k.endswith(":max_pass_distance") for k in whole):
            L += ["farthest pass from a slot (m)", "", _figure_table(agg, "whole", "max_pass_distance", 3), ""]
    if arrival:
        L += ["Arrival experiment: the shortest arrival time with a verified plan (arrival_time: auto, slack 1; "
              "mean over the cases solved, s)", "", _figure_table(agg, "arrival", "min_arrival_time"), "",
              "the timing pre-check's lower bound (s; stop: the fastest rest-to-rest tau legs, pass: the fastest "
              "motion of any kind)", "", _figure_table(agg, "arrival", "arrival_bound"), ""]
        if agg.arrival_ratio:
            L += ["shortest arrival time / tau-H-PSO's with stops, paired by case (mean; cases in brackets)", "",
                  _table(agg, "method \\ N_UAV", lambda s, u: "-" if u not in agg.arrival_ratio.get(s, {}) else
                         f"{agg.arrival_ratio[s][u]:.3f} ({agg.arrival_cases[s][u]})"), ""]
    return L


def _means(inf: Inference, exp: str, col: str) -> dict[str, dict[int, Any]]:
    return inf.means.get((exp, col), {})


def summary_markdown(agg: Aggregate, cfg: dict[str, Any], run: dict[str, Any], inf: Inference | None = None,
                     sweeps: dict[str, list[SweepPoint]] | None = None) -> str:
    """``summary.md``: configuration, Table 1 beside the paper, figure links, Fig. 11/12 tables with
    95 % intervals, paired tests, variance components, sweeps, notes."""
    inf = inf or infer([], agg.strategies)
    m, u = agg.strategies, agg.uavs
    L = ["# gcs-tau bench paper: reproduction of section 5 of the tau-H-PSO paper", ""]
    L += [f"Command: `{run.get('command', '')}`", ""]
    L += ["| setting | value |", "|---|---|"]
    for k, v in cfg.items():
        L.append(f"| {k} | {v} |")
    for k, v in run.items():
        if k != "command":
            L.append(f"| {k} | {v} |")
    L += ["", "Every value in brackets is a 95 % interval over the cases: percentile bootstrap (2000 seeded "
          "resamples of whole cases) for means and Table 1, exact Clopper-Pearson for % solved; 'all' pools "
          "every fleet size. Paired tests are in their own section.", ""]
    if sweeps:
        L += ["The tables below are those of the first sweep point "
              + ", ".join(f"{SWEEPS[k]} {v}" for k, v in main_point(cfg).items()) + "; the sweeps follow.", ""]
    L += ["## Table 1: global PSO iterations until the mean normalised cost has dropped by 90 %", "",
          "Convergence experiment: the global PSO alone, exactly "
          f"{cfg.get('convergence_iterations')} iterations per case; '-' = never reached.", "",
          table1_markdown(agg, inf), "",
          "Penalty-free view of the same runs: the mean first iteration whose best solution is "
          "collision-free (over the runs that found one)", "",
          rs.interval_table(_means(inf, "convergence", "first_collision_free"), m, u, 1), "",
          "and the % of runs whose best solution was collision-free at the end", "",
          _table(agg, "method \\ N_UAV", lambda s, n: _fmt_f(agg.free_share.get(s, {}).get(n), 0)), "",
          f"![Fig. 10]({FIGURES['fig10']})", "",
          "## Fig. 11: mean time of 100 global iterations (s)", "",
          rs.interval_table(_means(inf, "convergence", "time100"), m, u, 3), "",
          f"![Fig. 11]({FIGURES['fig11']})", "",
          "## Fig. 12: the whole method (IterMax "
          f"{cfg.get('iterations')}, stop 5 iterations after a collision-free solution stops improving)", ""]
    for stage, title in (("global", "(a) % solved in the global PSO"), ("cr-dst", "(c) % solved by CR-DST"),
                         ("cr-iiw", "(d) % solved by CR-IIW"), ("unsolved", "% not solved by any stage")):
        L += [f"{title}", "", rs.interval_table(inf.rates.get(stage, {}), m, u, 0, 100.0), ""]
    L += ["(b) mean global PSO iterations per case", "",
          rs.interval_table(_means(inf, "whole", "iter_global"), m, u, 1), "",
          "Mean verified minimum separation of the solved plans (m)", "",
          rs.interval_table(_means(inf, "whole", "min_separation"), m, u, 2), "",
          f"![Fig. 12]({FIGURES['fig12']})", ""]
    if _means(inf, "whole", "peak_jerk"):
        L += ["## Flyability of the plans (beyond the paper)", "",
              "Means over the solved plans of the fleet's largest per-axis value (gcs_tau.study.flyability): "
              "the acceleration at the first instant of motion (tau-H: 0 by Eq. 6-7; tau-G: 2|x0|/(k T^2)), at the "
              "arrival, the largest acceleration step at a leg's start or end (via stops included), and the peak "
              "jerk inside the legs (finite differences of the analytic acceleration, 2001 points per piece; for "
              "tau-G with k > 1/3 the jerk is unbounded at a leg's end, so its value is the grid's).", ""]
        for col, title, nd in (("accel_start", "initial acceleration (m/s^2)", 3),
                               ("accel_end", "final acceleration (m/s^2)", 3),
                               ("accel_step", "largest acceleration step at a leg end (m/s^2)", 3),
                               ("peak_jerk", "peak jerk (m/s^3)", 1)):
            L += [title, "", rs.interval_table(_means(inf, "whole", col), m, u, nd), ""]
    L += rs.paired_markdown(inf, u)
    L += rs.components_markdown(inf, m, u)
    for param, points in (sweeps or {}).items():
        L += rs.sweep_markdown(param, points, m, sorted({n for pt in points for s in pt.solved
                                                         for n in pt.solved[s] if n}), FIGURES[param])
    L += ["## Comparison with the paper (computed from the numbers above)", ""]
    L += [f"- {n}" for n in comparison_notes(agg)]
    beyond = beyond_markdown(agg)
    if beyond:
        L += ["", *beyond]
    init = ("every swarm starts with gcs-tau's straight-line particle (--seed-particle), so a case whose "
            "straight legs are already collision-free converges at once" if cfg.get("seed_particle") else
            "every particle starts at random, as the paper's Algorithm 1 (gcs-tau's planner by default also "
            "seeds one straight-line particle; --seed-particle turns that on)")
    L += ["", "## What differs from the paper", ""] + [f"- {d}" for d in DIFFERENCES] + [f"- Initialisation: {init}."]
    if agg.errors:
        L += ["", f"## Failed jobs ({len(agg.errors)})", ""] + [f"- {e}" for e in agg.errors[:50]]
    L.append("")
    return "\n".join(L)


def main_point(cfg: dict[str, Any]) -> dict[str, float]:
    """The sweep point the main tables show: the first value of each swept parameter."""
    out = {}
    for param, key in (("time_slack", "time_slacks"), ("k_low", "k_lows")):
        vals = str(cfg.get(key, "")).split(",")
        if vals and vals[0]:
            out[param] = float(vals[0])
    return out


def split_sweeps(records: Sequence[Record], cfg: dict[str, Any]) -> tuple[list[Record], dict[str, list[SweepPoint]]]:
    """The records of the main sweep point, and each swept parameter's points (the other
    parameters at their main value)."""
    main = main_point(cfg)
    methods = sorted({r["strategy"] for r in records})
    from gcs_tau.study.records import strategy_order

    methods = strategy_order(methods)
    sweeps = {}
    for param in SWEEPS:
        if len(sweep_values(records, param)) > 1:
            others = {k: v for k, v in main.items() if k != param}
            sweeps[param] = sweep(records, param, methods,
                                  lambda r, o=others: all(float(r.get(k, v)) == v for k, v in o.items()))  # type: ignore[misc]
    if not sweeps:
        return list(records), {}
    kept = [r for r in records if all(float(r.get(k, v)) == v for k, v in main.items())]
    return kept, sweeps


def write_report(folder: str | Path, records: Sequence[Record], cfg: dict[str, Any], run: dict[str, Any]) -> Report:
    """Write ``cases.csv``, ``histories.csv``, ``summary.md`` and ``campaign.json`` into ``folder``
    (each atomically); returns the aggregate the figures are drawn from (:func:`gcs_tau.plot.study.write_figures`)."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    records = sort_records(records)
    atomic_write_text(root / "cases.csv", cases_csv(records))
    atomic_write_text(root / "histories.csv", histories_csv(records))
    main, sweeps = split_sweeps(records, cfg)
    agg = aggregate(main)
    inf = infer(main, agg.strategies)
    atomic_write_text(root / "summary.md", summary_markdown(agg, cfg, run, inf, sweeps))
    atomic_write_text(root / "campaign.json", json.dumps({"config": cfg, "run": run}, indent=2) + "\n")
    return Report(agg, inf, sweeps)


@dataclass
class Report:
    """What the figures are drawn from: the main sweep point's aggregate and intervals, and the sweeps."""

    agg: Aggregate
    inf: Inference
    sweeps: dict[str, list[SweepPoint]]
