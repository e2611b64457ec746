"""Setpoint timing of ``gcs-tau fly`` on loopback: 50 vehicles at 20 Hz and 200 at 10 Hz.

Runs the flight's own streaming object (:class:`gcs_tau.flight.streaming.SetpointStreamer`:
``tick`` and ``pump`` over a ``LinkHub`` of ``VehicleLink``s, as the flight loop drives it) for
``--seconds`` per case, against either

- ``--target sim`` (default): the simulated fleet in its own process at real time
  (speedup 1), the GCS requesting the same telemetry as a flight, so it also reads and
  parses every vehicle's telemetry while it streams; or
- ``--target sink``: plain UDP sockets nobody reads (the GCS's sending alone).

Prints, per case (``--cases NxHZ ...``, default ``50x20 200x10``; ``--repeat`` runs each that many
times): setpoints sent, ticks skipped, period jitter p99 (|interval - period| between consecutive
sends to one vehicle), lateness p50/p99/max (send time - tick deadline; ``wake p99``: of each tick's
first send, how late the loop woke up; ``span p50``: from a tick's first send to its last), all in ms,
and the CPU cost, load-independent where the wall figures are not: ``build CPU`` the thread CPU ms of
building a tick ahead of its deadline (rows picked, packets framed), ``tick CPU`` of one tick (every
vehicle's setpoint built, the wait for the deadline's last 0.2 ms and the writes),
``GCS CPU`` the process CPU ms per tick period (the tick, the pump: reading and parsing telemetry,
heartbeats), and the 1-minute load average when the case ended. Issue 27's aim (an idle machine):
200 vehicles at 10 Hz with lateness p99 < 5 ms and no tick skipped; 50 at 20 Hz with lateness
p99 < 2 ms and jitter p99 < 1 ms.

    .venv/bin/python benchmarks/bench_setpoint_timing.py [--seconds 10] [--target sim|sink] [--cases 50x20 200x10] [--repeat 3]

``--fly`` measures the whole flight instead, the code that flies: per case a mission of parallel lanes
(:func:`lanes_mission`, planned at once) flown by ``gcs-tau fly --sim --yes --speedup 1 --rate HZ``,
its loop, monitor and logs included, the simulated fleet in its own process; it prints each flight's
``setpoint_timing`` from its ``summary.json`` (the "setpoints:" line of ``fly``):

    .venv/bin/python benchmarks/bench_setpoint_timing.py --fly [--cases 50x20 200x10] [--repeat 3]

``--view PLAN.json`` measures instead what an open live page costs the stream of a whole flight:
``gcs-tau fly PLAN.json --sim --yes`` (``--speedup``, default 5) in ``--rounds`` pairs of flights
without and with ``--view 127.0.0.1:0``, back to back and in alternated order (so that a change of
machine load hits both), the page opened during the flight in headless Chromium in real time (the
browser tests' flags, from sitl_tests/chromium.py as benchmarks/bench_view_rate.py does; ``--poller
http``: a plain HTTP client reading the page's event stream ``/events``, where there is no Chromium),
opened when ``fly`` prints the view's address, before the mission starts, as an operator does. It prints each flight's ``setpoint_timing`` from its ``summary.json``, the load average
and, from the "live view:" line ``fly`` prints at its end, the view's CPU in the flight's process
(ms per wall s, load-independent) and its server process's CPU s; then each pair's ratio with /
without and the medians over the pairs, the pooled ratio of lateness p99 (mean with / mean without)
with a bootstrap 95 % interval over the pairs, and the browser's steady CPU (from 8 s after it opened):

    .venv/bin/python benchmarks/bench_setpoint_timing.py --view PLAN.json [--rounds 3] [--poller chromium|http]

Two controls open something else at that moment and leave the page unread, to tell the page's cost from that of
work beside the flight: ``--poller chromium-blank`` (the same Chromium on a page of its own that makes a frame at
10 Hz) and ``--poller burn`` (a process busy 32 ms of every 100 ms, the browser's steady share).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.flight.streamrates import CHECK_RATES_HZ
from gcs_tau.flight.summary import timing_stats
from gcs_tau.flight.table import SetpointTable, TickGrid
from gcs_tau.flight.timeslice import short_slice
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import type_mask


def hold_table(grid: TickGrid, z: float) -> SetpointTable:
    """A setpoint table whose hold row is ``z`` m above the EKF origin (the benchmark sends only the hold)."""
    o = (47.0, 8.0, 488.0)
    traj = Trajectory((Segment.straight("tau-h", 0.0, 1.0, (0.0, 0.0, z), (1.0, 0.0, z), 0.5),))
    return SetpointTable.build(grid, traj, sp.VehicleFrame.build("enu", o, o), t_end=1.0, yaw=0.0, frame="enu")


def run_case(n: int, rate: float, seconds: float, target: str) -> dict[str, float]:
    fleet = None
    sinks: list[socket.socket] = []
    if target == "sim":
        from gcs_tau.sim import SimFleet, default_spawns

        fleet = SimFleet(default_spawns(n), speedup=1.0)
        fleet.start()
        urls = [v.connection for v in fleet.vehicles]
    else:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            sinks.append(s)
        urls = [f"udpout:127.0.0.1:{s.getsockname()[1]}" for s in sinks]
    links = [VehicleLink(f"v{i}", u, sysid=i + 1) for i, u in enumerate(urls)]
    hub = LinkHub(links)
    try:
        if fleet is not None:
            hub.wait_until(lambda: all(link.state.heartbeats for link in links), 10.0)
            cmds = [link.request_message_interval(message_id(m), hz) for link in links for m, hz in CHECK_RATES_HZ.items()]
            hub.wait_commands(cmds, 20.0)
        streamer = SetpointStreamer(MissionClock(1.0), rate)
        table = hold_table(streamer.grid, 10.0)
        mask = type_mask("ardupilot", "local")
        for link in links:
            streamer.add(link.name, link, table, mask)
            streamer.hold_start(link.name)
        targets = list(streamer.targets.values())
        gc.collect()
        gc.freeze()
        streamer.begin()
        end = time.monotonic() + seconds
        cpu0 = time.process_time()
        tick_cpu, ticks, build = 0.0, 0, []
        with short_slice():  # as the flight loop runs
            while time.monotonic() < end:
                c0 = time.thread_time()
                if streamer.tick(time.monotonic()):
                    tick_cpu += time.thread_time() - c0
                    ticks += 1
                    build.append(streamer.build_cpu)
                streamer.pump(hub)
        cpu = (time.process_time() - cpu0) / seconds
        gc.unfreeze()
        period = 1.0 / rate
        per = [timing_stats(t.deadlines(), t.send_times(), period) for t in targets]
        allst = timing_stats(np.concatenate([t.deadlines() for t in targets]), np.concatenate([t.send_times() for t in targets]), period)
        m = min(len(t.sent) for t in targets)  # every target streams every tick: send j of each is tick j's
        wakes = np.min([t.send_times()[:m] - t.deadlines()[:m] for t in targets], axis=0) * 1e3
        spans = np.max([t.send_times()[:m] for t in targets], axis=0) - np.min([t.send_times()[:m] for t in targets], axis=0)
        jit = np.concatenate([np.abs(np.diff(t.send_times()) - period)[np.isclose(np.diff(t.deadlines()), period)] for t in targets]) * 1e3
        return {
            "vehicles": n, "rate": rate, "sent": sum(p["count"] for p in per), "skipped": streamer.skipped,
            "jitter_p50": float(np.percentile(jit, 50)), "jitter_p99": float(np.percentile(jit, 99)),
            "late_p50": allst["late_p50_ms"], "late_p99": allst["late_p99_ms"], "late_max": allst["late_max_ms"], "cpu": cpu,
            "wake_p99": float(np.percentile(wakes, 99)), "span_p50": 1e3 * float(np.percentile(spans, 50)), "tick_cpu_ms": 1e3 * tick_cpu / max(1, ticks),
            "build_cpu_ms": 1e3 * float(np.median(build)) if build else math.nan,
            "gcs_cpu_ms": 1e3 * cpu / rate, "load": os.getloadavg()[0],
            "rx": sum(link.state.heartbeats for link in links),
        }
    finally:
        hub.close()
        for s in sinks:
            s.close()
        if fleet is not None:
            fleet.close()


def _poll_http(url: str, stop: threading.Event, counted: list[int]) -> None:
    """Read the page's event stream (``/events``) as the page does, counting the snapshots, until it ends."""
    try:
        with urllib.request.urlopen(url + "events", timeout=30) as r:
            for line in r:
                if stop.is_set():
                    return
                if line.startswith(b"data: "):
                    json.loads(line[6:])
                    counted[0] += 1
    except OSError:
        pass


