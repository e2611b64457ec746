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
``gcs-tau fly PLAN.json --sim --yes`` (``--speedup``, default 5) ``--rounds`` times without and
with ``--view 127.0.0.1:0``, alternately (back to back, so a change of machine load hits both),
the page opened during the flight in headless Chromium in real time (the browser tests' flags,
from sitl_tests/chromium.py as benchmarks/bench_view_rate.py does; ``--poller http``: a plain
HTTP client fetching ``state.json`` every 100 ms like the page, where there is no Chromium),
and prints each flight's ``setpoint_timing`` from its ``summary.json`` and the medians:

    .venv/bin/python benchmarks/bench_setpoint_timing.py --view PLAN.json [--rounds 3] [--poller chromium|http]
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
        while time.monotonic() < end:
            streamer.tick(time.monotonic())
            streamer.pump(hub)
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


def fly_once(plan: str, speedup: float, poller: str | None, nice: int) -> tuple[dict[str, float], int | None, bool]:
    """One simulated flight of ``plan`` (with a live page polled by ``poller`` when given): its
    summary's ``setpoint_timing``, how many state requests the HTTP poller made (None otherwise)
    and whether the flight completed."""
    log = Path(tempfile.mkdtemp(prefix="gcs-tau-bench-fly-")) / "log"
    cmd = [sys.executable, "-m", "gcs_tau", "fly", plan, "--sim", "--yes", "--speedup", str(speedup), "--log", str(log)]
    if poller is not None:
        cmd += ["--view", "127.0.0.1:0"]
    fly = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    browser: subprocess.Popen[bytes] | None = None
    stop, counted, profile = threading.Event(), [0], tempfile.mkdtemp(prefix="gcs-tau-bench-chromium-")
    try:
        assert fly.stderr is not None
        for line in fly.stderr:
            m = re.search(r"live view \(read-only\) at (http://\S+/)", line)
            if m and poller == "chromium":
                sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sitl_tests"))
                from chromium import FLAGS, chromium_binary  # the browser tests' flags, from sitl_tests/

                binary = chromium_binary()
                if binary is None:
                    raise SystemExit("no Chromium: install the Debian package chromium, or use --poller http")
                browser = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0", m.group(1)],
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                           preexec_fn=lambda: os.nice(nice))
            elif m and poller == "http":
                threading.Thread(target=_poll_http, args=(m.group(1), stop, counted), daemon=True).start()
        fly.wait(timeout=600)
    finally:
        stop.set()
        if fly.poll() is None:
            os.killpg(fly.pid, signal.SIGINT)
            fly.wait(timeout=30)
        if browser is not None:
            os.killpg(browser.pid, signal.SIGKILL)
            browser.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)
    summary = json.loads((log / "summary.json").read_text())
    shutil.rmtree(log.parent, ignore_errors=True)
    done = summary.get("status") == "completed"
    if not done:
        print(f"  (flight {summary.get('status')}: {summary.get('abort_reason') or summary.get('reason')}; not in the medians)")
    return dict(summary["setpoint_timing"]), (counted[0] if poller == "http" else None), done


def view_cost(plan: str, rounds: int, speedup: float, poller: str, nice: int) -> int:
    """``--view``: flights without and with a live page, alternately; each one's timing and the medians
    (of the completed flights: an aborted one streamed for less time)."""
    print(f"setpoint timing of gcs-tau fly {plan} --sim --speedup {speedup:g}, without and with a live page "
          f"({poller}), {rounds} rounds, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'page':>5} {'sent':>6} {'skipped':>7} {'late p50':>9} {'late p99':>9} {'late max':>9} {'jitter p99':>10} {'polls':>6} {'load':>5}")
    got: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    for _ in range(rounds):
        for with_page in (False, True):
            tm, polls, done = fly_once(plan, speedup, poller if with_page else None, nice)
            if done:
                got[with_page].append(tm)
            print(f"{'yes' if with_page else 'no':>5} {tm.get('count', 0):>6} {tm.get('skipped_ticks', 0):>7} "
                  f"{tm.get('late_p50_ms', float('nan')):>7.2f}ms {tm.get('late_p99_ms', float('nan')):>7.2f}ms "
                  f"{tm.get('late_max_ms', float('nan')):>7.2f}ms {tm.get('jitter_p99_ms', float('nan')):>8.2f}ms "
                  f"{'-' if polls is None else polls:>6} {os.getloadavg()[0]:>5.2f}", flush=True)
    for key in ("late_p99_ms", "jitter_p99_ms"):
        off, on = (float(np.median([t.get(key, np.nan) for t in got[w]])) for w in (False, True))
        print(f"median {key}: without a page {off:.2f} ms, with {on:.2f} ms (ratio {on / off:.2f})")
    return 0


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
    a = ap.parse_args(argv)
    if a.view:
        return view_cost(a.view, a.rounds, a.speedup, a.poller, a.nice)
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
