"""Setpoint timing of ``gcs-tau fly`` on loopback: 10 and 50 vehicles at 20 and 50 Hz.

Runs the flight's own streaming object (:class:`gcs_tau.flight.streaming.SetpointStreamer`:
``tick`` and ``pump`` over a ``LinkHub`` of ``VehicleLink``s, as the flight loop drives it) for
``--seconds`` per case, against either

- ``--target sim`` (default): the simulated fleet in its own process at real time
  (speedup 1), the GCS requesting the same telemetry as a flight, so it also reads and
  parses every vehicle's telemetry while it streams; or
- ``--target sink``: plain UDP sockets nobody reads (the GCS's sending alone).

Prints, per case: setpoints sent, ticks skipped, period jitter p50/p99 (|interval -
period| between consecutive sends to one vehicle) and lateness p50/p99/max (send time
- tick deadline), in milliseconds. The aim is p99 < 5 ms for 50 vehicles at 50 Hz.

    .venv/bin/python benchmarks/bench_setpoint_timing.py [--seconds 10] [--target sim|sink]

``--view PLAN.json`` measures instead what an open live page costs the stream of a whole flight:
``gcs-tau fly PLAN.json --sim --yes`` (``--speedup``, default 5; ``--max-tracking-error``, default
5 m, and ``--link-timeout 10``, so that a loaded machine does not end a flight early: the timing is what is
measured) ``--rounds`` times without and with ``--view 127.0.0.1:0``, alternately (back to back, so
a change of machine load hits both), the page opened during the flight in headless Chromium in
real time (the browser tests' flags, sitl_tests/chromium.py's ``LiveBrowser``, which also reads
the page's own count of updates and page seconds at the end; ``--poller http``: a plain HTTP
client fetching ``state.json`` every 100 ms like the page, where there is no Chromium), and
prints each flight's ``setpoint_timing`` from its ``summary.json``, each pair's ratio and the
medians:

    .venv/bin/python benchmarks/bench_setpoint_timing.py --view PLAN.json [--rounds 3] [--poller chromium|http]

``--view-design PLAN.json`` isolates the view's design from the simulator and the browser: the
streaming loop alone (5 vehicles at 100 Hz to sinks), without a view, with the view in the loop's
process (a server thread: the design before the child process) and with ``fly --view``'s feed and
child process, each polled at 10 Hz by another process, alternately, ``--seconds`` each:

    .venv/bin/python benchmarks/bench_setpoint_timing.py --view-design PLAN.json --seconds 15 [--rounds 3]
"""

from __future__ import annotations

import argparse
import gc
import json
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
import urllib.request
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.flight.streamrates import CHECK_RATES_HZ
from gcs_tau.flight.summary import timing_stats
from gcs_tau.flight.table import SetpointTable, TickGrid
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import type_mask


def hold_table(grid: TickGrid, z: float) -> SetpointTable:
    """A setpoint table whose hold row is ``z`` m above the EKF origin (the benchmark sends only the hold)."""
    o = (47.0, 8.0, 488.0)
    traj = Trajectory((Segment.straight("tau-h", 0.0, 1.0, (0.0, 0.0, z), (1.0, 0.0, z), 0.5),))
    return SetpointTable.build(grid, traj, sp.VehicleFrame.build("enu", o, o), t_end=1.0, yaw=0.0, frame="enu")


