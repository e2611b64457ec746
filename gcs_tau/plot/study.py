"""The figures of the paper's study (``gcs-tau bench paper``): Figs. 10, 11 and 12 a-d.

Drawn from a campaign's :class:`~gcs_tau.study.records.Aggregate`; the tables beside them
are in ``summary.md`` (:mod:`gcs_tau.study.report`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from gcs_tau.plot.render import DPI, save_figure
from gcs_tau.study.records import Aggregate
from gcs_tau.study.report import FIGURES
from gcs_tau.study.scenario import STRATEGY_LABELS

STRATEGY_COLORS: dict[str, str] = {"oaat": "tab:blue", "tau-g": "tab:orange", "tau-j": "tab:purple", "tau-h": "tab:green",
                                   "tau-h-pass": "tab:red"}
"""One colour per method in every figure."""


def _label(strategy: str) -> str:
    return STRATEGY_LABELS.get(strategy, strategy)


def fig10(agg: Aggregate) -> Figure:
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
                ax.plot(agg.mean_curve[s][u], lw=1.5, label=_label(s), color=STRATEGY_COLORS.get(s))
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


def _line(ax: Any, agg: Aggregate, table: dict[str, dict[int, float]], *, skip: Sequence[str] = ()) -> None:
    """One line per strategy of ``table[strategy][n_uav]`` against the fleet size."""
    for s in agg.strategies:
        if s in skip:
            continue
        xs = [u for u in agg.uavs if u in table.get(s, {})]
        ys = [table[s][u] for u in xs]
        if xs:
            ax.plot(xs, ys, "o-", lw=1.5, label=_label(s), color=STRATEGY_COLORS.get(s))
    ax.set_xlabel("N_UAV")
    ax.set_xticks(agg.uavs)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def fig11(agg: Aggregate) -> Figure:
    """Fig. 11: mean time of 100 global iterations against the fleet size."""
    fig = Figure(figsize=(6.5, 4.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    _line(ax, agg, agg.time100)
    ax.set_ylabel("mean time of 100 global iterations (s)")
    ax.set_title("Fig. 11: mean execution time depending on N_UAV")
    return fig


def fig12(agg: Aggregate) -> Figure:
    """Fig. 12 a-d: % solved by the global PSO, mean global iterations, % solved by CR-DST and by CR-IIW."""
    fig = Figure(figsize=(11, 8), dpi=DPI, layout="constrained")
    axes = fig.subplots(2, 2)

    def share(stage: str) -> dict[str, dict[int, float]]:
        return {s: {u: v[stage] for u, v in agg.shares.get(s, {}).items()} for s in agg.strategies}

    _line(axes[0][0], agg, share("global"))
    axes[0][0].set_ylabel("Pct_solv (%)")
    axes[0][0].set_title("(a) cases solved in the global PSO")
    _line(axes[0][1], agg, agg.iters)
    axes[0][1].set_ylabel("N_iter")
    axes[0][1].set_title("(b) mean global PSO iterations per case")
    _line(axes[1][0], agg, share("cr-dst"), skip=("oaat",))
    axes[1][0].set_ylabel("Pct_solv (%)")
    axes[1][0].set_title("(c) cases solved by CR-DST (none for OAAT: delays are global)")
    _line(axes[1][1], agg, share("cr-iiw"))
    axes[1][1].set_ylabel("Pct_solv (%)")
    axes[1][1].set_title("(d) cases solved by CR-IIW")
    for ax in (axes[0][0], axes[1][0], axes[1][1]):
        ax.set_ylim(-3, 103)
    fig.suptitle("Fig. 12: performance of the whole trajectory generation methods")
    return fig


def write_figures(folder: str | Path, agg: Aggregate) -> list[Path]:
    """Write the figures the aggregate has data for into ``folder`` (PNG, atomically; names:
    :data:`gcs_tau.study.report.FIGURES`): Figs. 10 and 11 with convergence runs, Fig. 12
    with runs of the whole method. Returns the paths written."""
    root = Path(folder)
    out = []
    if any(agg.mean_curve.values()):
        out.append(save_figure(fig10(agg), root / FIGURES["fig10"]))
        out.append(save_figure(fig11(agg), root / FIGURES["fig11"]))
    if any(agg.shares.values()):
        out.append(save_figure(fig12(agg), root / FIGURES["fig12"]))
    return out
