"""The figure of a plan (``gcs-tau plot PLAN.json``; paper Figs. 9 and 13).

:func:`plan_figure` draws, in 10 axes:

- the 3D trajectories with starts, via points, inserted waypoints, goals and the
  middle point M (the centroid of the first via points, when every vehicle has one),
  and a top view (x-y); for vehicles that fly through their via points (``via_mode:
  pass``), where they passed each one (the closest point, joined to the via point);
- the distance from the most endangered vehicle to every other vehicle over time, with
  the PAZ and safe-distance lines, and the fleet's minimum separation over time;
- per-axis velocity and acceleration of every vehicle against ``vmax`` / ``amax``.

Positions are in the mission frame (m), times on the mission clock (s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.render import DPI, output_format, save_figure
from gcs_tau.plot.series import PlanSeries, sample_plan
from gcs_tau.plot.style import axis_labels, paz_lines, top_view, vehicle_colors, view_3d, xy, xyz

Array = NDArray[np.float64]


@dataclass(frozen=True)
class _Points:
    starts: Array  # (N, 3)
    goals: Array  # (N, 3)
    via: list[Array]  # per vehicle (m_i, 3)
    inserted: list[Array]  # per vehicle: joints that are not via points (CR-IIW waypoints)
    middle: Array | None  # (3,)
    passed: list[tuple[Array, Array]]  # (joint point, closest point) of every pass trajectory's joints


def _route_points(plan: Plan, ids: Sequence[str]) -> _Points:
    trajs = [plan.trajectories[i] for i in ids]
    specs = {v.id: v for v in plan.mission.vehicles}
    starts = np.array([tr.start for tr in trajs])
    goals = np.array([tr.goal for tr in trajs])
    via, inserted = [], []
    for i, tr in zip(ids, trajs, strict=True):
        v = np.array(specs[i].via, dtype=float).reshape(-1, 3) if i in specs else np.zeros((0, 3))
        joints = tr.waypoints[1:-1]
        if len(joints) and len(v):
            d = np.linalg.norm(joints[:, None, :] - v[None, :, :], axis=-1).min(axis=1)
            extra = joints[d > 1e-6]
        else:
            extra = joints
        via.append(v)
        inserted.append(extra)
    middle = np.mean([v[0] for v in via], axis=0) if via and all(len(v) for v in via) else None
    passed = [(tr.waypoints[ps.joint], ps.point) for tr in trajs if tr.via_mode != "stop" for ps in tr.passes()]
    return _Points(starts, goals, via, inserted, middle, passed)


def _draw_routes(ax3: Any, axt: Axes, frame: str, ids: Sequence[str], p: Array, pts: _Points, colors: list[Any]) -> None:
    for k, vid in enumerate(ids):
        x, y, z = xyz(frame, p[k])
        ax3.plot(x, y, z, "-", color=colors[k], lw=1.6, label=vid)
        hx, hy = xy(frame, p[k])
        axt.plot(hx, hy, "-", color=colors[k], lw=1.6)
    groups = [
        ("start", pts.starts, "o", 40),
        ("goal", pts.goals, "*", 90),
        ("via point", np.concatenate(pts.via) if any(len(v) for v in pts.via) else np.zeros((0, 3)), "^", 40),
        ("inserted waypoint", np.concatenate(pts.inserted) if any(len(v) for v in pts.inserted) else np.zeros((0, 3)),
         "X", 40),
    ]
    for name, arr, mk, size in groups:
        if not len(arr):
            continue
        x, y, z = xyz(frame, arr)
        ax3.scatter(x, y, z, marker=mk, s=size, c="k", depthshade=False, label=name)
        hx, hy = xy(frame, arr)
        axt.scatter(hx, hy, marker=mk, s=size, c="k", zorder=3)
    if pts.passed:
        closest = np.array([c for _, c in pts.passed])
        for joint, c in pts.passed:
            seg = np.stack([joint, c])
            ax3.plot(*xyz(frame, seg), "-", color="k", lw=0.8)
            axt.plot(*xy(frame, seg), "-", color="k", lw=0.8)
        x, y, z = xyz(frame, closest)
        ax3.scatter(x, y, z, marker="o", s=18, facecolors="none", edgecolors="k", depthshade=False,
                    label="passed (closest to the via point)")
        hx, hy = xy(frame, closest)
        axt.scatter(hx, hy, marker="o", s=18, facecolors="none", edgecolors="k", zorder=3)
    if pts.middle is not None:
        x, y, z = xyz(frame, pts.middle[None, :])
        ax3.scatter(x, y, z, marker="P", s=120, c="red", depthshade=False, label="middle point M")
        ax3.text(float(x[0]), float(y[0]), float(z[0]), "  M", color="red")
        hx, hy = xy(frame, pts.middle[None, :])
        axt.scatter(hx, hy, marker="P", s=120, c="red", zorder=4)
        axt.annotate("M", (float(hx[0]), float(hy[0])), color="red", xytext=(5, 5), textcoords="offset points")
    for k in range(len(ids)):
        hx, hy = xy(frame, pts.goals[k][None, :])
        axt.annotate(ids[k], (float(hx[0]), float(hy[0])), fontsize=7, xytext=(4, -9), textcoords="offset points")


def _limit_lines(ax: Axes, limit: float, name: str) -> None:
    ax.axhline(limit, color="tab:red", ls="--", lw=1.2, label=f"{name} = {limit:g}")
    ax.axhline(-limit, color="tab:red", ls="--", lw=1.2)


def plan_title(plan: Plan) -> str:
    """``<mission>: <strategy>, <N> vehicles, solved (<stage>)``: the figure's title."""
    state = "solved" if plan.solved else "NOT solved"
    n = len(plan.trajectories)
    return f"{plan.mission.name}: {plan.strategy}, {n} vehicle{'s' if n != 1 else ''}, {state}" + (
        f" ({plan.stage})" if plan.stage else "")