def run_case(n: int, rate: float, seconds: float, target: str, hook: Callable[[], None] | None = None) -> dict[str, float]:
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
        while time.monotonic() < end:
            streamer.tick(time.monotonic())
            streamer.pump(hub)
            if hook is not None:
                hook()
        cpu = (time.process_time() - cpu0) / seconds
        gc.unfreeze()
        period = 1.0 / rate
        per = [timing_stats(t.deadlines(), t.send_times(), period) for t in targets]
        allst = timing_stats(np.concatenate([t.deadlines() for t in targets]), np.concatenate([t.send_times() for t in targets]), period)
        jit = np.concatenate([np.abs(np.diff(t.send_times()) - period)[np.isclose(np.diff(t.deadlines()), period)] for t in targets]) * 1e3
        return {
            "vehicles": n, "rate": rate, "sent": sum(p["count"] for p in per), "skipped": streamer.skipped,
            "jitter_p50": float(np.percentile(jit, 50)), "jitter_p99": float(np.percentile(jit, 99)),
            "late_p50": allst["late_p50_ms"], "late_p99": allst["late_p99_ms"], "late_max": allst["late_max_ms"], "cpu": cpu,
            "rx": sum(link.state.heartbeats for link in links),
        }
    finally:
        hub.close()
        for s in sinks:
            s.close()
        if fleet is not None:
            fleet.close()


def _poll_http(url: str, stop: threading.Event, counted: list[int]) -> None:
    """Fetch ``state.json`` every 100 ms from the start of the last, as the page does."""
    while not stop.is_set():
        started = time.monotonic()
        try:
            with urllib.request.urlopen(url + "state.json", timeout=5) as r:
                json.loads(r.read())
            counted[0] += 1
        except OSError:
            pass
        stop.wait(max(0.0, 0.1 - (time.monotonic() - started)))


def fly_once(plan: str, speedup: float, poller: str | None, nice: int, limit: float) -> tuple[dict[str, float], str, bool]:
    """One simulated flight of ``plan`` (with a live page polled by ``poller`` when given): its
    summary's ``setpoint_timing``, what the poller saw (the HTTP poller's requests, the page's
    updates per page second; "-" without) and whether the flight completed."""
    log = Path(tempfile.mkdtemp(prefix="gcs-tau-bench-fly-")) / "log"
    cmd = [sys.executable, "-m", "gcs_tau", "fly", plan, "--sim", "--yes", "--speedup", str(speedup), "--log", str(log),
           "--max-tracking-error", str(limit), "--link-timeout", "10"]
    if poller is not None:
        cmd += ["--view", "127.0.0.1:0"]
    fly = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    browser = None
    stop, counted, seen = threading.Event(), [0], "-"
    try:
        assert fly.stderr is not None
        for line in fly.stderr:
            m = re.search(r"live view \(read-only\) at (http://\S+/)", line)
            if m and poller == "chromium":
                sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sitl_tests"))
                from chromium import LiveBrowser, chromium_binary  # the browser tests' flags, from sitl_tests/

                if chromium_binary() is None:
                    raise SystemExit("no Chromium: install the Debian package chromium, or use --poller http")
                browser = LiveBrowser(m.group(1), nice=nice)
            elif m and poller == "http":
                threading.Thread(target=_poll_http, args=(m.group(1), stop, counted), daemon=True).start()
        fly.wait(timeout=600)
        if browser is not None:  # the page keeps what it drew last
            drawn = json.loads(browser.evaluate("document.getElementById('view-drawn').textContent") or "{}")
            seen = f"{drawn.get('updates', 0)}/{float(drawn.get('page_s') or 0):.0f}s"
        elif poller == "http":
            seen = str(counted[0])
    finally:
        stop.set()
        if fly.poll() is None:
            os.killpg(fly.pid, signal.SIGINT)
            fly.wait(timeout=30)
        if browser is not None:
            browser.close()
    summary = json.loads((log / "summary.json").read_text())
    shutil.rmtree(log.parent, ignore_errors=True)
    done = summary.get("status") == "completed"
    if not done:
        print(f"  (flight {summary.get('status')}: {summary.get('abort_reason') or summary.get('reason')}; not in the medians)")
    return dict(summary["setpoint_timing"]), seen, done