@dataclass
class Flown:
    """One flight of :func:`fly_once`: its summary's ``setpoint_timing``, how many state requests the HTTP
    poller made (None otherwise), whether it completed, the view's cost from its "live view:" line (ms of the
    flight's process's CPU per wall s, and the server process's CPU s; None without a page), the 1-minute
    load average when it ended, and the browser's CPU (% of one core while it was open, and from
    :data:`STEADY_AFTER_S` s after it opened to the end: its steady cost, once started and plotly loaded; None
    without one)."""

    timing: dict[str, float]
    polls: int | None
    done: bool
    view_ms_per_s: float | None
    server_cpu_s: float | None
    load: float
    browser_pct: float | None = None
    browser_steady_pct: float | None = None


STEADY_AFTER_S = 8.0
"""Wall s after the browser opened the page from which its CPU counts as steady (started, plotly loaded: 2-5 s idle)."""


def bootstrap_ratio(without: list[float], with_: list[float], draws: int = 10000, seed: int = 0) -> tuple[float, float, float]:
    """The pooled ratio mean(with) / mean(without) over paired flights and its bootstrap 95 % interval
    (the pairs resampled with replacement ``draws`` times; deterministic for ``seed``)."""
    a, b = np.asarray(without, float), np.asarray(with_, float)
    idx = np.random.default_rng(seed).integers(0, len(a), size=(draws, len(a)))
    r = b[idx].mean(axis=1) / a[idx].mean(axis=1)
    lo, hi = np.percentile(r, [2.5, 97.5])
    return float(b.mean() / a.mean()), float(lo), float(hi)


