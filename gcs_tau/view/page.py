"""The fleet view's page: HTML and the few lines of JavaScript that fetch the data and hand plotly it.

The page loads ``/plotly.min.js`` from the server (the installed plotly package's copy),
reads ``/layout.json`` once, then updates every :data:`POLL_MS` ms (10 Hz; the next update is
scheduled when the last one is drawn, so a slow machine draws less often, never piles up):

- a live flight: it asks ``/state.json`` each time;
- a replay: it asks nothing more of the server: it reads ``/frames.json`` once (every frame of the
  replay, :meth:`gcs_tau.view.replay.ReplaySource.frames`) and draws the frame of its own clock
  (``performance.now()`` since the frames arrived, times the speed; so every page load plays the
  log from the replay's start), holding the last one at the end. Its plots have fixed ranges (the
  plans, padded; widened when a vehicle leaves them) and the line at now is a trace: an update is
  one restyle per plot, no autorange, no layout change.

Drawn: the top view (each plan as a thin line, the planned position now as a ring, the reported
position as a dot) and the altitude strip over mission time (the same, with a line at now),
per-vehicle status (phase, mode, armed, tracking error, red past the abort limit; and link age,
battery, B/s on the link when the source has them: a live flight), the
fleet's minimum separation (red below the safe distance), the events, and the abort reason
in red. What it drew last goes as JSON into ``<pre id="view-drawn">`` (read by the browser tests
and benchmarks/bench_view_rate.py), with its own accounting: ``updates`` drawn, ``page_s`` the page
time from the first to the last (s), ``rate`` updates per page second, ``draw_ms`` the mean and
largest time one update took to draw, and ``ended`` once a replay drew its last frame.
"""

from __future__ import annotations

