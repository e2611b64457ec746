"""The fleet view's page: HTML and the JavaScript that reads the pushed fleet and draws it.

The page loads ``/plotly.min.js`` from the server (the installed plotly package's copy), reads
``/layout.json`` once, then opens ``/events`` (server-sent events, :mod:`gcs_tau.view.stream`): the
server pushes each new snapshot (10 Hz), the browser never polls and reconnects on its own. A message
only keeps the newest snapshot; the drawing of it waits for the browser's next frame, so a slow
browser draws the latest, never a backlog.

Drawn: the top view (each plan as a thin line, the planned position now as a ring, the reported
position as a dot) and the altitude strip over mission time (the same, with a line at now),
per-vehicle status (phase, mode, armed, tracking error, red past the abort limit; and link age,
battery, B/s on the link when the source has them: a live flight), the fleet's minimum separation
(red below the safe distance), the events, and the abort reason in red. plotly draws what does not
move (the plans, the axes) once, and again only on a zoom or a resize; the moving parts (rings,
dots, names, the line at now) are drawn on a ``<canvas>`` over each plot, placed with plotly's own
axis mapping (read again at every drawing, and the canvas redrawn after every relayout). The table
cells are written only when their text changed. What it drew last goes as JSON into
``<pre id="view-drawn">`` (read by the browser tests).
"""