def _group_cpu_s(pgid: int) -> float:
    """CPU s (user + system) of the running processes of process group ``pgid`` (the browser and its helpers)."""
    total = 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


BLANK_PAGE = "data:text/html," + urllib.parse.quote(
    "<body style='margin:0'><div id=t></div><canvas id=c width=1300 height=900></canvas><script>"
    "const g=document.getElementById('c').getContext('2d'),t=document.getElementById('t');let k=0;"
    "setInterval(()=>{k++;g.clearRect(0,0,1300,900);for(let i=0;i<5;i++){g.beginPath();"
    "g.arc(650+300*Math.cos(k/20+i),450+300*Math.sin(k/20+i),8,0,7);g.fill();}t.textContent='frame '+k;},100);"
    "</script></body>")
"""``--poller chromium-blank``'s page (a control): not the view; five dots moved on a canvas and a text written at 10 Hz."""

BURN = ("import time\nwhile True:\n t = time.monotonic()\n while time.monotonic() - t < 0.032:\n  pass\n"
        " time.sleep(0.068)\n")
"""``--poller burn``'s process (a control): busy 32 ms of every 100 ms (the browser's steady share of a core), in bursts at 10 Hz."""


def _lower(nice: int, idle: bool) -> None:
    """In the browser's process before it starts: ``nice`` more, and Linux's ``SCHED_IDLE`` when ``idle``."""
    os.nice(nice)
    if idle:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def fly_once(plan: str, speedup: float, poller: str | None, nice: int, extra: tuple[str, ...] = (),
             idle: bool = False) -> Flown:
    """One simulated flight of ``plan`` (with a live page read by ``poller`` when given; ``extra``
    arguments of ``fly``; ``idle``: the browser under ``SCHED_IDLE``)."""
    log = Path(tempfile.mkdtemp(prefix="gcs-tau-bench-fly-")) / "log"
    cmd = [sys.executable, "-m", "gcs_tau", "fly", plan, "--sim", "--yes", "--speedup", str(speedup), "--log", str(log), *extra]
    if poller is not None:
        cmd += ["--view", "127.0.0.1:0"]
    fly = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    browser: subprocess.Popen[bytes] | None = None
    stop, counted, profile = threading.Event(), [0], tempfile.mkdtemp(prefix="gcs-tau-bench-chromium-")
    view_ms: float | None = None
    server_cpu: float | None = None
    browser_pct: float | None = None
    steady_pct: float | None = None
    opened = 0.0
    mark: list[tuple[float, float]] = []
    try:
        assert fly.stderr is not None
        for line in fly.stderr:
            cost = re.search(r"live view: .* ([\d.]+) ms CPU per s in the flight's process(?:; its server process ([\d.]+) s CPU)?", line)
            if cost:
                view_ms = float(cost.group(1))
                server_cpu = float(cost.group(2)) if cost.group(2) else None
            m = re.search(r"live view \(read-only\) at (http://\S+/)", line)
            if m and poller in ("chromium", "chromium-blank", "burn"):
                if poller == "burn":
                    argv = [sys.executable, "-c", BURN]
                else:
                    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sitl_tests"))
                    from chromium import FLAGS, chromium_binary  # the browser tests' flags, from sitl_tests/

                    binary = chromium_binary()
                    if binary is None:
                        raise SystemExit("no Chromium: install the Debian package chromium, or use --poller http")
                    page = m.group(1) if poller == "chromium" else BLANK_PAGE
                    argv = [binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0", page]
                browser = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                           preexec_fn=lambda: _lower(nice, idle))
                opened = time.monotonic()
                timer = threading.Timer(STEADY_AFTER_S, lambda pgid=browser.pid: mark.append((time.monotonic(), _group_cpu_s(pgid))))
                timer.daemon = True
                timer.start()
            elif m and poller == "http":
                threading.Thread(target=_poll_http, args=(m.group(1), stop, counted), daemon=True).start()
        fly.wait(timeout=600)
    finally:
        stop.set()
        if fly.poll() is None:
            os.killpg(fly.pid, signal.SIGINT)
            fly.wait(timeout=30)
        if browser is not None:
            cpu_end, t_end = _group_cpu_s(browser.pid), time.monotonic()
            browser_pct = 100 * cpu_end / max(1e-3, t_end - opened)
            if mark and t_end - mark[0][0] > 2.0:
                steady_pct = 100 * (cpu_end - mark[0][1]) / (t_end - mark[0][0])
            os.killpg(browser.pid, signal.SIGKILL)
            browser.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)
    summary = json.loads((log / "summary.json").read_text())
    shutil.rmtree(log.parent, ignore_errors=True)
    done = summary.get("status") == "completed"
    if not done:
        print(f"  (flight {summary.get('status')}: {summary.get('abort_reason') or summary.get('reason')}; not in the medians)")
    return Flown(dict(summary["setpoint_timing"]), counted[0] if poller == "http" else None, done, view_ms, server_cpu,
                 os.getloadavg()[0], browser_pct, steady_pct)


