"""The figure of a flight log folder (``gcs-tau plot LOGDIR``, ``gcs-tau report --plot``; paper Figs. 14 and 15).

:func:`flight_figure` draws planned vs flown tracks (3D and top view), roll, pitch and
thrust from the vehicles' telemetry logs, the tracking error over time and the flown
minimum separation. The folder is read by :func:`gcs_tau.flight.logfolder.load_flight`.

Positions are in the mission frame (m), times on the mission clock (s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gcs_tau.flight.logfolder import FlightData, load_flight
from gcs_tau.flight.summary import interp_positions
from gcs_tau.plot.render import DPI, output_format, save_figure
from gcs_tau.plot.series import MAX_SAMPLES, pairwise_distances, time_grid
from gcs_tau.plot.style import no_data, paz_lines, top_view, vehicle_colors, view_3d, xy, xyz


def flight_figure(data: FlightData) -> Figure:
    """Planned vs flown tracks (3D, top view), roll, pitch, thrust, tracking error and the
    flown minimum separation: 7 axes (paper Figs. 14-15)."""
    plan = data.plan
    m = plan.mission
    ids = tuple(plan.trajectories)
    colors = vehicle_colors(len(ids))
    frame = m.frame
    t_end = max([m.arrival_time] + [tr.t_end for tr in plan.trajectories.values()])
    t_plan = time_grid(t_end)
    planned = {i: plan.trajectories[i].state(t_plan)[0] for i in ids}

    fig = Figure(figsize=(15, 14), dpi=DPI, layout="constrained")
    gs = fig.add_gridspec(3, 3, height_ratios=[1.4, 0.8, 0.8])
    ax3 = fig.add_subplot(gs[0, 0:2], projection="3d")
    axt = fig.add_subplot(gs[0, 2])
    axr = fig.add_subplot(gs[1, 0])
    axp = fig.add_subplot(gs[1, 1], sharex=axr)
    axh = fig.add_subplot(gs[1, 2], sharex=axr)
    axe = fig.add_subplot(gs[2, 0:2])
    axs = fig.add_subplot(gs[2, 2])

    allp = [np.stack(xyz(frame, planned[i]), axis=-1) for i in ids]
    for k, vid in enumerate(ids):
        x, y, z = xyz(frame, planned[vid])
        ax3.plot(x, y, z, "--", color=colors[k], lw=1.2)
        hx, hy = xy(frame, planned[vid])
        axt.plot(hx, hy, "--", color=colors[k], lw=1.2)
        tr = data.tracks.get(vid)
        if tr is not None and len(tr.t):
            sel = tr.t >= 0.0
            flown = tr.pos[sel] if sel.any() else tr.pos
            x, y, z = xyz(frame, flown)
            ax3.plot(x, y, z, "-", color=colors[k], lw=1.6, label=vid)
            hx, hy = xy(frame, flown)
            axt.plot(hx, hy, "-", color=colors[k], lw=1.6)
            allp.append(np.stack(xyz(frame, flown), axis=-1))
    starts = np.array([plan.trajectories[i].start for i in ids])
    goals = np.array([plan.trajectories[i].goal for i in ids])
    for arr, mk, name in ((starts, "o", "start"), (goals, "*", "goal")):
        x, y, z = xyz(frame, arr)
        ax3.scatter(x, y, z, marker=mk, s=50, c="k", depthshade=False, label=name)
        hx, hy = xy(frame, arr)
        axt.scatter(hx, hy, marker=mk, s=50, c="k", zorder=3)
    ax3.plot([], [], "k--", lw=1.2, label="planned")
    ax3.plot([], [], "k-", lw=1.6, label="flown")
    view_3d(ax3, frame, np.concatenate(allp))
    ax3.legend(loc="upper left", fontsize=7, ncol=2 if len(ids) > 8 else 1)
    ax3.set_title("planned (dashed) vs flown (solid) tracks")
    top_view(axt, frame)
    axt.set_title("top view: planned vs flown")

    tlabel = "mission time (s)" if data.clock_known else "time since the log began (s)"
    sources = sorted({tel.thrust_source for tel in data.telemetry.values() if tel.thrust_source})
    for k, vid in enumerate(ids):
        tel = data.telemetry.get(vid)
        if tel is None:
            continue
        axr.plot(tel.t_att, np.degrees(tel.roll), color=colors[k], lw=1.0, label=vid)
        axp.plot(tel.t_att, np.degrees(tel.pitch), color=colors[k], lw=1.0, label=vid)
        if tel.thrust.size:
            axh.plot(tel.t_thr, tel.thrust, color=colors[k], lw=1.0, label=vid)
    for ax, name, unit in ((axr, "roll", "deg"), (axp, "pitch", "deg"), (axh, "thrust", "%")):
        ax.set_title(name + (f" ({', '.join(sources)})" if name == "thrust" and sources else ""))
        ax.set_xlabel(tlabel)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        if data.clock_known:
            ax.axvline(0.0, color="0.5", lw=0.8)
            ax.axvline(m.arrival_time, color="0.5", lw=0.8)
    if not data.telemetry:
        for ax in (axr, axp, axh):
            no_data(ax, "no .tlog in the log folder")
    elif not sources:
        no_data(axh, "no thrust telemetry (VFR_HUD or ATTITUDE_TARGET) in the .tlog")

    worst = None
    for k, vid in enumerate(ids):
        tr = data.tracks.get(vid)
        if tr is None or not len(tr.t):
            continue
        sel = (tr.t >= 0.0) & (tr.t <= t_end)
        if not sel.any():
            continue
        err = np.linalg.norm(tr.pos[sel] - plan.trajectories[vid].state(tr.t[sel])[0], axis=-1)
        axe.plot(tr.t[sel], err, color=colors[k], lw=1.2, label=vid)
        worst = max(worst or 0.0, float(err.max()))
    limit = data.summary.get("tracking_limit")
    if isinstance(limit, (int, float)):
        axe.axhline(float(limit), color="tab:red", ls="--", lw=1.2, label=f"abort limit {limit:g} m")
    axe.set_title("tracking error (flown - planned at the same mission time)" +
                  (f", worst {worst:.2f} m" if worst is not None else ""))
    axe.set_xlabel("mission time (s)")
    axe.set_ylabel("error (m)")
    axe.set_ylim(bottom=0.0)
    axe.grid(True, alpha=0.3)
    if worst is None:
        no_data(axe, "no telemetry during the mission")
    else:
        axe.legend(fontsize=7, ncol=4, loc="upper right")

    psep = pairwise_distances(np.stack([planned[i] for i in ids])).min(axis=(0, 1)) if len(ids) > 1 else None
    if psep is not None:
        axs.plot(t_plan, psep, "--", color="0.4", lw=1.2, label="planned")
    # flown: tracks that cover some of the mission, on the window they all cover
    usable = {v: tr for v, tr in data.tracks.items() if np.count_nonzero(tr.t >= 0.0) >= 2}
    lo = max([0.0] + [float(tr.t[0]) for tr in usable.values()])
    hi = min([float(tr.t[-1]) for tr in usable.values()] or [0.0])
    if len(usable) >= 2 and hi > lo:
        grid = np.linspace(lo, hi, int(min(MAX_SAMPLES, max(201, (hi - lo) / 0.05))))
        pos = np.stack([interp_positions(tr.t, tr.pos, grid) for tr in usable.values()])
        sep = pairwise_distances(pos).min(axis=(0, 1))
        axs.plot(grid, sep, color="tab:blue", lw=1.5, label=f"flown ({len(usable)} of {len(ids)} vehicles)"
                 if len(usable) < len(ids) else "flown")
        k = int(np.argmin(sep))
        axs.plot([grid[k]], [sep[k]], "o", color="tab:blue")
        axs.annotate(f"{sep[k]:.2f} m at {grid[k]:.1f} s", (grid[k], sep[k]), xytext=(6, 8),
                     textcoords="offset points", fontsize=8)
        axs.set_ylim(0.0, max(float(np.max(sep)), m.paz.diameter) * 1.1)
    else:
        no_data(axs, "no two tracks cover the mission together")
    paz_lines(axs, m)
    axs.set_title("fleet minimum separation")
    axs.set_xlabel("mission time (s)")
    axs.set_ylabel("distance (m)")
    axs.grid(True, alpha=0.3)
    axs.legend(fontsize=7, loc="upper right")
    status = data.summary.get("status", "unknown status")
    reason = data.summary.get("abort_reason") or data.summary.get("reason")
    fig.suptitle(f"flight of {m.name}: {len(ids)} vehicles, {plan.strategy}, {status}" +
                 (f" ({reason})" if reason else ""), fontsize=14)
    return fig


def flight_facts(data: FlightData) -> list[tuple[str, str]]:
    """Short key/value facts of a flight for the HTML page."""
    s = data.summary
    facts = [("mission", data.plan.mission.name), ("status", str(s.get("status", "unknown")))]
    if s.get("abort_reason"):
        facts.append(("abort reason", str(s["abort_reason"])))
    sep = s.get("min_separation")
    if isinstance(sep, dict) and sep.get("value") is not None:
        facts.append(("flown minimum separation",
                      f"{sep['value']:.3f} m at t = {sep.get('t', 0.0):.2f} s ({'-'.join(sep.get('pair', []))})"))
    if s.get("arrival_spread") is not None:
        facts.append(("arrival spread", f"{s['arrival_spread']:.3f} s"))
    for vid, v in (s.get("vehicles") or {}).items():
        if isinstance(v, dict) and v.get("peak_tracking_error") is not None:
            facts.append((f"{vid} peak tracking error", f"{v['peak_tracking_error']:.3f} m"))
    sources = sorted({t.thrust_source for t in data.telemetry.values() if t.thrust_source})
    facts.append(("thrust from", ", ".join(sources) or "not in the telemetry"))
    return facts


def plot_flight(logdir: str | Path, out_path: str | Path) -> Path:
    """Draw a flight log folder (see :func:`flight_figure`) to ``out_path`` (``.png``, ``.svg``); ``.html``
    is the interactive page (:mod:`gcs_tau.plot.interactive`)."""
    fmt = output_format(out_path)
    data = load_flight(logdir)
    if fmt == ".html":
        from gcs_tau.plot.interactive import write_page
        from gcs_tau.plot.pagedata import flight_page_data

        title = f"flight of {data.plan.mission.name}: {data.summary.get('status', 'unknown status')}"
        return write_page(flight_page_data(data.plan, data.tracks, data.summary, title, flight_facts(data)), out_path)
    fig = flight_figure(data)
    return save_figure(fig, out_path)