POLL_MS = 100
"""ms of page time from one update to the next (10 Hz when fetching and drawing take less; a live state
answer took 6-16 ms for 5 vehicles on a loaded 2-core machine)."""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>gcs-tau view</title>
<style>
body{font-family:sans-serif;margin:0.8em 1.2em}
h1{font-size:1.3em;margin:0.2em 0}
#abort{color:#c00;font-weight:bold;font-size:1.1em}
#row{display:flex;gap:1.5em;flex-wrap:wrap;align-items:flex-start}#side{flex:1;min-width:320px}
#top{width:560px;height:500px}#alt{width:100%;height:230px}
table{border-collapse:collapse}th,td{border:1px solid #ccc;padding:2px 7px;text-align:left;font-variant-numeric:tabular-nums}
.bad{color:#c00;font-weight:bold}
#events{height:11em;overflow:auto;background:#f6f6f6;padding:0.4em;font-size:0.85em;margin:0}
#view-drawn{display:none}
</style>
</head>
<body>
<h1 id="title">gcs-tau view</h1>
<div id="status">connecting...</div>
<div id="abort"></div>
<div id="row">
<div id="top"></div>
<div id="side"><table id="vehicles"></table><p id="separation"></p></div>
</div>
<div id="alt"></div>
<h2 style="font-size:1em">events</h2>
<pre id="events"></pre>
<pre id="view-drawn">{}</pre>
<script>
var query = window.location.search, L = null, R = null, N = 0, updates = 0, first = null, ended = false;
var drawSum = 0, drawMax = 0;
function get(path) {
  return fetch(path + query, {cache: 'no-store'}).then(function (r) {
    if (!r.ok) { throw new Error('HTTP ' + r.status); } return r.json(); });
}
function text(id, s) { document.getElementById(id).textContent = s; }
function fmt(x, d) { return (x === null || x === undefined) ? '-' : x.toFixed(d); }
function init(layout) {
  L = layout; N = L.ids.length;
  text('title', L.title + (L.speed ? ' (x' + L.speed + ')' : ''));
  var top = [], alt = [];
  for (var k = 0; k < N; k++) {
    var line = {color: L.colors[k], width: 1};  // solid: a dotted line costs each redraw far more
    top.push({type: 'scatter', mode: 'lines', x: L.plans[k].east, y: L.plans[k].north, line: line,
              showlegend: false, hoverinfo: 'skip'});
    alt.push({type: 'scatter', mode: 'lines', x: L.plan_t, y: L.plans[k].up, line: line,
              showlegend: false, hoverinfo: 'skip'});
  }
  var ring = {symbol: 'circle-open', size: 13, color: L.colors, line: {width: 2}};
  var dot = {size: 9, color: L.colors};
  [top, alt].forEach(function (traces) {
    traces.push({type: 'scatter', mode: 'markers', x: [], y: [], name: 'planned now', marker: ring, hoverinfo: 'skip'});
    traces.push({type: 'scatter', mode: traces === top ? 'markers+text' : 'markers', x: [], y: [], text: L.ids,
                 textposition: 'top center', name: 'reported', marker: dot});
  });
  var m = {l: 55, r: 10, t: 30, b: 45}, shapes = [];
  if (L.source === 'replay') {
    // fixed ranges (the plans, padded; widened when a vehicle leaves them) and the line at now a trace:
    // an update is one restyle per plot, no autorange, no layout change
    R = {e: span(L.plans.map(function (p) { return p.east; })), n: span(L.plans.map(function (p) { return p.north; })),
         u: span(L.plans.map(function (p) { return p.up; }))};
    alt.push({type: 'scatter', mode: 'lines', x: [L.t_span[0], L.t_span[0]], y: R.u.slice(), line: {color: 'grey', width: 1},
              hoverinfo: 'skip', name: 'now'});
  } else {  // a live flight: autoranged, the line at now a shape
    shapes.push({type: 'line', xref: 'x', yref: 'paper', x0: 0, x1: 0, y0: 0, y1: 1, line: {color: 'grey', width: 1}});
  }
  Plotly.newPlot('top', top, {title: {text: 'top view'}, margin: m, xaxis: ranged({title: {text: 'east (m)'}}, 'e'),
                 yaxis: ranged({title: {text: 'north (m)'}, scaleanchor: 'x'}, 'n'), legend: {orientation: 'h'}},
                 {displaylogo: false, displayModeBar: false});
  Plotly.newPlot('alt', alt, {title: {text: 'altitude'}, margin: m, showlegend: false,
                 xaxis: {title: {text: 'mission time (s)'}, range: L.t_span}, yaxis: ranged({title: {text: 'up (m)'}}, 'u'),
                 shapes: shapes}, {displaylogo: false, displayModeBar: false});
}
function ranged(axis, k) {  // the axis with its fixed range, when there are fixed ranges (a replay)
  if (R) { axis.range = R[k]; }
  return axis;
}
function span(rows) {
  var lo = Infinity, hi = -Infinity;
  rows.forEach(function (r) { r.forEach(function (x) { lo = Math.min(lo, x); hi = Math.max(hi, x); }); });
  var pad = Math.max(2, 0.1 * (hi - lo));
  return [lo - pad, hi + pad];
}
function widen(r, xs) {  // true when a value left the range r (then widened to hold it)
  var out = false;
  xs.forEach(function (x) {
    if (x === null) { return; }
    if (x < r[0]) { r[0] = x - 2; out = true; }
    if (x > r[1]) { r[1] = x + 2; out = true; }
  });
  return out;
}
function update(s) {
  var began = performance.now();
  var px = [], py = [], pu = [], rx = [], ry = [], ru = [], tt = [], drawn = [], rows = [];
  // fields only a live flight has (a replay does not): shown when present
  var extra = [['link_age', 'link age s', 1], ['battery', 'battery %', 0], ['bytes_per_s', 'B/s', 0]].filter(function (f) {
    return s.vehicles.some(function (v) { return v[f[0]] !== undefined; }); });
  rows.push('<tr><th>vehicle</th><th>phase</th><th>mode</th><th>armed</th><th>tracking error m</th>' +
            extra.map(function (f) { return '<th>' + f[1] + '</th>'; }).join('') + '</tr>');
  s.vehicles.forEach(function (v, k) {
    px.push(v.planned[0]); py.push(v.planned[1]); pu.push(v.planned[2]); tt.push(s.t);
    var r = v.reported || [null, null, null];
    rx.push(r[0]); ry.push(r[1]); ru.push(r[2]);
    if (v.reported) { drawn.push(v.id); }
    var bad = L.tracking_limit !== null && v.tracking_error !== null && v.tracking_error > L.tracking_limit;
    rows.push('<tr><td style="color:' + L.colors[k] + '">&#9679; ' + v.id + '</td><td>' + v.phase + '</td><td>' +
              (v.mode || '-') + '</td><td>' + (v.armed === null ? '-' : (v.armed ? 'yes' : 'no')) + '</td><td' +
              (bad ? ' class="bad"' : '') + '>' + fmt(v.tracking_error, 2) + '</td>' +
              extra.map(function (f) { return '<td>' + fmt(v[f[0]], f[2]) + '</td>'; }).join('') + '</tr>');
  });
  if (R) {
    if (widen(R.e, rx) | widen(R.n, ry)) { Plotly.relayout('top', {'xaxis.range': R.e, 'yaxis.range': R.n}); }
    if (widen(R.u, ru)) { Plotly.relayout('alt', {'yaxis.range': R.u}); }
  }
  Plotly.restyle('top', {x: [px, rx], y: [py, ry]}, [N, N + 1]);
  if (R) {
    Plotly.restyle('alt', {x: [tt, tt, [s.t, s.t]], y: [pu, ru, R.u.slice()]}, [N, N + 1, N + 2]);
  } else {
    Plotly.update('alt', {x: [tt, tt], y: [pu, ru]}, {'shapes[0].x0': s.t, 'shapes[0].x1': s.t}, [N, N + 1]);
  }
  document.getElementById('vehicles').innerHTML = rows.join('');
  var sep = s.min_separation, ps = s.planned_min_separation;
  var low = sep && sep.value < L.safe_distance;
  document.getElementById('separation').innerHTML = 'fleet minimum separation: <span' + (low ? ' class="bad"' : '') + '>' +
    (sep ? sep.value.toFixed(2) + ' m (' + sep.pair.join('-') + ')' : '-') + '</span>; planned now: ' +
    (ps ? ps.value.toFixed(2) + ' m (' + ps.pair.join('-') + ')' : '-') + '; safe distance ' + L.safe_distance + ' m';
  text('status', 'mission time ' + s.t.toFixed(2) + ' s; ' + s.status);
  text('abort', s.abort_reason ? 'ABORT: ' + s.abort_reason : '');
  var ev = document.getElementById('events');
  ev.textContent = s.events.join('\\n'); ev.scrollTop = ev.scrollHeight;
  updates += 1;
  var last = performance.now(); if (first === null) { first = began; }
  var took = last - began; drawSum += took; drawMax = Math.max(drawMax, took);
  var pageS = (last - first) / 1000;
  text('view-drawn', JSON.stringify({t: s.t, vehicles: L.ids, reported: drawn, updates: updates,
       positions: s.vehicles.map(function (v) { return v.reported; }), abort: s.abort_reason,
       page_s: pageS, rate: updates > 1 ? (updates - 1) / pageS : null, ended: ended,
       draw_ms: {mean: drawSum / updates, max: drawMax}}));
}
// a replay: every frame at once, drawn by the page's own clock
function play(F) {
  var t0 = performance.now(), n = F.frames.length;
  function step() {
    var started = performance.now();
    var t = F.t_start + (started - t0) / 1000 * F.speed;
    var i = Math.max(0, Math.min(n - 1, Math.floor((t - F.t_start) / F.step + 1e-6)));
    var s = F.frames[i];
    s.events = F.events.filter(function (e) { return e.t === null || e.t <= s.t; }).slice(-F.events_shown)
      .map(function (e) { return e.text; });
    ended = i === n - 1;
    update(s);
    if (!ended) { setTimeout(step, Math.max(0, __POLL_MS__ - (performance.now() - started))); }
  }
  step();
}
function poll() {
  var started = Date.now();
  get('state.json').then(update).catch(function (e) { text('status', 'no answer from gcs-tau: ' + e); })
    .then(function () { setTimeout(poll, Math.max(0, __POLL_MS__ - (Date.now() - started))); });
}
// plotly's script comes from the server too, with the token when there is one
var script = document.createElement('script');
script.src = 'plotly.min.js' + query;
script.onload = function () {
  get('layout.json').then(function (layout) {
    init(layout);
    if (layout.source === 'replay') { return get('frames.json').then(play); }
    poll();
  })
    .catch(function (e) { text('status', 'no answer from gcs-tau view: ' + e); });
};
script.onerror = function () { text('status', 'could not load plotly.min.js from gcs-tau view'); };
document.head.appendChild(script);
</script>
</body>
</html>
"""


def page_html() -> str:
    """The page (the same for every source: what it shows comes from ``/layout.json`` and ``/state.json``)."""
    return _PAGE.replace("__POLL_MS__", str(POLL_MS))