def plan_figure(plan: Plan) -> tuple[Figure, PlanSeries]:
    """The plan figure (10 axes, see the module docstring) and the sampled series behind it."""
    m = plan.mission
    ids = tuple(v.id for v in m.vehicles if v.id in plan.trajectories) or tuple(plan.trajectories)
    trajs = {i: plan.trajectories[i] for i in ids}
    t_end = max([m.arrival_time] + [tr.t_end for tr in trajs.values()])
    danger = 2.0 * m.paz.diameter / 2.0
    s = sample_plan(trajs, t_end, danger)
    pts = _route_points(plan, ids)
    colors = vehicle_colors(len(ids))
    frame = m.frame

    fig = Figure(figsize=(15, 17), dpi=DPI, layout="constrained")
    gs = fig.add_gridspec(4, 3, height_ratios=[1.5, 1.0, 0.8, 0.8])
    ax3 = fig.add_subplot(gs[0, 0:2], projection="3d")
    axt = fig.add_subplot(gs[0, 2])
    axd = fig.add_subplot(gs[1, 0:2])
    axm = fig.add_subplot(gs[1, 2])
    axv = [fig.add_subplot(gs[2, j]) for j in range(3)]
    axa = [fig.add_subplot(gs[3, j], sharex=axv[j]) for j in range(3)]

    _draw_routes(ax3, axt, frame, ids, s.p, pts, colors)
    view_3d(ax3, frame, np.stack(xyz(frame, s.p.reshape(-1, 3)), axis=-1))
    ax3.set_title("4D trajectories (3D)")
    ax3.legend(loc="upper left", fontsize=7, ncol=2 if len(ids) > 8 else 1)
    top_view(axt, frame)
    axt.set_title("top view")

    e = s.endangered
    if len(ids) > 1:
        for k in range(len(ids)):
            if k != e:
                axd.plot(s.t, s.dist[e, k], color=colors[k], lw=1.4, label=f"{ids[e]} - {ids[k]}")
        paz_lines(axd, m)
        k_min = int(np.argmin(s.min_sep))
        axm.plot(s.t, s.min_sep, color="tab:blue", lw=1.6, label="fleet minimum separation")
        axm.plot([s.t[k_min]], [s.min_sep[k_min]], "o", color="tab:blue")
        axm.annotate(f"{s.min_sep[k_min]:.2f} m at {s.t[k_min]:.1f} s", (s.t[k_min], s.min_sep[k_min]),
                     xytext=(6, 8), textcoords="offset points", fontsize=8)
        paz_lines(axm, m)
        top = float(np.nanmax(np.where(np.isfinite(s.min_sep), s.min_sep, np.nan)))
        axm.set_ylim(0.0, max(top, m.paz.diameter) * 1.1)
    else:
        for ax in (axd, axm):
            ax.text(0.5, 0.5, "one vehicle: no separation", ha="center", va="center", transform=ax.transAxes)
    axd.set_title(f"distance from the most endangered vehicle ({ids[e]}) to every other")
    axd.set_xlabel("mission time (s)")
    axd.set_ylabel("distance (m)")
    axd.set_ylim(bottom=0.0)
    if len(ids) > 1:
        axd.legend(fontsize=7, ncol=3, loc="upper right")
    axd.grid(True, alpha=0.3)
    axm.set_title("fleet minimum separation")
    axm.set_xlabel("mission time (s)")
    axm.set_ylabel("distance (m)")
    if len(ids) > 1:
        axm.legend(fontsize=7, loc="upper right")
    axm.grid(True, alpha=0.3)

    names = axis_labels(frame)
    for j in range(3):
        for k in range(len(ids)):
            axv[j].plot(s.t, s.v[k, :, j], color=colors[k], lw=1.0)
            axa[j].plot(s.t, s.a[k, :, j], color=colors[k], lw=1.0)
        axis = names[j].split(" ")[0]
        _limit_lines(axv[j], m.limits.vmax, "vmax (m/s)")
        _limit_lines(axa[j], m.limits.amax, "amax (m/s^2)")
        axv[j].set_title(f"velocity along {axis}")
        axa[j].set_title(f"acceleration along {axis}")
        axv[j].set_ylabel(f"v{axis} (m/s)")
        axa[j].set_ylabel(f"a{axis} (m/s^2)")
        axa[j].set_xlabel("mission time (s)")
        for ax in (axv[j], axa[j]):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(plan_title(plan), fontsize=14)
    return fig, s