def view_cost(plan: str, rounds: int, speedup: float, poller: str, nice: int, idle: bool = False) -> int:
    """``--view``: ``rounds`` pairs of flights without and with a live page (the order alternated from one
    round to the next); each flight's timing, each pair's ratio (with / without) of lateness p99 and jitter
    p99, their medians over the pairs where both flights completed (an aborted one streamed for less time),
    and the view's CPU in the flight's process."""
    print(f"setpoint timing of gcs-tau fly {plan} --sim --speedup {speedup:g}, without and with a live page "
          f"({poller}{', SCHED_IDLE' if idle else ''}), {rounds} pairs, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'pair':>4} {'page':>5} {'sent':>6} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} {'jitter p99':>10} "
          f"{'polls':>6} {'view CPU':>12} {'server CPU':>10} {'browser':>8} {'steady':>7} {'load':>5}")
    ratios: dict[str, list[float]] = {"late_p99_ms": [], "jitter_p99_ms": []}
    view_ms: list[float] = []
    p99: dict[bool, list[float]] = {False: [], True: []}
    steady: list[float] = []
    for k in range(rounds):
        pair: dict[bool, Flown] = {}
        for with_page in ((False, True) if k % 2 == 0 else (True, False)):
            f = pair[with_page] = fly_once(plan, speedup, poller if with_page else None, nice, idle=idle)
            tm = f.timing
            print(f"{k + 1:>4} {'yes' if with_page else 'no':>5} {tm.get('count', 0):>6} {tm.get('skipped_ticks', 0):>7} "
                  f"{tm.get('late_p50_ms', math.nan):>7.2f}ms {tm.get('late_p99_ms', math.nan):>7.2f}ms "
                  f"{tm.get('late_max_ms', math.nan):>7.2f}ms {tm.get('jitter_p99_ms', math.nan):>8.2f}ms "
                  f"{'-' if f.polls is None else f.polls:>6} "
                  f"{'-' if f.view_ms_per_s is None else f'{f.view_ms_per_s:.3f}ms/s':>12} "
                  f"{'-' if f.server_cpu_s is None else f'{f.server_cpu_s:.2f}s':>10} "
                  f"{'-' if f.browser_pct is None else f'{f.browser_pct:.0f} %':>8} "
                  f"{'-' if f.browser_steady_pct is None else f'{f.browser_steady_pct:.1f} %':>7} {f.load:>5.2f}", flush=True)
            if f.view_ms_per_s is not None:
                view_ms.append(f.view_ms_per_s)
            if f.browser_steady_pct is not None:
                steady.append(f.browser_steady_pct)
        if pair[False].done and pair[True].done:
            for with_page in (False, True):
                p99[with_page].append(pair[with_page].timing["late_p99_ms"])
            line = []
            for key, got in ratios.items():
                got.append(pair[True].timing[key] / pair[False].timing[key])
                line.append(f"{key} {got[-1]:.2f}")
            print(f"{k + 1:>4} ratio with / without: " + ", ".join(line), flush=True)
    for key, got in ratios.items():
        print(f"median ratio {key} over {len(got)} pairs: {float(np.median(got)) if got else math.nan:.2f} "
              f"(pairs: {' '.join(f'{r:.2f}' for r in got)})")
    if p99[False]:
        pooled, lo, hi = bootstrap_ratio(p99[False], p99[True])
        print(f"pooled lateness p99 over {len(p99[False])} pairs: without {float(np.mean(p99[False])):.3f} ms, with "
              f"{float(np.mean(p99[True])):.3f} ms; ratio {pooled:.3f} (bootstrap 95 % interval {lo:.3f}-{hi:.3f})")
    if steady:
        print(f"browser's steady CPU (from {STEADY_AFTER_S:g} s after it opened): median {float(np.median(steady)):.1f} % "
              f"of one core ({min(steady):.1f}-{max(steady):.1f})")
    if view_ms:
        print(f"view CPU in the flight's process: median {float(np.median(view_ms)):.3f} ms per s "
              f"({100 * float(np.median(view_ms)) / 1e3:.3f} % of one core)")
    print(f"load at the end {os.getloadavg()[0]:.2f}")
    return 0


