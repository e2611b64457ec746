"""The interactive page of a plan or a flight (``gcs-tau plot ... -o view.html``): page data -> plotly figures -> one HTML file.

The page is one self-contained file: plotly's JavaScript is inlined
(``include_plotlyjs=True``), nothing is fetched. It holds a 3D view at true scale
(``aspectmode 'data'``, up is up whatever the mission frame, see
:func:`gcs_tau.plot.style.xyz`) with every planned path, starts, via points and goals, the
closest pair at its moment, and a time slider with a play button moving every vehicle
along its plan inside its PAZ ellipsoid (for a flight: its flown position beside it);
below, the fleet's minimum separation over time (and for a flight the tracking error),
and the per-vehicle table. ``#t=SECONDS`` in the address opens the slider at that time.
After drawing, the page writes what it drew (trace names, vehicle ids and positions, the
slider's time) as JSON into ``<pre id="gcs-tau-drawn">``, so a browser test can read it.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.plot.pagedata import PageData, VehicleRow
from gcs_tau.plot.style import vehicle_colors_hex, xyz_array

Array = NDArray[np.float64]

SMALL_FLEET = 10
"""Fleets up to this size get finer PAZ ellipsoids (more vertices per vehicle and frame)."""


def ellipsoid_mesh(longitudes: int, rings: int) -> tuple[Array, NDArray[np.intp]]:
    """A unit sphere as a triangle mesh: vertices (V, 3) and faces (T, 3) vertex indices.

    ``rings`` latitude rings of ``longitudes`` vertices each, plus the two poles."""
    lat = np.linspace(-np.pi / 2, np.pi / 2, rings + 2)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, longitudes, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")  # (rings, longitudes)
    ring_pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1).reshape(-1, 3)
    verts = np.concatenate([[[0.0, 0.0, -1.0]], ring_pts, [[0.0, 0.0, 1.0]]])
    south, north = 0, len(verts) - 1
    idx = 1 + np.arange(rings * longitudes).reshape(rings, longitudes)
    nxt = np.roll(idx, -1, axis=1)
    faces = [np.stack([np.full(longitudes, south), nxt[0], idx[0]], axis=-1),
             np.stack([np.full(longitudes, north), idx[-1], nxt[-1]], axis=-1)]
    for r in range(rings - 1):
        a, b, c, d = idx[r], nxt[r], idx[r + 1], nxt[r + 1]
        faces += [np.stack([a, b, d], axis=-1), np.stack([a, d, c], axis=-1)]
    return verts, np.concatenate(faces).astype(np.intp)


def _disp(frame: str, pts: Array) -> NDArray[np.float32]:
    """Mission-frame points (..., 3) -> display (east, north, up) as float32 (the page's size)."""
    return xyz_array(frame, np.asarray(pts, float)).astype(np.float32)


def _labels(frame: str) -> tuple[str, str, str]:
    return ("y east (m)", "x north (m)", "up = -z (m)") if frame == "ned" else ("x east (m)", "y north (m)", "z up (m)")


def _frame_traces(d: PageData, k: int, verts: NDArray[Any], colors: list[str]) -> list[dict[str, Any]]:
    """The moving traces at slider position ``k``: vehicle markers, PAZ ellipsoids, flown markers."""
    import plotly.graph_objects as go

    centres = _disp(d.frame, d.frame_p[:, k])
    at_closest = d.closest is not None and abs(float(d.frame_t[k]) - round(d.closest.t, 6)) < 1e-9
    col = list(colors)
    size = [5] * len(d.ids)
    if at_closest and d.closest is not None:
        for vid in d.closest.pair:
            i = d.ids.index(vid)
            col[i], size[i] = "red", 9
    mesh = (centres[:, None, :] + verts[None, :, :]).reshape(-1, 3)
    out = [go.Scatter3d(x=centres[:, 0], y=centres[:, 1], z=centres[:, 2], marker={"color": col, "size": size}),
           go.Mesh3d(x=mesh[:, 0], y=mesh[:, 1], z=mesh[:, 2])]
    if d.frame_flown is not None:
        f = _disp(d.frame, d.frame_flown[:, k])
        out.append(go.Scatter3d(x=f[:, 0], y=f[:, 1], z=f[:, 2]))
    return [t.to_plotly_json() for t in out]


def figure_3d(d: PageData) -> Any:
    """The 3D view with its slider frames (a ``plotly.graph_objects.Figure``)."""
    import plotly.graph_objects as go

    colors = vehicle_colors_hex(len(d.ids))
    unit, faces = ellipsoid_mesh(12, 5) if len(d.ids) <= SMALL_FLEET else ellipsoid_mesh(8, 3)
    verts = (unit * d.paz_semi_axes).astype(np.float32)  # semi-axes (D/2, D/2, L/2): same in ENU and NED display
    fig = go.Figure()
    flight = bool(d.flown)
    for k, vid in enumerate(d.ids):
        p = _disp(d.frame, d.path[k])
        fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", name=f"{vid} planned" if flight else vid,
                                   legendgroup=vid, line={"color": colors[k], "width": 3, "dash": "dash" if flight else "solid"},
                                   hovertemplate=f"{vid}<extra></extra>"))
        f = d.flown.get(vid)
        if f is not None:
            q = _disp(d.frame, f.pos)
            fig.add_trace(go.Scatter3d(x=q[:, 0], y=q[:, 1], z=q[:, 2], mode="lines", name=f"{vid} flown", legendgroup=vid,
                                       line={"color": colors[k], "width": 5}, hovertemplate=f"{vid} flown<extra></extra>"))
    via = np.concatenate([v for v in d.via if len(v)]) if any(len(v) for v in d.via) else np.zeros((0, 3))
    for name, pts, symbol in (("start", d.starts, "circle"), ("via point", via, "diamond"), ("goal", d.goals, "square")):
        if len(pts):
            q = _disp(d.frame, pts)
            fig.add_trace(go.Scatter3d(x=q[:, 0], y=q[:, 1], z=q[:, 2], mode="markers", name=name,
                                       marker={"color": "black", "size": 4, "symbol": symbol}))
    if d.closest is not None:
        q = _disp(d.frame, d.closest.points)
        a, b = d.closest.pair
        fig.add_trace(go.Scatter3d(x=q[:, 0], y=q[:, 1], z=q[:, 2], mode="lines+markers", name=f"closest pair {a}-{b}: "
                                   f"{d.closest.value:.2f} m at {d.closest.t:.2f} s", line={"color": "red", "width": 8},
                                   marker={"color": "red", "size": 6}))
    moving = len(fig.data)
    first = _frame_traces(d, 0, verts, colors)
    fig.add_trace(go.Scatter3d(**{k: v for k, v in first[0].items() if k != "type"}, mode="markers+text", text=list(d.ids),
                               textposition="top center", name="vehicles (planned position)", hovertext=list(d.ids)))
    all_faces = (faces[None, :, :] + (np.arange(len(d.ids)) * len(verts))[:, None, None]).reshape(-1, 3).astype(np.int32)
    fig.add_trace(go.Mesh3d(**{k: v for k, v in first[1].items() if k != "type"}, i=all_faces[:, 0], j=all_faces[:, 1],
                            k=all_faces[:, 2], color="#4a7fb5", opacity=0.18, name="PAZ (Eq. 13 ellipsoid)", showlegend=True,
                            hoverinfo="skip", flatshading=True))
    if d.frame_flown is not None:
        fig.add_trace(go.Scatter3d(**{k: v for k, v in first[2].items() if k != "type"}, mode="markers",
                                   name="vehicles (flown position)",
                                   marker={"color": colors, "size": 5, "symbol": "diamond-open"}))
    idx = list(range(moving, len(fig.data)))
    names = [f"{t:.2f}" for t in d.frame_t]
    fig.frames = [go.Frame(name=names[k], data=_frame_traces(d, k, verts, colors), traces=idx) for k in range(len(d.frame_t))]
    step_args = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    steps = [{"method": "animate", "label": n, "args": [[n], step_args]} for n in names]
    lx, ly, lz = _labels(d.frame)
    fig.update_layout(
        scene={"aspectmode": "data", "xaxis": {"title": {"text": lx}}, "yaxis": {"title": {"text": ly}},
               "zaxis": {"title": {"text": lz}}},
        height=760, margin={"l": 0, "r": 0, "t": 10, "b": 0}, legend={"itemsizing": "constant"},
        sliders=[{"active": 0, "steps": steps, "currentvalue": {"prefix": "mission time (s): "}, "pad": {"t": 30}}],
        updatemenus=[{"type": "buttons", "showactive": False, "x": 0.0, "y": 0.0, "xanchor": "right", "yanchor": "top",
                      "pad": {"t": 40, "r": 10}, "buttons": [
                          {"label": "play", "method": "animate",
                           "args": [None, {"frame": {"duration": 120, "redraw": True}, "fromcurrent": True,
                                           "transition": {"duration": 0}}]},
                          {"label": "pause", "method": "animate",
                           "args": [[None], {"mode": "immediate", "frame": {"duration": 0, "redraw": False}}]}]}],
        template="plotly_white",
    )
    return fig


