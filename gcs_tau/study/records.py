"""A campaign's records: the raw files (``cases.csv``, ``histories.csv``) and what they add up to.

Records are flat dicts (:data:`gcs_tau.study.job.Record`). The raw files hold everything
the report is made of: :func:`read_records` gives back the records :func:`cases_csv` and
:func:`histories_csv` wrote, and :func:`aggregate` turns records into the numbers of
Table 1 and Figs. 10-12 (pure), so a report can be rebuilt from the raw files alone.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.study import scenario
from gcs_tau.study.flyability import FLYABILITY_COLUMNS
from gcs_tau.study.job import EXPERIMENTS, K_LOW_DEFAULT, Record

CASE_COLUMNS: tuple[str, ...] = (
    "experiment", "strategy", "n_uav", "case", "name", "campaign_seed", "planner_seed", "arrival_time",
    "particles", "iter_max", "job", "error", "scenario", "arrival", "time_slack", "k_low", "replicate",
    # convergence
    "global_iterations", "final_cost", "conflicts_at_end", "first_collision_free", "global_time_s",
    # whole
    "solved", "stage", "last_stage", "iter_global", "iter_cr_dst", "iter_cr_iiw", "conflicts_left",
    "min_separation", "min_separation_t", "min_separation_pair", "total_length", "max_delay",
    "time_global_s", "time_cr_dst_s", "time_cr_iiw_s", "time_verify_s", "time_total_s",
    # whole and arrival: the plan's figures
    "peak_velocity", "peak_acceleration", "max_pass_distance", *FLYABILITY_COLUMNS,
    # arrival
    "min_arrival_time", "arrival_bound", "arrival_plannings", "time_arrival_s",
)  # fmt: skip
"""Columns of ``cases.csv`` (one row per job; empty where a field does not apply)."""

HISTORY_KEY = ("experiment", "strategy", "n_uav", "case", "time_slack", "k_low", "replicate")
"""The columns that name a job in ``histories.csv`` (its cost columns follow: c0, c1, ...)."""
_OLD_HISTORY_KEY = HISTORY_KEY[:4]
"""The key of files from a gcs-tau without sweeps and seeds."""
DEFAULTS: dict[str, Any] = {"scenario": "slots", "arrival": "shared", "time_slack": 1.5, "k_low": K_LOW_DEFAULT,
                            "replicate": 0}
"""Values of the sweep and seed columns in records from a gcs-tau without them."""


def _sweep_key(r: Record) -> tuple[float, float, int]:
    return (float(r.get("time_slack", DEFAULTS["time_slack"]) or DEFAULTS["time_slack"]),
            float(r.get("k_low", K_LOW_DEFAULT) or K_LOW_DEFAULT), int(r.get("replicate", 0) or 0))


def sort_records(records: Iterable[Record]) -> list[Record]:
    """Records in report order: experiment, strategy, fleet size, time slack, k_low, case, replicate."""
    order = {e: i for i, e in enumerate(EXPERIMENTS)}

    def key(r: Record) -> tuple[Any, ...]:
        slack, k_low, rep = _sweep_key(r)
        return (order.get(r["experiment"], 99), r["strategy"], r["n_uav"], slack, k_low, r["case"], rep)

    return sorted(records, key=key)


def deterministic(rec: Record) -> Record:
    """A record without its wall-clock fields (``*_s``): equal for equal campaigns."""
    return {k: v for k, v in rec.items() if not k.endswith("_s")}


# --------------------------------------------------------------------------- raw files


def _cell(v: Any) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def cases_csv(records: Sequence[Record]) -> str:
    """``cases.csv``: one row per job, :data:`CASE_COLUMNS`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CASE_COLUMNS)
    for r in records:
        w.writerow([_cell(r.get(c, "")) for c in CASE_COLUMNS])
    return buf.getvalue()


def histories_csv(records: Sequence[Record]) -> str:
    """``histories.csv``: per job, the global PSO's best cost after iteration 0, 1, ... (wide)."""
    width = max([len(r.get("history", [])) for r in records] + [0])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(HISTORY_KEY) + [f"c{i}" for i in range(width)])
    for r in records:
        h = r.get("history", [])
        w.writerow([_cell(r.get(k, DEFAULTS.get(k, ""))) for k in HISTORY_KEY] + [repr(float(x)) for x in h]
                   + [""] * (width - len(h)))
    return buf.getvalue()