def lanes_mission(n: int) -> str:
    """The YAML of a mission of ``n`` vehicles on a 4 m grid at 2 m, each 12 m north and 10 m up in 20 s
    (parallel lanes: planned at once, so that the flight, not the planner, is measured)."""
    side = math.ceil(math.sqrt(n))
    lines = [f"name: lanes-{n}", "frame: enu", "origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}", "arrival_time: 20.0",
             "limits: {vmax: 5.0, amax: 2.0}", "paz: {diameter: 3.0, height: 3.0}", "safe_distance: 1.0",
             f"geofence: {{min: [0.0, 0.0, 0.0], max: [{4 * side + 10}.0, {4 * side + 30}.0, 30.0]}}",
             "planner: {strategy: tau-h, particles: 40, iterations: 150, seed: 1}", "vehicles:"]
    for i in range(n):
        x, y = 5 + 4 * (i % side), 5 + 4 * (i // side)
        lines.append(f"  - {{id: u{i + 1:03d}, start: [{x}.0, {y}.0, 2.0], goal: [{x}.0, {y + 12}.0, 12.0]}}")
    return "\n".join(lines) + "\n"


def fly_cases(cases: list[tuple[int, float]], repeat: int) -> int:
    """``--fly``: each case's lanes mission planned, then flown by ``gcs-tau fly --sim --speedup 1 --rate HZ``
    (the whole flight: its loop, monitor, logs and the simulated fleet in its own process); the summary's
    setpoint timing of each flight."""
    work = Path(tempfile.mkdtemp(prefix="gcs-tau-bench-lanes-"))
    print(f"gcs-tau fly --sim --speedup 1 of parallel lanes, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'vehicles':>8} {'Hz':>4} {'status':>9} {'sent':>7} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} "
          f"{'jitter p99':>10} {'gap max':>9} {'load':>5}")
    try:
        for n, rate in cases:
            mission, plan = work / f"lanes-{n}.yaml", work / f"lanes-{n}.json"
            mission.write_text(lanes_mission(n))
            subprocess.run([sys.executable, "-m", "gcs_tau", "plan", str(mission), "-o", str(plan), "-q"], check=True,
                           stdout=subprocess.DEVNULL)
            for _ in range(repeat):
                f = fly_once(str(plan), 1.0, None, 0, ("--rate", f"{rate:g}"))
                tm, done = f.timing, f.done
                print(f"{n:>8} {rate:>4g} {'completed' if done else 'aborted':>9} {tm.get('count', 0):>7} {tm.get('skipped_ticks', 0):>7} "
                      f"{tm.get('late_p50_ms', math.nan):>7.2f}ms {tm.get('late_p99_ms', math.nan):>7.2f}ms "
                      f"{tm.get('late_max_ms', math.nan):>7.2f}ms {tm.get('jitter_p99_ms', math.nan):>8.2f}ms "
                      f"{tm.get('gap_max_ms', math.nan):>7.1f}ms {os.getloadavg()[0]:>5.2f}", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="streaming time per case (s)")
    ap.add_argument("--target", choices=("sim", "sink"), default="sim")
    ap.add_argument("--cases", nargs="+", default=["50x20", "200x10"], metavar="NxHZ", help="vehicles x setpoint rate (Hz)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each case")
    ap.add_argument("--fly", action="store_true", help="fly each case's lanes mission with gcs-tau fly instead (see above)")
    ap.add_argument("--view", metavar="PLAN.json", help="measure a whole flight without and with a live page instead (see above)")
    ap.add_argument("--rounds", type=int, default=3, help="--view: pairs of flights, one without and one with a page")
    ap.add_argument("--speedup", type=float, default=5.0, help="--view: the simulated fleet's speedup")
    ap.add_argument("--poller", choices=("chromium", "http", "chromium-blank", "burn"), default="chromium",
                    help="--view: what opens the page (controls, the page not read: chromium-blank, Chromium on a page of "
                    "its own making a frame at 10 Hz; burn, a process busy 32 ms of every 100 ms)")
    ap.add_argument("--nice", type=int, default=10, help="--view: niceness of the browser (the tests run it at 10)")
    ap.add_argument("--idle", action="store_true", help="--view: run the browser under Linux's SCHED_IDLE too")
    a = ap.parse_args(argv)
    if a.view:
        return view_cost(a.view, a.rounds, a.speedup, a.poller, a.nice, a.idle)
    cases = []
    for c in a.cases:
        m = re.fullmatch(r"(\d+)x(\d+(?:\.\d+)?)", c)
        if m is None or int(m.group(1)) < 1 or float(m.group(2)) <= 0:
            print(f"error: --cases: {c!r} is not VEHICLESxHZ (e.g. 50x20)", file=sys.stderr)
            return 2
        cases.append((int(m.group(1)), float(m.group(2))))
    if a.fly:
        return fly_cases(cases, a.repeat)
    print(f"setpoint timing, target {a.target}, {a.seconds:g} s per case, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'vehicles':>8} {'Hz':>4} {'sent':>7} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} {'wake p99':>9} "
          f"{'jitter p99':>10} {'span p50':>9} {'build CPU':>9} {'tick CPU':>9} {'GCS CPU':>9} {'load':>5}")
    for n, rate in cases:
        for _ in range(a.repeat):
            r = run_case(n, rate, a.seconds, a.target)
            print(f"{n:>8} {rate:>4g} {r['sent']:>7} {r['skipped']:>7} {r['late_p50']:>7.3f}ms {r['late_p99']:>7.3f}ms "
                  f"{r['late_max']:>7.3f}ms {r['wake_p99']:>7.3f}ms {r['jitter_p99']:>8.3f}ms {r['span_p50']:>7.3f}ms {r['build_cpu_ms']:>7.3f}ms {r['tick_cpu_ms']:>7.3f}ms "
                  f"{r['gcs_cpu_ms']:>7.3f}ms {r['load']:>5.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