def figure_2d(d: PageData) -> Any:
    """The time series below the 3D view: the fleet's minimum separation (and for a flight, the tracking error)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    flight = bool(d.flown)
    fig = make_subplots(rows=1, cols=2 if flight else 1, subplot_titles=(
        ["planned fleet minimum separation"] + (["tracking error (flown - planned at the same mission time)"] if flight else [])))
    if len(d.ids) > 1:
        fig.add_trace(go.Scatter(x=d.t.astype(np.float32), y=d.min_sep.astype(np.float32), mode="lines",
                                 name="minimum separation", line={"color": "#1f77b4"}), row=1, col=1)
    if d.closest is not None:
        fig.add_trace(go.Scatter(x=[d.closest.t], y=[d.closest.value], mode="markers+text", name="closest pair",
                                 text=[f"{'-'.join(d.closest.pair)} {d.closest.value:.2f} m at {d.closest.t:.2f} s"],
                                 textposition="top right", marker={"color": "red", "size": 9}), row=1, col=1)
    fig.add_hline(y=d.paz_semi_axes[0], line={"color": "red", "dash": "dash"}, annotation_text=f"PAZ D/2 = {d.paz_semi_axes[0]:g} m",
                  row=1, col=1)
    fig.add_hline(y=d.safe_distance, line={"color": "black", "dash": "dash"},
                  annotation_text=f"safe distance {d.safe_distance:g} m", row=1, col=1)
    colors = vehicle_colors_hex(len(d.ids))
    for k, vid in enumerate(d.ids):
        f = d.flown.get(vid)
        if f is not None:
            fig.add_trace(go.Scatter(x=f.t.astype(np.float32), y=f.error.astype(np.float32), mode="lines", name=f"{vid} error",
                                     line={"color": colors[k]}), row=1, col=2)
    if flight and d.tracking_limit is not None:
        fig.add_hline(y=d.tracking_limit, line={"color": "red", "dash": "dash"},
                      annotation_text=f"abort limit {d.tracking_limit:g} m", row=1, col=2)
    fig.update_xaxes(title_text="mission time (s)")
    fig.update_yaxes(title_text="m", rangemode="tozero")
    # the slider's time, moved by the page's script
    fig.add_vline(x=0.0, line={"color": "grey", "width": 1})
    fig.update_layout(height=340, margin={"l": 60, "r": 20, "t": 40, "b": 50}, template="plotly_white")
    return fig


def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None else format(x, spec)


def table_html(rows: tuple[VehicleRow, ...], flight: bool) -> str:
    """The per-vehicle table as HTML."""
    head = ["vehicle", "stage", "delay s", "length m", "peak v m/s", "peak a m/s²"]
    if flight:
        head += ["tracking RMS m", "tracking max m", "arrival position error m", "arrival time error s"]
    lines = ["<table class=\"vehicles\"><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = [r.id, r.stage, _fmt(r.delay), _fmt(r.length), _fmt(r.peak_v), _fmt(r.peak_a)]
        if flight:
            cells += [_fmt(r.rms, ".3f"), _fmt(r.max, ".3f"), _fmt(r.arrival_position_error, ".3f"),
                      _fmt(r.arrival_time_error, "+.2f")]
        lines.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    return "\n".join(lines) + "\n</table>"


# The page's own script (plotly draws; this only follows the slider): #t=SECONDS opens the slider
# there, the 2D figure's time line follows it, and what is drawn is written into #gcs-tau-drawn.
_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var names = gd.layout.sliders[0].steps.map(function (s) { return s.label; });
var moving = %(moving)d;
function report(name) {
  var m = gd._fullData[moving];
  var out = {frame: name, vehicles: m.text, traces: gd._fullData.filter(function (t) { return t.visible === true; })
             .map(function (t) { return t.name; }), positions: []};
  for (var i = 0; i < m.text.length; i++) { out.positions.push([m.x[i], m.y[i], m.z[i]]); }
  document.getElementById('gcs-tau-drawn').textContent = JSON.stringify(out);
  var g2 = document.getElementById('plot2d');
  if (g2 && g2.layout) { var n = g2.layout.shapes.length - 1, u = {}; u['shapes[' + n + '].x0'] = +name;
    u['shapes[' + n + '].x1'] = +name; Plotly.relayout(g2, u); }
}
function fromHash() {
  var m = /t=([-0-9.]+)/.exec(window.location.hash);
  if (!m) { report(names[0]); return; }
  var t = +m[1], best = 0;
  for (var i = 1; i < names.length; i++) { if (Math.abs(+names[i] - t) < Math.abs(+names[best] - t)) best = i; }
  Plotly.animate(gd, [names[best]], {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}})
    .then(function () { Plotly.relayout(gd, {'sliders[0].active': best}); report(names[best]); });
}
gd.on('plotly_animated', function () { report(names[gd.layout.sliders[0].active] || names[0]); });
gd.on('plotly_sliderchange', function (e) { report(e.step.label); });
window.addEventListener('hashchange', fromHash);
fromHash();
"""