def _parse(v: str) -> Any:
    if v == "":
        return ""
    if v in ("true", "false"):
        return v == "true"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def read_records(folder: str | Path) -> list[Record]:
    """Records back from ``cases.csv`` and ``histories.csv`` of a campaign folder."""
    root = Path(folder)
    try:
        with open(root / "cases.csv", encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
        with open(root / "histories.csv", encoding="utf-8", newline="") as fh:
            hrows = list(csv.reader(fh))
    except FileNotFoundError as err:
        raise InputError(f"{folder}: not a campaign folder ({err.filename} missing)") from None
    hist: dict[tuple[Any, ...], list[float]] = {}
    width = len(HISTORY_KEY) if hrows and tuple(hrows[0][:len(HISTORY_KEY)]) == HISTORY_KEY else len(_OLD_HISTORY_KEY)
    for hrow in hrows[1:]:
        key: tuple[Any, ...] = (hrow[0], hrow[1], int(hrow[2]), int(hrow[3]))
        if width == len(HISTORY_KEY):
            key += (float(hrow[4]), float(hrow[5]), int(hrow[6]))
        hist[key] = [float(x) for x in hrow[width:] if x != ""]
    out = []
    for row in rows:
        rec = {k: _parse(v) for k, v in row.items()}
        for k in CASE_COLUMNS:  # files from an older gcs-tau may lack newer columns
            rec.setdefault(k, DEFAULTS.get(k, ""))
            if rec[k] == "" and k in DEFAULTS:
                rec[k] = DEFAULTS[k]
        for k in ("name", "strategy", "experiment", "stage", "last_stage", "min_separation_pair", "error", "job",
                  "scenario", "arrival"):
            rec[k] = row.get(k, "") or DEFAULTS.get(k, "")
        rkey: tuple[Any, ...] = (rec["experiment"], rec["strategy"], rec["n_uav"], rec["case"])
        rec["history"] = hist.get(rkey + _sweep_key(rec) if width == len(HISTORY_KEY) else rkey, [])
        out.append(rec)
    return sort_records(out)


# --------------------------------------------------------------------------- aggregation (pure)


@dataclass
class Aggregate:
    """Per strategy and fleet size: everything the tables and figures show.

    ``mean_curve[s][n]`` (iterations+1,) mean normalised cost; ``table1[s][n]`` first
    iteration with mean normalised cost <= 0.1; ``time100[s][n]`` mean seconds of the
    convergence run's global iterations (normalised to 100 iterations); ``shares[s][n]``
    % solved per stage; ``iters[s][n]`` mean global iterations of the whole method.
    """

    uavs: list[int]
    strategies: list[str]
    mean_curve: dict[str, dict[int, NDArray[np.float64]]] = field(default_factory=dict)
    table1: dict[str, dict[int, int | None]] = field(default_factory=dict)
    time100: dict[str, dict[int, float]] = field(default_factory=dict)
    shares: dict[str, dict[int, dict[str, float]]] = field(default_factory=dict)
    iters: dict[str, dict[int, float]] = field(default_factory=dict)
    counts: dict[str, dict[str, dict[int, int]]] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    min_sep: dict[str, dict[int, float]] = field(default_factory=dict)
    first_free: dict[str, dict[int, float]] = field(default_factory=dict)
    """Mean first global iteration whose best solution is collision-free (convergence runs that found one)."""
    free_share: dict[str, dict[int, float]] = field(default_factory=dict)
    """% of convergence runs collision-free after their iterations."""
    figures: dict[str, dict[str, dict[int, float]]] = field(default_factory=dict)
    """``figures[experiment][f"{method}:{column}"][n]``: mean of a plan figure (``peak_velocity``,
    ``peak_acceleration``, ``total_length``, ``max_pass_distance``, ``min_arrival_time``,
    ``arrival_bound``) over the solved whole/arrival runs."""
    arrival_ratio: dict[str, dict[int, float]] = field(default_factory=dict)
    """``arrival_ratio[method][n]``: mean over the cases both solved of this method's shortest
    verified arrival time / tau-H-PSO's (with stops), in the arrival experiment."""
    arrival_cases: dict[str, dict[int, int]] = field(default_factory=dict)
    """Cases behind :attr:`arrival_ratio`."""
    curve_se: dict[str, dict[int, NDArray[np.float64]]] = field(default_factory=dict)
    """Standard error over the runs of :attr:`mean_curve`, per iteration (Fig. 10's bands)."""


FIGURE_COLUMNS: tuple[str, ...] = ("total_length", "peak_velocity", "peak_acceleration", "max_pass_distance",
                                   "min_arrival_time", "arrival_bound")
"""The plan figures :func:`aggregate` averages per experiment, method and fleet size."""


def strategy_order(names: Iterable[str]) -> list[str]:
    """Strategies in the order of the paper's figures (OAAT, tau-G, tau-J, tau-H, tau-H pass, then others by name)."""
    pref = ["oaat", "tau-g", "tau-j", "tau-h", "tau-h-pass"]
    return sorted(names, key=lambda s: (pref.index(s) if s in pref else 99, s))


def aggregate(records: Sequence[Record]) -> Aggregate:
    """Table 1, Figs. 10-12 figures from the records (errors are listed and left out)."""
    good = [r for r in records if not r.get("error")]
    agg = Aggregate(sorted({int(r["n_uav"]) for r in records}), strategy_order({r["strategy"] for r in records}))
    agg.errors = [f"{r['experiment']} {r['strategy']} n={r['n_uav']} case {r['case']}: {r['error']}"
                  for r in records if r.get("error")]
    for s in agg.strategies:
        for name in ("mean_curve", "table1", "time100", "shares", "iters", "min_sep", "first_free", "free_share"):
            getattr(agg, name)[s] = {}
        agg.counts[s] = {"convergence": {}, "whole": {}}
        for n in agg.uavs:
            conv = [r for r in good if r["experiment"] == "convergence" and r["strategy"] == s and r["n_uav"] == n]
            whole = [r for r in good if r["experiment"] == "whole" and r["strategy"] == s and r["n_uav"] == n]
            agg.counts[s]["convergence"][n] = len(conv)
            agg.counts[s]["whole"][n] = len(whole)
            if conv:
                length = max(len(r["history"]) for r in conv)
                norm = scenario.normalised_costs([r["history"] for r in conv], length)
                curve = norm.mean(axis=0)
                agg.mean_curve[s][n] = curve
                if len(conv) > 1:
                    agg.curve_se.setdefault(s, {})[n] = norm.std(axis=0, ddof=1) / np.sqrt(len(conv))
                agg.table1[s][n] = scenario.iterations_to_drop(curve)
                times = [float(r["global_time_s"]) * 100.0 / max(int(r["global_iterations"]), 1)
                         for r in conv if r.get("global_time_s") not in ("", None)]
                times = [t for t in times if math.isfinite(t)]
                agg.time100[s][n] = float(np.mean(times)) if times else math.nan
                ff = [float(r["first_collision_free"]) for r in conv if r.get("first_collision_free") != ""]
                agg.first_free[s][n] = float(np.mean(ff)) if ff else math.nan
                agg.free_share[s][n] = 100.0 * len(ff) / len(conv)
            if whole:
                agg.shares[s][n] = scenario.stage_shares([r["stage"] for r in whole])
                agg.iters[s][n] = float(np.mean([float(r["iter_global"]) for r in whole]))
                seps = [float(r["min_separation"]) for r in whole if r.get("solved") and r["min_separation"] != ""]
                agg.min_sep[s][n] = float(np.mean(seps)) if seps else math.nan
    for exp in ("whole", "arrival"):
        for s in agg.strategies:
            for col in FIGURE_COLUMNS:
                for n in agg.uavs:
                    vals = [float(r[col]) for r in good if r["experiment"] == exp and r["strategy"] == s
                            and r["n_uav"] == n and r.get("solved") and r.get(col, "") != ""]
                    if vals:
                        agg.figures.setdefault(exp, {}).setdefault(f"{s}:{col}", {})[n] = float(np.mean(vals))
    _arrival_ratios(agg, good)
    return agg


def _arrival_ratios(agg: Aggregate, good: Sequence[Record]) -> None:
    """Paired shortest-arrival-time ratios against tau-H-PSO with stops (:attr:`Aggregate.arrival_ratio`)."""
    times = {(r["strategy"], r["n_uav"], r["case"]): float(r["min_arrival_time"]) for r in good
             if r["experiment"] == "arrival" and r.get("solved") and r.get("min_arrival_time", "") != ""}
    for s in agg.strategies:
        if s == "tau-h":
            continue
        for n in agg.uavs:
            pairs = [(t, times[("tau-h", nn, c)]) for (ss, nn, c), t in times.items()
                     if ss == s and nn == n and ("tau-h", nn, c) in times]
            if pairs:
                agg.arrival_ratio.setdefault(s, {})[n] = float(np.mean([a / b for a, b in pairs]))
                agg.arrival_cases.setdefault(s, {})[n] = len(pairs)
