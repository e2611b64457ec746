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
<div id="side"><table id="vehicles"></table><p id="separation"></p></div>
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
  var m = {l: 55, r: 10, t: 30, b: 45};
  Plotly.newPlot('top', top, {title: {text: 'top view'}, margin: m, xaxis: {title: {text: 'east (m)'}},
                 yaxis: {title: {text: 'north (m)'}, scaleanchor: 'x'}, legend: {orientation: 'h'}},
                 {displaylogo: false, displayModeBar: false});
  Plotly.newPlot('alt', alt, {title: {text: 'altitude'}, margin: m, showlegend: false,
                 xaxis: {title: {text: 'mission time (s)'}, range: L.t_span}, yaxis: {title: {text: 'up (m)'}},
                 shapes: [{type: 'line', xref: 'x', yref: 'paper', x0: 0, x1: 0, y0: 0, y1: 1,
                           line: {color: 'grey', width: 1}}]}, {displaylogo: false, displayModeBar: false});
}
function update(s) {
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
  Plotly.restyle('top', {x: [px, rx], y: [py, ry]}, [N, N + 1]);
  Plotly.update('alt', {x: [tt, tt], y: [pu, ru]}, {'shapes[0].x0': s.t, 'shapes[0].x1': s.t}, [N, N + 1]);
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
