"""Figures of plans and flights (``gcs-tau plot``): PNG, SVG or a self-contained HTML page.

Rendering uses matplotlib's object-oriented API (:class:`matplotlib.figure.Figure` drawn
by the Agg/SVG canvases), never ``pyplot``: nothing needs a display, no global backend is
switched, and a GUI program importing gcs-tau keeps its own backend.

:func:`plot_plan` draws, for a plan (paper Figs. 9 and 13):

- the 3D trajectories with starts, via points, inserted waypoints, goals and the
  middle point M (the centroid of the first via points, when every vehicle has one),
  and a top view (x-y);
- the distance from the most endangered vehicle to every other vehicle over time, with
  the PAZ and safe-distance lines, and the fleet's minimum separation over time;
- per-axis velocity and acceleration of every vehicle against ``vmax`` / ``amax``.

:func:`plot_flight` draws, for a flight log folder (paper Figs. 14 and 15): planned vs
flown tracks (3D and top view), roll, pitch and thrust from the vehicles' telemetry
logs, the tracking error over time and the flown minimum separation.

Positions are in the mission frame (m), times on the mission clock (s).
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.core.fileio import atomic_write_bytes
from gcs_tau.core.trajectory import Trajectory, stack_states

Array = NDArray[np.float64]

FORMATS: tuple[str, ...] = (".png", ".svg", ".html")
"""Output formats, chosen by the output file's suffix."""

DPI = 100
MAX_SAMPLES = 4001
"""Time samples per curve (the grid step is at most 0.05 s below this)."""


# --------------------------------------------------------------------------- pure series


@dataclass(frozen=True)
class PlanSeries:
    """A plan sampled on a common time grid.

    ``ids`` (N,); ``t`` (S,) s; ``p``, ``v``, ``a`` (N, S, 3) mission frame; ``dist``
    (N, N, S) Euclidean distances (m, ``inf`` on the diagonal); ``min_sep`` (S,) the
    fleet's minimum separation at each time; ``endangered`` index of the most endangered
    vehicle (see :func:`most_endangered`).
    """

    ids: tuple[str, ...]
    t: Array
    p: Array
    v: Array
    a: Array
    dist: Array
    min_sep: Array
    endangered: int


def time_grid(t_end: float, max_samples: int = MAX_SAMPLES, step: float = 0.05) -> Array:
    """Grid on ``[0, t_end]`` (s) with step ``<= step`` s, at most ``max_samples`` points."""
    if not t_end > 0.0:
        return np.array([0.0, 1.0])
    n = int(min(max_samples, max(201, math.ceil(t_end / step) + 1)))
    return np.linspace(0.0, float(t_end), n)


def pairwise_distances(p: Array) -> Array:
    """``p`` (N, S, 3) -> Euclidean distances (N, N, S), ``inf`` on the diagonal."""
    d = np.linalg.norm(p[:, None, :, :] - p[None, :, :, :], axis=-1)
    idx = np.arange(p.shape[0])
    d[idx, idx, :] = np.inf
    return d


def most_endangered(dist: Array, t: Array, danger: float) -> int:
    """Index of the most endangered vehicle.

    The vehicle whose closest approach to any other vehicle is the smallest; the two
    vehicles of the closest pair tie, and the tie goes to the one that spends more time
    within ``danger`` m of some other vehicle (then the lower index). ``dist`` (N, N, S),
    ``t`` (S,).
    """
    n = dist.shape[0]
    if n < 2:
        return 0
    closest = dist.min(axis=(1, 2))  # (N,)
    near = (dist.min(axis=1) < danger).astype(float)  # (N, S)
    dt = np.gradient(t) if t.size > 1 else np.ones_like(t)
    exposure = near @ dt  # s spent within `danger` of someone
    best = np.flatnonzero(np.isclose(closest, closest.min(), rtol=1e-9, atol=1e-9))
    return int(best[np.argmax(exposure[best])])