_STYLE = ("body{font-family:sans-serif;margin:1em 1.5em}table{border-collapse:collapse;margin:0.5em 0 1em}"
          "th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}td{font-variant-numeric:tabular-nums}"
          ".abort{color:#c00;font-weight:bold}#gcs-tau-drawn{display:none}")


def page_html(d: PageData) -> str:
    """The whole self-contained page (plotly's JavaScript inlined once)."""
    f3 = figure_3d(d)
    moving = len(f3.data) - (3 if d.frame_flown is not None else 2)
    config = {"displaylogo": False, "responsive": True}
    div3 = f3.to_html(full_html=False, include_plotlyjs=True, div_id="plot3d", auto_play=False, config=config,
                      post_script=_SCRIPT % {"moving": moving})
    div2 = figure_2d(d).to_html(full_html=False, include_plotlyjs=False, div_id="plot2d", config=config)
    facts = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in d.facts)
    abort = f'<p class="abort">aborted: {html.escape(d.abort_reason)}</p>\n' if d.abort_reason else ""
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{html.escape(d.title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        f"<pre id=\"gcs-tau-drawn\">{html.escape(json.dumps({'frame': None}))}</pre>\n"
        f"<h1>{html.escape(d.title)}</h1>\n{abort}<table class=\"facts\">\n{facts}\n</table>\n"
        f"{div3}\n{div2}\n<h2>vehicles</h2>\n{table_html(d.rows, bool(d.flown))}\n"
        "<p><small>made by gcs-tau plot; the PNG/SVG figure: gcs-tau plot ... -o FILE.png</small></p>\n"
        "</body>\n</html>\n"
    )


def write_page(d: PageData, out_path: str | Path) -> Path:
    """Write the page of ``d`` to ``out_path`` atomically; returns the path."""
    out = Path(out_path)
    atomic_write_text(out, page_html(d))
    return out