from __future__ import annotations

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
#top{width:560px;height:500px;position:relative}#alt{width:100%;height:230px;position:relative}
canvas.now{position:absolute;left:0;top:0;pointer-events:none}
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
var query = window.location.search, L = null, N = 0, updates = 0, received = 0, latest = null, last = null, queued = false;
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
    var line = {color: L.colors[k], width: 1};
    top.push({type: 'scatter', mode: 'lines', x: L.plans[k].east, y: L.plans[k].north, line: line,
              showlegend: false, hoverinfo: 'skip'});
    alt.push({type: 'scatter', mode: 'lines', x: L.plan_t, y: L.plans[k].up, line: line,
              showlegend: false, hoverinfo: 'skip'});
  }
  // legend entries only: the rings and dots themselves are drawn on the canvas over the plot
  top.push({type: 'scatter', mode: 'markers', x: [null], y: [null], name: 'planned now', hoverinfo: 'skip',
            marker: {symbol: 'circle-open', size: 13, color: 'grey', line: {width: 2}}});
  top.push({type: 'scatter', mode: 'markers', x: [null], y: [null], name: 'reported', hoverinfo: 'skip',
            marker: {size: 9, color: 'grey'}});
  var lo = Infinity, hi = -Infinity;
  L.plans.forEach(function (p) { p.up.forEach(function (u) { lo = Math.min(lo, u); hi = Math.max(hi, u); }); });
  L.up_span = [lo - 1, hi + 1];
  text('safe', String(L.safe_distance));
  var m = {l: 55, r: 10, t: 30, b: 45}, cfg = {displaylogo: false, displayModeBar: false};
  Plotly.newPlot('top', top, {title: {text: 'top view'}, margin: m, xaxis: {title: {text: 'east (m)'}},
                 yaxis: {title: {text: 'north (m)'}, scaleanchor: 'x'}, legend: {orientation: 'h'}}, cfg);
  Plotly.newPlot('alt', alt, {title: {text: 'altitude'}, margin: m, showlegend: false,
                 xaxis: {title: {text: 'mission time (s)'}, range: L.t_span},
                 yaxis: {title: {text: 'up (m)'}, range: L.up_span}}, cfg);
  ['top', 'alt'].forEach(function (id) {
    var gd = document.getElementById(id), c = document.createElement('canvas');
    c.id = id + '-now'; c.className = 'now'; gd.appendChild(c);
    gd.on('plotly_afterplot', function () { if (last) { overlay(last); } });  // after a zoom or a resize
  });
  window.addEventListener('resize', function () { Plotly.Plots.resize('top'); Plotly.Plots.resize('alt'); });
}
// the moving parts on the canvas over a plot: plotly's own mapping from data to the plot's pixels
function canvas(id) {
  var gd = document.getElementById(id), c = document.getElementById(id + '-now'), r = window.devicePixelRatio || 1;
  var w = gd.clientWidth, h = gd.clientHeight;
  if (c.width !== Math.round(w * r) || c.height !== Math.round(h * r)) {
    c.width = Math.round(w * r); c.height = Math.round(h * r); c.style.width = w + 'px'; c.style.height = h + 'px';
  }
  var g = c.getContext('2d'), fl = gd._fullLayout, xa = fl.xaxis, ya = fl.yaxis;
  g.setTransform(r, 0, 0, r, 0, 0); g.clearRect(0, 0, w, h);
  g.save(); g.beginPath(); g.rect(xa._offset, ya._offset, xa._length, ya._length); g.clip();
  return {g: g, x: function (v) { return xa._offset + xa.l2p(v); }, y: function (v) { return ya._offset + ya.l2p(v); },
          top: ya._offset, bottom: ya._offset + ya._length};
}
function overlay(s) {
  var t = canvas('top'), a = canvas('alt');
  a.g.strokeStyle = 'grey'; a.g.lineWidth = 1; a.g.beginPath();
  a.g.moveTo(a.x(s.t), a.top); a.g.lineTo(a.x(s.t), a.bottom); a.g.stroke();
  t.g.font = '12px sans-serif'; t.g.textAlign = 'center';
  s.vehicles.forEach(function (v, k) {
    var c = L.colors[k], p = v.planned, r = v.reported;
    [[t, p[0], p[1]], [a, s.t, p[2]]].forEach(function (q) {
      q[0].g.strokeStyle = c; q[0].g.lineWidth = 2; q[0].g.beginPath();
      q[0].g.arc(q[0].x(q[1]), q[0].y(q[2]), 6, 0, 2 * Math.PI); q[0].g.stroke();
    });
    if (r) {
      [[t, r[0], r[1]], [a, s.t, r[2]]].forEach(function (q) {
        q[0].g.fillStyle = c; q[0].g.beginPath(); q[0].g.arc(q[0].x(q[1]), q[0].y(q[2]), 4.5, 0, 2 * Math.PI); q[0].g.fill();
      });
      t.g.fillStyle = '#333'; t.g.fillText(v.id, t.x(r[0]), t.y(r[1]) - 9);
    }
  });
  t.g.restore(); a.g.restore();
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
  var drawn = [];
  // fields only a live flight has (a replay does not): shown when present
  var extra = [['link_age', 'link age s', 1], ['battery', 'battery %', 0], ['bytes_per_s', 'B/s', 0]].filter(function (f) {
    return s.vehicles.some(function (v) { return v[f[0]] !== undefined; }); });
  var names = extra.map(function (f) { return f[0]; }).join();
  if (names !== columns) { columns = names; table(extra); }
  s.vehicles.forEach(function (v, k) {
    if (v.reported) { drawn.push(v.id); }
    var bad = L.tracking_limit !== null && v.tracking_error !== null && v.tracking_error > L.tracking_limit;
    put('c' + k + '_1', v.phase, false); put('c' + k + '_2', v.mode || '-', false);
    put('c' + k + '_3', v.armed === null ? '-' : (v.armed ? 'yes' : 'no'), false);
    put('c' + k + '_4', fmt(v.tracking_error, 2), bad);
    extra.forEach(function (f, j) { put('c' + k + '_' + (5 + j), fmt(v[f[0]], f[2]), false); });
  });
  last = s; overlay(s);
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
  text('view-drawn', JSON.stringify({t: s.t, vehicles: L.ids, reported: drawn, updates: updates, received: received,
       positions: s.vehicles.map(function (v) { return v.reported; }), abort: s.abort_reason}));
}
function draw() { queued = false; var s = JSON.parse(latest); update(s); }
function listen() {
  var es = new EventSource('events' + query);
  es.onmessage = function (e) {  // keep the newest only; draw it at the next frame
    received += 1; latest = e.data;
    if (!queued) { queued = true; window.requestAnimationFrame(draw); }
  };
  es.onerror = function () {  // EventSource reconnects on its own while it is CONNECTING
    put('status', es.readyState === EventSource.CLOSED ? 'no answer from gcs-tau view' :
        'reconnecting to gcs-tau view... (last: ' + (last ? 'mission time ' + last.t.toFixed(2) + ' s' : 'nothing') + ')', true);
  };
}
// plotly's script comes from the server too, with the token when there is one
var script = document.createElement('script');
script.src = 'plotly.min.js' + query;
script.onload = function () {
  get('layout.json').then(function (layout) { init(layout); listen(); })
    .catch(function (e) { text('status', 'no answer from gcs-tau view: ' + e); });
};
script.onerror = function () { text('status', 'could not load plotly.min.js from gcs-tau view'); };
document.head.appendChild(script);
</script>
</body>
</html>
"""


def page_html() -> str:
    """The page (the same for every source: what it shows comes from ``/layout.json`` and ``/events``)."""
    return _PAGE
