"""The figures of the paper's study (``gcs-tau bench paper``): Figs. 10, 11 and 12 a-d, and the sweeps.

Drawn from a campaign's :class:`~gcs_tau.study.records.Aggregate` and its intervals
(:class:`~gcs_tau.study.inference.Inference`): error bars are the 95 % intervals of
``summary.md`` (:mod:`gcs_tau.study.report`); Fig. 10's bands are pointwise mean +- 1.96
standard errors over the cases (normal approximation, per iteration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from gcs_tau.plot.render import DPI, save_figure
from gcs_tau.study.inference import ALL, Inference, SweepPoint
from gcs_tau.study.records import Aggregate
from gcs_tau.study.report import FIGURES
from gcs_tau.study.scenario import STRATEGY_LABELS
from gcs_tau.study.stats import Interval

STRATEGY_COLORS: dict[str, str] = {"oaat": "tab:blue", "tau-g": "tab:orange", "tau-j": "tab:purple", "tau-h": "tab:green",
                                   "tau-h-pass": "tab:red"}
"""One colour per method in every figure."""


def _label(strategy: str) -> str:
    return STRATEGY_LABELS.get(strategy, strategy)


def fig10(agg: Aggregate, bands: dict[str, dict[int, Any]] | None = None) -> Figure:
    """Fig. 10: mean normalised cost against global iterations, one panel per fleet size."""
    n = len(agg.uavs)
    cols = min(3, max(n, 1))
    rows = max(1, math.ceil(n / cols))
    fig = Figure(figsize=(max(4.2 * cols, 7.0), 3.2 * rows + 0.4), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, u in enumerate(agg.uavs):
        ax = axes[i // cols][i % cols]
        for s in agg.strategies:
            if u in agg.mean_curve.get(s, {}):
                curve = agg.mean_curve[s][u]
                ax.plot(curve, lw=1.5, label=_label(s), color=STRATEGY_COLORS.get(s))
                se = (bands or {}).get(s, {}).get(u)
                if se is not None and len(se) == len(curve):
                    x = np.arange(len(curve))
                    ax.fill_between(x, curve - 1.96 * se, curve + 1.96 * se, color=STRATEGY_COLORS.get(s), alpha=0.2,
                                    lw=0)
        ax.axhline(0.1, color="k", ls=":", lw=1, label="90 % reduction")
        ax.set_title(f"N_UAV = {u}")
        ax.set_xlabel("iteration")
        ax.set_ylabel("mean normalised cost")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    fig.suptitle("Fig. 10: reduction of the mean normalised cost with successive global iterations")
    return fig


def _line(ax: Any, agg: Aggregate, table: dict[str, dict[int, float]], *, skip: Sequence[str] = (),
          ci: dict[str, dict[int, Interval]] | None = None, scale: float = 1.0) -> None:
    """One line per strategy of ``table[strategy][n_uav]`` against the fleet size, with the
    95 % intervals of ``ci`` (same units after ``scale``) as error bars."""
    for s in agg.strategies:
        if s in skip:
            continue
        xs = [u for u in agg.uavs if u in table.get(s, {})]
        ys = [table[s][u] for u in xs]
        if not xs:
            continue
        ivs = [(ci or {}).get(s, {}).get(u) for u in xs]
        if ci and all(iv is not None and math.isfinite(iv.low) for iv in ivs):
            lo = [max(0.0, y - iv.low * scale) for y, iv in zip(ys, ivs, strict=True) if iv]
            hi = [max(0.0, iv.high * scale - y) for y, iv in zip(ys, ivs, strict=True) if iv]
            ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o-", lw=1.5, capsize=3, label=_label(s),
                        color=STRATEGY_COLORS.get(s))
        else:
            ax.plot(xs, ys, "o-", lw=1.5, label=_label(s), color=STRATEGY_COLORS.get(s))
    ax.set_xlabel("N_UAV")
    ax.set_xticks(agg.uavs)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def fig11(agg: Aggregate, inf: Inference | None = None) -> Figure:
    """Fig. 11: mean time of 100 global iterations against the fleet size."""
    fig = Figure(figsize=(6.5, 4.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    _line(ax, agg, agg.time100, ci=inf.means.get(("convergence", "time100")) if inf else None)
    ax.set_ylabel("mean time of 100 global iterations (s)")
    ax.set_title("Fig. 11: mean execution time depending on N_UAV")
    return fig


def fig12(agg: Aggregate, inf: Inference | None = None) -> Figure:
    """Fig. 12 a-d: % solved by the global PSO, mean global iterations, % solved by CR-DST and by CR-IIW."""
    fig = Figure(figsize=(11, 8), dpi=DPI, layout="constrained")
    axes = fig.subplots(2, 2)

    def share(stage: str) -> dict[str, dict[int, float]]:
        return {s: {u: v[stage] for u, v in agg.shares.get(s, {}).items()} for s in agg.strategies}

    rates = inf.rates if inf else {}
    _line(axes[0][0], agg, share("global"), ci=rates.get("global"), scale=100.0)
    axes[0][0].set_ylabel("Pct_solv (%)")
    axes[0][0].set_title("(a) cases solved in the global PSO")
    _line(axes[0][1], agg, agg.iters, ci=inf.means.get(("whole", "iter_global")) if inf else None)
    axes[0][1].set_ylabel("N_iter")
    axes[0][1].set_title("(b) mean global PSO iterations per case")
    _line(axes[1][0], agg, share("cr-dst"), skip=("oaat",), ci=rates.get("cr-dst"), scale=100.0)
    axes[1][0].set_ylabel("Pct_solv (%)")
    axes[1][0].set_title("(c) cases solved by CR-DST (none for OAAT: delays are global)")
    _line(axes[1][1], agg, share("cr-iiw"), ci=rates.get("cr-iiw"), scale=100.0)
    axes[1][1].set_ylabel("Pct_solv (%)")
    axes[1][1].set_title("(d) cases solved by CR-IIW")
    for ax in (axes[0][0], axes[1][0], axes[1][1]):
        ax.set_ylim(-3, 103)
    fig.suptitle("Fig. 12: performance of the whole trajectory generation methods (95 % intervals)")
    return fig


def fig_sweep(points: Sequence[SweepPoint], name: str) -> Figure:
    """Solve rate (any stage) against a swept parameter, one panel per fleet size and one pooled,
    with exact 95 % intervals."""
    methods = list(dict.fromkeys(s for pt in points for s in pt.solved))
    sizes = sorted({n for pt in points for s in pt.solved for n in pt.solved[s]}, key=lambda n: (n == ALL, n))
    cols = min(3, len(sizes))
    rows = max(1, math.ceil(len(sizes) / cols))
    fig = Figure(figsize=(4.4 * cols, 3.4 * rows + 0.4), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, n in enumerate(sizes):
        ax = axes[i // cols][i % cols]
        for s in methods:
            pts = [(pt.value, pt.solved[s][n]) for pt in points if n in pt.solved.get(s, {})]
            if not pts:
                continue
            x = [v for v, _ in pts]
            y = [100.0 * iv.value for _, iv in pts]
            lo = [max(0.0, yy - 100.0 * iv.low) for yy, (_, iv) in zip(y, pts, strict=True)]
            hi = [max(0.0, 100.0 * iv.high - yy) for yy, (_, iv) in zip(y, pts, strict=True)]
            ax.errorbar(x, y, yerr=[lo, hi], fmt="o-", lw=1.5, capsize=3, label=_label(s), color=STRATEGY_COLORS.get(s))
        ax.set_title("all fleet sizes" if n == ALL else f"N_UAV = {n}")
        ax.set_xlabel(name)
        ax.set_ylabel("% solved")
        ax.set_ylim(-3, 103)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for j in range(len(sizes), rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    fig.suptitle(f"Solve rate of the whole method against the {name} (exact 95 % intervals)")
    return fig


def write_figures(folder: str | Path, agg: Aggregate, inf: Inference | None = None,
                  sweeps: dict[str, list[SweepPoint]] | None = None) -> list[Path]:
    """Write the figures the aggregate has data for into ``folder`` (PNG, atomically; names:
    :data:`gcs_tau.study.report.FIGURES`): Figs. 10 and 11 with convergence runs, Fig. 12
    with runs of the whole method, one per sweep. Returns the paths written."""
    from gcs_tau.study.inference import SWEEPS

    root = Path(folder)
    out = []
    if any(agg.mean_curve.values()):
        out.append(save_figure(fig10(agg, agg.curve_se), root / FIGURES["fig10"]))
        out.append(save_figure(fig11(agg, inf), root / FIGURES["fig11"]))
    if any(agg.shares.values()):
        out.append(save_figure(fig12(agg, inf), root / FIGURES["fig12"]))
    for param, points in (sweeps or {}).items():
        out.append(save_figure(fig_sweep(points, SWEEPS[param]), root / FIGURES[param]))
    return out