def view_cost(plan: str, rounds: int, speedup: float, poller: str, nice: int, limit: float) -> int:
    """``--view``: flights without and with a live page, alternately; each one's timing and the medians
    (of the completed flights: an aborted one streamed for less time)."""
    print(f"setpoint timing of gcs-tau fly {plan} --sim --speedup {speedup:g}, without and with a live page "
          f"({poller}), {rounds} rounds, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'page':>5} {'sent':>6} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} {'jitter p99':>10} "
          f"{'page saw':>10} {'load':>5} {'p99 ratio':>9}")
    got: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    for _ in range(rounds):
        pair: dict[bool, float] = {}
        for with_page in (False, True):
            tm, seen, done = fly_once(plan, speedup, poller if with_page else None, nice, limit)
            if done:
                got[with_page].append(tm)
                pair[with_page] = tm.get("late_p99_ms", float("nan"))
            ratio = f"{pair[True] / pair[False]:.2f}" if with_page and len(pair) == 2 else ""
            print(f"{'yes' if with_page else 'no':>5} {tm.get('count', 0):>6} {tm.get('skipped_ticks', 0):>7} "
                  f"{tm.get('late_p50_ms', float('nan')):>7.2f}ms {tm.get('late_p99_ms', float('nan')):>7.2f}ms "
                  f"{tm.get('late_max_ms', float('nan')):>7.2f}ms {tm.get('jitter_p99_ms', float('nan')):>8.2f}ms "
                  f"{seen:>10} {os.getloadavg()[0]:>5.2f} {ratio:>9}", flush=True)
    if not got[False] or not got[True]:
        print("no completed flight of one kind: no medians")
        return 1
    for key in ("late_p99_ms", "jitter_p99_ms"):
        off, on = (float(np.median([t.get(key, np.nan) for t in got[w]])) for w in (False, True))
        print(f"median {key}: without a page {off:.2f} ms, with {on:.2f} ms (ratio {on / off:.2f})")
    return 0


