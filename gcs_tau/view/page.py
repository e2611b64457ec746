"""The fleet view's page: HTML and the few lines of JavaScript that poll the server and hand plotly the data.

The page loads ``/plotly.min.js`` from the server (the installed plotly package's copy),
reads ``/layout.json`` once, then ``/state.json`` every :data:`POLL_MS` ms (10 Hz; the next
request leaves when the last answer is drawn, so a slow machine draws less often, never piles up).
Drawn: the top view (each plan as a thin line, the planned position now as a ring, the reported
position as a dot) and the altitude strip over mission time (the same, with a line at now),
per-vehicle status (phase, mode, armed, tracking error, red past the abort limit; and link age,
battery, B/s on the link when the source has them: a live flight), the
fleet's minimum separation (red below the safe distance), the events, and the abort reason
in red. What it drew last goes as JSON into ``<pre id="view-drawn">`` (read by the browser tests).
An update writes only what changed: the moving markers and the line at now (plotly restyles, no
relayout) and the table cells whose text changed (the table is rebuilt only when its columns do).
"""

from __future__ import annotations

POLL_MS = 100
"""ms from one state request to the next (10 Hz when the answer and its drawing take less; a state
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
<div id="side"><table id="vehicles"></table><p>fleet minimum separation: <span id="sep-flown"></span>; planned now:
<span id="sep-planned"></span>; safe distance <span id="safe"></span> m</p></div>
</div>
<div id="alt"></div>
<h2 style="font-size:1em">events</h2>
<pre id="events"></pre>
<pre id="view-drawn">{}</pre>
<script>
var query = window.location.search, L = null, N = 0, updates = 0;
function get(path) {
  return fetch(path + query, {cache: 'no-store'}).then(function (r) {
    if (!r.ok) { throw new Error('HTTP ' + r.status); } return r.json(); });
}
function text(id, s) { delete shown[id]; document.getElementById(id).textContent = s; }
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
  var lo = Infinity, hi = -Infinity;
  L.plans.forEach(function (p) { p.up.forEach(function (u) { lo = Math.min(lo, u); hi = Math.max(hi, u); }); });
  L.up_span = [lo - 1, hi + 1];
  alt.push({type: 'scatter', mode: 'lines', x: [0, 0], y: L.up_span, line: {color: 'grey', width: 1},
            showlegend: false, hoverinfo: 'skip'});
  text('safe', String(L.safe_distance));
  var m = {l: 55, r: 10, t: 30, b: 45};
  Plotly.newPlot('top', top, {title: {text: 'top view'}, margin: m, xaxis: {title: {text: 'east (m)'}},
                 yaxis: {title: {text: 'north (m)'}, scaleanchor: 'x'}, legend: {orientation: 'h'}},
                 {displaylogo: false, displayModeBar: false});
  Plotly.newPlot('alt', alt, {title: {text: 'altitude'}, margin: m, showlegend: false,
                 xaxis: {title: {text: 'mission time (s)'}, range: L.t_span}, yaxis: {title: {text: 'up (m)'}}},
                 {displaylogo: false, displayModeBar: false});
}
// the table is rebuilt only when its columns change; otherwise only the cells whose text changed
// are written (a rebuilt table costs the browser a layout and a paint at every update)
var shown = {}, columns = null;
function put(id, s, bad) {
  var was = shown[id];
  if (was !== undefined && was[0] === s && was[1] === bad) { return; }
  shown[id] = [s, bad]; var el = document.getElementById(id);
  el.textContent = s; el.className = bad ? 'bad' : '';
}
function table(extra) {
  var rows = ['<tr><th>vehicle</th><th>phase</th><th>mode</th><th>armed</th><th>tracking error m</th>' +
              extra.map(function (f) { return '<th>' + f[1] + '</th>'; }).join('') + '</tr>'];
  L.ids.forEach(function (id, k) {
    var cells = ['<td style="color:' + L.colors[k] + '">&#9679; ' + id + '</td>'];
    for (var c = 1; c < 5 + extra.length; c++) { cells.push('<td id="c' + k + '_' + c + '"></td>'); }
    rows.push('<tr>' + cells.join('') + '</tr>');
  });
  document.getElementById('vehicles').innerHTML = rows.join('');
  Object.keys(shown).forEach(function (id) { if (id.charAt(0) === 'c') { delete shown[id]; } });
}
function update(s) {
  var px = [], py = [], pu = [], rx = [], ry = [], ru = [], tt = [], drawn = [];
  // fields only a live flight has (a replay does not): shown when present
  var extra = [['link_age', 'link age s', 1], ['battery', 'battery %', 0], ['bytes_per_s', 'B/s', 0]].filter(function (f) {
    return s.vehicles.some(function (v) { return v[f[0]] !== undefined; }); });
  var names = extra.map(function (f) { return f[0]; }).join();
  if (names !== columns) { columns = names; table(extra); }
  s.vehicles.forEach(function (v, k) {
    px.push(v.planned[0]); py.push(v.planned[1]); pu.push(v.planned[2]); tt.push(s.t);
    var r = v.reported || [null, null, null];
    rx.push(r[0]); ry.push(r[1]); ru.push(r[2]);
    if (v.reported) { drawn.push(v.id); }
    var bad = L.tracking_limit !== null && v.tracking_error !== null && v.tracking_error > L.tracking_limit;
    put('c' + k + '_1', v.phase, false); put('c' + k + '_2', v.mode || '-', false);
    put('c' + k + '_3', v.armed === null ? '-' : (v.armed ? 'yes' : 'no'), false);
    put('c' + k + '_4', fmt(v.tracking_error, 2), bad);
    extra.forEach(function (f, j) { put('c' + k + '_' + (5 + j), fmt(v[f[0]], f[2]), false); });
  });
  Plotly.restyle('top', {x: [px, rx], y: [py, ry]}, [N, N + 1]);
  // the line at now is a trace, not a layout shape: a restyle redraws the traces, a relayout the whole plot
  Plotly.restyle('alt', {x: [tt, tt, [s.t, s.t]], y: [pu, ru, L.up_span]}, [N, N + 1, N + 2]);
  var sep = s.min_separation, ps = s.planned_min_separation;
  put('sep-flown', sep ? sep.value.toFixed(2) + ' m (' + sep.pair.join('-') + ')' : '-', sep && sep.value < L.safe_distance);
  put('sep-planned', ps ? ps.value.toFixed(2) + ' m (' + ps.pair.join('-') + ')' : '-', false);
  put('status', 'mission time ' + s.t.toFixed(2) + ' s; ' + s.status, false);
  put('abort', s.abort_reason ? 'ABORT: ' + s.abort_reason : '', false);
  var log = s.events.join('\\n');
  if (shown.events !== log) {
    shown.events = log; var ev = document.getElementById('events');
    ev.textContent = log; ev.scrollTop = ev.scrollHeight;
  }
  updates += 1;
  text('view-drawn', JSON.stringify({t: s.t, vehicles: L.ids, reported: drawn, updates: updates,
       positions: s.vehicles.map(function (v) { return v.reported; }), abort: s.abort_reason}));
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
  get('layout.json').then(function (layout) { init(layout); poll(); })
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