def plan_facts(plan: Plan) -> list[tuple[str, str]]:
    """Short key/value facts of the interactive page (its figures show the separation, its table the vehicles)."""
    m = plan.mission
    facts = [("mission", m.name), ("strategy", str(plan.strategy)), ("vehicles", str(len(plan.trajectories))),
             ("solved", str(plan.solved)), ("stage", str(plan.stage)), ("arrival time", f"{m.arrival_time:g} s"),
             ("frame", m.frame.upper())]
    passing = [tr for tr in plan.trajectories.values() if tr.via_mode != "stop"]
    if passing:
        worst = max((ps.distance for tr in passing for ps in tr.passes()), default=0.0)
        facts.append(("via points", f"{len(passing)} vehicle(s) fly through theirs: farthest pass {worst:.3f} m "
                                    f"(via_tolerance {m.via_tolerance:g} m)"))
    facts.append(("limits", f"vmax {m.limits.vmax:g} m/s, amax {m.limits.amax:g} m/s^2 per axis"))
    facts.append(("PAZ", f"D {m.paz.diameter:g} m, L {m.paz.height:g} m; safe distance {m.safe_distance:g} m"))
    return facts


def plot_plan(plan: Plan, out_path: str | Path) -> Path:
    """Draw a plan (see :func:`plan_figure`) to ``out_path`` (``.png``, ``.svg``); ``.html`` is the
    interactive page (:mod:`gcs_tau.plot.interactive`)."""
    if output_format(out_path) == ".html":
        from gcs_tau.plot.interactive import write_page
        from gcs_tau.plot.pagedata import plan_page_data

        return write_page(plan_page_data(plan, plan_title(plan), plan_facts(plan)), out_path)
    fig, _ = plan_figure(plan)
    return save_figure(fig, out_path)