def sample_plan(trajectories: Mapping[str, Trajectory], t_end: float, danger: float) -> PlanSeries:
    """Sample every trajectory on :func:`time_grid` of ``[0, t_end]`` (vehicle order of the mapping)."""
    ids = tuple(trajectories)
    t = time_grid(t_end)
    p, v, a = stack_states([trajectories[i] for i in ids], t)
    dist = pairwise_distances(p)
    min_sep = dist.min(axis=(0, 1)) if len(ids) > 1 else np.full(t.shape, np.inf)
    return PlanSeries(ids, t, p, v, a, dist, min_sep, most_endangered(dist, t, danger))


# --------------------------------------------------------------------------- styling helpers


def _colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20" if n <= 20 else "turbo"]
    if n <= 20:
        return [cmap(i % cmap.N) for i in range(n)]
    return [cmap(x) for x in np.linspace(0.0, 1.0, n)]


def axis_labels(frame: str) -> tuple[str, str, str]:
    """Axis labels of the mission frame (``enu`` or ``ned``)."""
    if frame == "ned":
        return ("x north (m)", "y east (m)", "z down (m)")
    return ("x east (m)", "y north (m)", "z up (m)")


def _top_view(ax: Axes, frame: str) -> None:
    """Top view: x right, y up for ENU; for NED north (x) is up and east (y) right."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def _xy(frame: str, pts: Array) -> tuple[Array, Array]:
    """Horizontal coordinates for a map-like top view: (east, north)."""
    pts = np.asarray(pts)
    if frame == "ned":
        return pts[..., 1], pts[..., 0]
    return pts[..., 0], pts[..., 1]


def _top_labels(frame: str) -> tuple[str, str]:
    return ("y east (m)", "x north (m)") if frame == "ned" else ("x east (m)", "y north (m)")


def _xyz(frame: str, pts: Array) -> tuple[Array, Array, Array]:
    """3D coordinates with up as the vertical axis: (east, north, up)."""
    pts = np.asarray(pts)
    if frame == "ned":
        return pts[..., 1], pts[..., 0], -pts[..., 2]
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _labels3d(frame: str) -> tuple[str, str, str]:
    return ("y east (m)", "x north (m)", "up = -z (m)") if frame == "ned" else axis_labels(frame)


def _equal_3d(ax: Any, pts: Array) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = max(float(np.max(hi - lo)), 1.0)
    mid = (lo + hi) / 2.0
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    ax.set_box_aspect((1, 1, 1))


# --------------------------------------------------------------------------- plan figure


@dataclass(frozen=True)
class _Points:
    starts: Array  # (N, 3)
    goals: Array  # (N, 3)
    via: list[Array]  # per vehicle (m_i, 3)
    inserted: list[Array]  # per vehicle: joints that are not via points (CR-IIW waypoints)
    middle: Array | None  # (3,)


def _route_points(plan: Any, ids: Sequence[str]) -> _Points:
    trajs = [plan.trajectories[i] for i in ids]
    specs = {v.id: v for v in plan.mission.vehicles}
    starts = np.array([tr.start for tr in trajs])
    goals = np.array([tr.goal for tr in trajs])
    via, inserted = [], []
    for i, tr in zip(ids, trajs):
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
    return _Points(starts, goals, via, inserted, middle)


def _draw_routes(ax3: Any, axt: Axes, frame: str, ids: Sequence[str], p: Array, pts: _Points, colors: list[Any],
                 *, label_suffix: str = "", style: str = "-", lw: float = 1.6, markers: bool = True) -> None:
    for k, vid in enumerate(ids):
        x, y, z = _xyz(frame, p[k])
        ax3.plot(x, y, z, style, color=colors[k], lw=lw, label=f"{vid}{label_suffix}")
        hx, hy = _xy(frame, p[k])
        axt.plot(hx, hy, style, color=colors[k], lw=lw)
    if not markers:
        return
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
        x, y, z = _xyz(frame, arr)
        ax3.scatter(x, y, z, marker=mk, s=size, c="k", depthshade=False, label=name)
        hx, hy = _xy(frame, arr)
        axt.scatter(hx, hy, marker=mk, s=size, c="k", zorder=3)
    if pts.middle is not None:
        x, y, z = _xyz(frame, pts.middle[None, :])
        ax3.scatter(x, y, z, marker="P", s=120, c="red", depthshade=False, label="middle point M")
        ax3.text(float(x[0]), float(y[0]), float(z[0]), "  M", color="red")
        hx, hy = _xy(frame, pts.middle[None, :])
        axt.scatter(hx, hy, marker="P", s=120, c="red", zorder=4)
        axt.annotate("M", (float(hx[0]), float(hy[0])), color="red", xytext=(5, 5), textcoords="offset points")
    for k in range(len(ids)):
        hx, hy = _xy(frame, pts.goals[k][None, :])
        axt.annotate(ids[k], (float(hx[0]), float(hy[0])), fontsize=7, xytext=(4, -9), textcoords="offset points")


def _paz_lines(ax: Axes, mission: Any) -> None:
    D, L = mission.paz.diameter, mission.paz.height
    ax.axhline(D / 2.0, color="tab:red", ls="--", lw=1.2, label=f"PAZ radius D/2 = {D / 2:g} m")
    if not math.isclose(D, L):
        ax.axhline(L / 2.0, color="tab:red", ls=":", lw=1.2, label=f"PAZ half-height L/2 = {L / 2:g} m")
    ax.axhline(mission.safe_distance, color="k", ls="--", lw=2.0, label=f"safe distance {mission.safe_distance:g} m")


def _limit_lines(ax: Axes, limit: float, name: str) -> None:
    ax.axhline(limit, color="tab:red", ls="--", lw=1.2, label=f"{name} = {limit:g}")
    ax.axhline(-limit, color="tab:red", ls="--", lw=1.2)


def _title(plan: Any) -> str:
    state = "solved" if getattr(plan, "solved", True) else "NOT solved"
    stage = getattr(plan, "stage", None)
    n = len(plan.trajectories)
    return f"{plan.mission.name}: {plan.strategy}, {n} vehicle{'s' if n != 1 else ''}, {state}" + (
        f" ({stage})" if stage else "")


def plan_figure(plan: Any) -> tuple[Figure, PlanSeries]:
    """The plan figure (10 axes, see the module docstring) and the sampled series behind it.

    ``plan``: a :class:`gcs_tau.planning.planfile.Plan` (any object with ``mission``,
    ``strategy``, ``trajectories`` mapping id -> :class:`Trajectory`, optionally
    ``solved`` and ``stage``).
    """
    m = plan.mission
    ids = tuple(v.id for v in m.vehicles if v.id in plan.trajectories) or tuple(plan.trajectories)
    trajs = {i: plan.trajectories[i] for i in ids}
    t_end = max([m.arrival_time] + [tr.t_end for tr in trajs.values()])
    danger = 2.0 * m.paz.diameter / 2.0
    s = sample_plan(trajs, t_end, danger)
    pts = _route_points(plan, ids)
    colors = _colors(len(ids))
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
    lx, ly, lz = _labels3d(frame)
    ax3.set_xlabel(lx)
    ax3.set_ylabel(ly)
    ax3.set_zlabel(lz)
    allp = np.stack(_xyz(frame, s.p.reshape(-1, 3)), axis=-1)
    _equal_3d(ax3, allp)
    ax3.set_title("4D trajectories (3D)")
    ax3.legend(loc="upper left", fontsize=7, ncol=2 if len(ids) > 8 else 1)
    _top_view(axt, frame)
    tx, ty = _top_labels(frame)
    axt.set_xlabel(tx)
    axt.set_ylabel(ty)
    axt.set_title("top view")

    e = s.endangered
    if len(ids) > 1:
        for k in range(len(ids)):
            if k != e:
                axd.plot(s.t, s.dist[e, k], color=colors[k], lw=1.4, label=f"{ids[e]} - {ids[k]}")
        _paz_lines(axd, m)
        k_min = int(np.argmin(s.min_sep))
        axm.plot(s.t, s.min_sep, color="tab:blue", lw=1.6, label="fleet minimum separation")
        axm.plot([s.t[k_min]], [s.min_sep[k_min]], "o", color="tab:blue")
        axm.annotate(f"{s.min_sep[k_min]:.2f} m at {s.t[k_min]:.1f} s", (s.t[k_min], s.min_sep[k_min]),
                     xytext=(6, 8), textcoords="offset points", fontsize=8)
        _paz_lines(axm, m)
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
    fig.suptitle(_title(plan), fontsize=14)
    return fig, s


def plan_facts(plan: Any, series: PlanSeries) -> list[tuple[str, str]]:
    """Short key/value facts shown in the HTML page."""
    m = plan.mission
    facts = [("mission", m.name), ("strategy", str(plan.strategy)), ("vehicles", str(len(series.ids))),
             ("solved", str(getattr(plan, "solved", ""))), ("stage", str(getattr(plan, "stage", ""))),
             ("arrival time", f"{m.arrival_time:g} s")]
    if len(series.ids) > 1:
        k = int(np.argmin(series.min_sep))
        facts.append(("minimum separation (sampled)", f"{series.min_sep[k]:.3f} m at t = {series.t[k]:.2f} s"))
        facts.append(("most endangered vehicle", series.ids[series.endangered]))
    facts.append(("limits", f"vmax {m.limits.vmax:g} m/s, amax {m.limits.amax:g} m/s^2 per axis"))
    facts.append(("PAZ", f"D {m.paz.diameter:g} m, L {m.paz.height:g} m; safe distance {m.safe_distance:g} m"))
    return facts


# --------------------------------------------------------------------------- output


def output_format(out_path: str | Path) -> str:
    """The output format of ``out_path`` from its suffix; ``InputError`` if unsupported."""
    suffix = Path(out_path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"output {str(out_path)!r}: unsupported file type {suffix or '(none)'!r}; "
                         f"expected one of {', '.join(FORMATS)}")
    return suffix


def render(fig: Figure, fmt: str) -> bytes:
    """Figure -> bytes of ``.png`` or ``.svg`` (metadata without dates, so output is reproducible)."""
    buf = io.BytesIO()
    if fmt == ".svg":
        fig.savefig(buf, format="svg", metadata={"Date": None})
    else:
        fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def html_page(title: str, png: bytes, facts: Sequence[tuple[str, str]]) -> str:
    """A self-contained HTML page: the facts as a table and the PNG embedded as a data URI."""
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in facts)
    data = base64.b64encode(png).decode("ascii")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{html.escape(title)}</title>\n"
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;margin-bottom:1em}"
        "th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}img{max-width:100%}</style>\n"
        "</head>\n<body>\n"
        f"<h1>{html.escape(title)}</h1>\n<table>\n{rows}\n</table>\n"
        f"<img alt=\"{html.escape(title)}\" src=\"data:image/png;base64,{data}\">\n"
        "<p><small>made by gcs-tau plot</small></p>\n</body>\n</html>\n"
    )


def save_figure(fig: Figure, out_path: str | Path, title: str, facts: Sequence[tuple[str, str]]) -> Path:
    """Write ``fig`` to ``out_path`` (format from the suffix), atomically; returns the path."""
    out = Path(out_path)
    fmt = output_format(out)
    if fmt == ".html":
        data = html_page(title, render(fig, ".png"), facts).encode("utf-8")
    else:
        data = render(fig, fmt)
    atomic_write_bytes(out, data)
    return out


def plot_plan(plan: Any, out_path: str | Path) -> Path:
    """Draw a plan (see :func:`plan_figure`) to ``out_path`` (``.png``, ``.svg`` or ``.html``)."""
    output_format(out_path)
    fig, series = plan_figure(plan)
    return save_figure(fig, out_path, _title(plan), plan_facts(plan, series))


# --------------------------------------------------------------------------- flight logs


@dataclass(frozen=True)
class Telemetry:
    """Attitude and thrust of one vehicle from its ``.tlog``, on the mission clock.

    ``t_att`` (n,) s, ``roll``/``pitch`` (n,) rad (ATTITUDE); ``t_thr`` (m,) s, ``thrust``
    (m,) percent (VFR_HUD.throttle, as ArduPilot and PX4 report it; ATTITUDE_TARGET.thrust
    x 100 when no VFR_HUD is logged); ``thrust_source`` names the message used ("" if none).
    """

    t_att: Array
    roll: Array
    pitch: Array
    t_thr: Array
    thrust: Array
    thrust_source: str


@dataclass(frozen=True)
class FlightData:
    """Everything :func:`flight_figure` draws, read from a log folder."""

    plan: Any
    tracks: dict[str, Any]  # id -> gcs_tau.flight.log.Track
    telemetry: dict[str, Telemetry]
    summary: dict[str, Any]
    clock_known: bool
    """True when the tlog times could be put on the mission clock (the flight reached its epoch)."""


def mission_clock(events: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> tuple[float, float] | None:
    """``(epoch_unix, speedup)`` of a flight: mission time = ``(unix - epoch_unix) * speedup``.

    From the ``epoch`` event and the flight options (``speedup`` 1 for real vehicles);
    None when the flight never reached its synchronised start.
    """
    speedup = float((summary.get("options") or {}).get("speedup") or 1.0)
    for ev in events:
        if ev.get("event") == "start" and isinstance(ev.get("options"), dict):
            speedup = float(ev["options"].get("speedup") or speedup)
    for ev in events:
        if ev.get("event") == "epoch" and ev.get("epoch_unix") is not None:
            return float(ev["epoch_unix"]), speedup
    return None


def read_tlog(path: str | Path, clock: tuple[float, float] | None) -> Telemetry:
    """Roll, pitch (ATTITUDE) and thrust (VFR_HUD, else ATTITUDE_TARGET) from a ``.tlog``.

    Times: mission clock when ``clock`` is given, else seconds since the first record.
    """
    from gcs_tau.mavlink.dialect import mavutil

    att_t, roll, pitch, thr_t, thr, tgt_t, tgt = [], [], [], [], [], [], []
    conn = mavutil.mavlink_connection(str(path))
    try:
        while True:
            msg = conn.recv_match(type=["ATTITUDE", "VFR_HUD", "ATTITUDE_TARGET"], blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            ts = float(getattr(msg, "_timestamp", 0.0))
            if kind == "ATTITUDE":
                att_t.append(ts)
                roll.append(msg.roll)
                pitch.append(msg.pitch)
            elif kind == "VFR_HUD":
                thr_t.append(ts)
                thr.append(float(msg.throttle))
            else:
                tgt_t.append(ts)
                tgt.append(100.0 * float(msg.thrust))
    finally:
        conn.close()
    source = "VFR_HUD.throttle" if thr else ("ATTITUDE_TARGET.thrust" if tgt else "")
    if not thr:
        thr_t, thr = tgt_t, tgt
    t0 = min([x[0] for x in (att_t, thr_t) if x] or [0.0])

    def clocked(ts: list[float]) -> Array:
        a = np.asarray(ts, dtype=float)
        return (a - clock[0]) * clock[1] if clock else a - t0

    return Telemetry(clocked(att_t), np.asarray(roll, float), np.asarray(pitch, float), clocked(thr_t),
                     np.asarray(thr, float), source)


def load_flight(logdir: str | Path) -> FlightData:
    """Read a flight log folder (layout: :mod:`gcs_tau.flight.log`); ``InputError`` if it is not one."""
    from gcs_tau.flight import log as flightlog
    from gcs_tau.planning.planfile import load_plan

    root = Path(logdir)
    if not root.is_dir():
        raise InputError(f"{logdir}: not a folder")
    if not (root / flightlog.PLAN).exists():
        raise InputError(f"{logdir}: not a flight log folder (no {flightlog.PLAN}; see gcs-tau fly --log)")
    plan = load_plan(root / flightlog.PLAN)
    summary: dict[str, Any] = {}
    if (root / flightlog.SUMMARY).exists():
        try:
            summary = flightlog.read_summary(root)
        except (OSError, ValueError) as err:
            raise InputError(f"{root / flightlog.SUMMARY}: unreadable flight summary: {err}") from None
    clock = mission_clock(flightlog.read_events(root), summary)
    tracks, telemetry = {}, {}
    for vid in plan.trajectories:
        tp = root / "track" / f"{vid}.csv"
        if tp.exists():
            tracks[vid] = flightlog.read_track(tp)
        tl = root / f"{vid}.tlog"
        if tl.exists():
            telemetry[vid] = read_tlog(tl, clock)
    return FlightData(plan, tracks, telemetry, summary, clock is not None)


def _no_data(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def flight_figure(data: FlightData) -> Figure:
    """Planned vs flown tracks (3D, top view), roll, pitch, thrust, tracking error and the
    flown minimum separation: 7 axes (paper Figs. 14-15)."""
    from gcs_tau.flight.summary import interp_positions

    plan = data.plan
    m = plan.mission
    ids = tuple(plan.trajectories)
    colors = _colors(len(ids))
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

    allp = [np.stack(_xyz(frame, planned[i]), axis=-1) for i in ids]
    for k, vid in enumerate(ids):
        x, y, z = _xyz(frame, planned[vid])
        ax3.plot(x, y, z, "--", color=colors[k], lw=1.2)
        hx, hy = _xy(frame, planned[vid])
        axt.plot(hx, hy, "--", color=colors[k], lw=1.2)
        tr = data.tracks.get(vid)
        if tr is not None and len(tr.t):
            sel = tr.t >= 0.0
            flown = tr.pos[sel] if sel.any() else tr.pos
            x, y, z = _xyz(frame, flown)
            ax3.plot(x, y, z, "-", color=colors[k], lw=1.6, label=vid)
            hx, hy = _xy(frame, flown)
            axt.plot(hx, hy, "-", color=colors[k], lw=1.6)
            allp.append(np.stack(_xyz(frame, flown), axis=-1))
    starts = np.array([plan.trajectories[i].start for i in ids])
    goals = np.array([plan.trajectories[i].goal for i in ids])
    for arr, mk, name in ((starts, "o", "start"), (goals, "*", "goal")):
        x, y, z = _xyz(frame, arr)
        ax3.scatter(x, y, z, marker=mk, s=50, c="k", depthshade=False, label=name)
        hx, hy = _xy(frame, arr)
        axt.scatter(hx, hy, marker=mk, s=50, c="k", zorder=3)
    ax3.plot([], [], "k--", lw=1.2, label="planned")
    ax3.plot([], [], "k-", lw=1.6, label="flown")
    lx, ly, lz = _labels3d(frame)
    ax3.set_xlabel(lx)
    ax3.set_ylabel(ly)
    ax3.set_zlabel(lz)
    _equal_3d(ax3, np.concatenate(allp))
    ax3.legend(loc="upper left", fontsize=7, ncol=2 if len(ids) > 8 else 1)
    ax3.set_title("planned (dashed) vs flown (solid) tracks")
    _top_view(axt, frame)
    tx, ty = _top_labels(frame)
    axt.set_xlabel(tx)
    axt.set_ylabel(ty)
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
            _no_data(ax, "no .tlog in the log folder")
    elif not sources:
        _no_data(axh, "no thrust telemetry (VFR_HUD or ATTITUDE_TARGET) in the .tlog")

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
        _no_data(axe, "no telemetry during the mission")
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
        _no_data(axs, "no two tracks cover the mission together")
    _paz_lines(axs, m)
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
        if isinstance(v, dict) and v.get("max_tracking_error") is not None:
            facts.append((f"{vid} max tracking error", f"{v['max_tracking_error']:.3f} m"))
    sources = sorted({t.thrust_source for t in data.telemetry.values() if t.thrust_source})
    facts.append(("thrust from", ", ".join(sources) or "not in the telemetry"))
    return facts


def plot_flight(logdir: str | Path, out_path: str | Path) -> Path:
    """Draw a flight log folder (see :func:`flight_figure`) to ``out_path`` (``.png``, ``.svg``, ``.html``)."""
    output_format(out_path)
    data = load_flight(logdir)
    fig = flight_figure(data)
    return save_figure(fig, out_path, f"flight of {data.plan.mission.name}", flight_facts(data))