def _poller(url: str) -> subprocess.Popen[bytes]:
    """A process fetching ``url`` state.json every 100 ms from the start of the last (keep-alive), as the page does."""
    code = ("import http.client, time, urllib.parse\n"
            f"u = urllib.parse.urlsplit({url!r})\n"
            "c = http.client.HTTPConnection(u.hostname, u.port, timeout=10)\n"
            "while True:\n"
            "    t = time.monotonic()\n"
            "    c.request('GET', '/state.json')\n"
            "    c.getresponse().read()\n"
            "    time.sleep(max(0.0, 0.1 - (time.monotonic() - t)))\n")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def view_design(plan_file: str, mode: str, seconds: float) -> dict[str, float]:
    """``--view-design``: the streaming loop alone (5 vehicles at 100 Hz to sinks: a 10 ms period, as
    ``fly --sim --speedup 5``) with the live view as ``mode`` says, polled at 10 Hz by another process:
    ``none``; ``thread`` the view in the loop's process (the snapshot built on the loop's thread every
    0.1 s, the server and its JSON in a thread: the design before the child process); ``child`` the
    feed of ``fly --view`` (one frame pickled to the child's pipe every 0.1 s, the rest in the child)."""
    from gcs_tau.planning.planfile import load_plan
    from gcs_tau.view.feed import LiveFeed
    from gcs_tau.view.live import LiveFrame, LiveState, VehicleReport
    from gcs_tau.view.server import ViewServer

    plan = load_plan(plan_file)
    ids = list(plan.trajectories)
    clock = [time.monotonic()]

    def frame() -> LiveFrame:
        t = time.monotonic() - clock[0]
        return LiveFrame(t % 40.0, "mission", tuple(VehicleReport((t % 30.0, 2.0 + k, 10.0), "GUIDED", True, 0.1, 100, 12000, 0.05)
                                                      for k in range(len(ids))), (1.8, ids[0], ids[1]))

    def every_tenth(act: Callable[[], None]) -> Callable[[], None]:
        due = [0.0]

        def hook() -> None:
            now = time.monotonic()
            if now >= due[0]:
                due[0] = now + 0.1
                act()
        return hook

    poller = None
    try:
        if mode == "thread":
            live = LiveState(plan, (-5.0, 40.0), 0.5)
            server = ViewServer(live).start()
            poller = _poller(server.url)
            try:
                return run_case(5, 100.0, seconds, "sink", every_tenth(lambda: live.update(frame())))
            finally:
                server.stop()
        if mode == "child":
            with LiveFeed(plan, (-5.0, 40.0), 0.5, "127.0.0.1", 0) as feed:
                poller = _poller(feed.url)
                return run_case(5, 100.0, seconds, "sink", every_tenth(lambda: feed.send(("frame", frame()), droppable=True)))
        return run_case(5, 100.0, seconds, "sink")
    finally:
        if poller is not None:
            poller.kill()
            poller.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="streaming time per case (s)")
    ap.add_argument("--target", choices=("sim", "sink"), default="sim")
    ap.add_argument("--vehicles", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--rates", type=float, nargs="+", default=[20.0, 50.0])
    ap.add_argument("--view", metavar="PLAN.json", help="measure a whole flight without and with a live page instead (see above)")
    ap.add_argument("--rounds", type=int, default=3, help="--view: flights without and with a page, each")
    ap.add_argument("--speedup", type=float, default=5.0, help="--view: the simulated fleet's speedup")
    ap.add_argument("--poller", choices=("chromium", "http"), default="chromium", help="--view: what opens the page")
    ap.add_argument("--nice", type=int, default=10, help="--view: niceness of the browser (the tests run it at 10)")
    ap.add_argument("--max-tracking-error", type=float, default=5.0, help="--view: the flights' abort limit (m)")
    ap.add_argument("--view-design", metavar="PLAN.json", help="the streaming loop alone without a view, with the view in its "
                    "process and with the view's child process, alternately (see view_design)")
    a = ap.parse_args(argv)
    if a.view_design:
        print(f"streaming loop, 5 vehicles at 100 Hz to sinks, {a.seconds:g} s per case, the view polled at 10 Hz, "
              f"{a.rounds} rounds, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
        print(f"{'view':>6} {'sent':>6} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} {'loop CPU':>8} {'load':>5}")
        got: dict[str, list[float]] = {"none": [], "thread": [], "child": []}
        for _ in range(a.rounds):
            for mode in got:
                r = view_design(a.view_design, mode, a.seconds)
                got[mode].append(r["late_p99"])
                print(f"{mode:>6} {r['sent']:>6} {r['skipped']:>7} {r['late_p50']:>7.2f}ms {r['late_p99']:>7.2f}ms "
                      f"{r['late_max']:>7.2f}ms {100 * r['cpu']:>7.1f}% {os.getloadavg()[0]:>5.2f}", flush=True)
        base = float(np.median(got["none"]))
        for mode in ("thread", "child"):
            print(f"median late_p99 with the view's {mode}: {float(np.median(got[mode])):.2f} ms, without a view {base:.2f} ms "
                  f"(ratio {float(np.median(got[mode])) / base:.2f})")
        return 0
    if a.view:
        return view_cost(a.view, a.rounds, a.speedup, a.poller, a.nice, a.max_tracking_error)
    print(f"setpoint timing, target {a.target}, {a.seconds:g} s per case, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'vehicles':>8} {'Hz':>4} {'sent':>7} {'skipped':>7} {'jitter p50':>10} {'jitter p99':>10} {'late p50':>9} {'late p99':>9} {'late max':>9} {'GCS CPU':>7}")
    for n in a.vehicles:
        for rate in a.rates:
            r = run_case(n, rate, a.seconds, a.target)
            print(f"{n:>8} {rate:>4g} {r['sent']:>7} {r['skipped']:>7} {r['jitter_p50']:>8.3f}ms {r['jitter_p99']:>8.3f}ms "
                  f"{r['late_p50']:>7.3f}ms {r['late_p99']:>7.3f}ms {r['late_max']:>7.3f}ms {100 * r['cpu']:>6.0f}%", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
