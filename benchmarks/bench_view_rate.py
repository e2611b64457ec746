"""How often the fleet view's replay page really updates: headless Chromium on ``gcs-tau view``'s page, in real time.

Serves ``LOGDIR`` (a flight log, e.g. from ``gcs-tau fly missions/paper-5uav.yaml --sim --yes
--log LOGDIR``) at ``--speed`` with the view's own server, opens the page in headless Chromium
in real time (no virtual time: the page's clock is the wall clock; sitl_tests/chromium.py's
``LiveBrowser``) and reads the page's own accounting (``#view-drawn``: updates drawn, page time
from the first to the last, the time one update takes to draw) once a second until the replay
reached its end; ``--rounds`` such replays, one after the other. Besides the whole replay's rate it
prints the rate after its first ``--warmup`` page s (the browser is still busy with plotly.js then;
main's polling benchmark counted after its first 5 s likewise) and the browser's CPU time per update
since then (its processes' user + system time from ``/proc``: the page's cost, whatever the load leaves it).

    .venv/bin/python benchmarks/bench_view_rate.py LOGDIR [--speed 4] [--rounds 3] [--nice 10]

(``--nice`` adds to the benchmark's own niceness: ``nice -n 10 ... --nice 0`` runs the browser at 10.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sitl_tests"))
from chromium import LiveBrowser, chromium_binary  # the browser tests' flags, from sitl_tests/

from gcs_tau.view.replay import LogReplay, ReplaySource
from gcs_tau.view.server import ViewServer

DRAWN = "document.getElementById('view-drawn').textContent"


def one_replay(logdir: str, speed: float, nice: int, limit: float, warmup: float) -> dict[str, Any]:
    """One replay of ``logdir`` at ``speed`` in a fresh browser: the page's accounting when it ended, with
    ``warm_rate`` the updates per page s after the first sample at or past ``warmup`` page s and ``cpu_ms`` the
    browser's CPU ms per update since then (None if no such sample)."""
    src = ReplaySource(LogReplay(logdir), speed=speed)
    with ViewServer(src, "127.0.0.1", 0) as server, LiveBrowser(server.url, nice=nice) as browser:
        deadline = time.monotonic() + limit
        drawn: dict[str, Any] = {}
        warm: tuple[float, int, float] | None = None
        while time.monotonic() < deadline:
            time.sleep(1.0)
            text = browser.evaluate(DRAWN)
            drawn = json.loads(text) if text else {}
            if warm is None and float(drawn.get("page_s") or 0.0) >= warmup:
                warm = (float(drawn["page_s"]), int(drawn["updates"]), browser.cpu_seconds())
            if drawn.get("ended"):
                break
        span = float(drawn.get("page_s") or 0.0) - warm[0] if warm else 0.0
        more = int(drawn.get("updates") or 0) - warm[1] if warm else 0
        drawn["warm_rate"] = more / span if warm and span > 0 else None
        drawn["cpu_ms"] = (browser.cpu_seconds() - warm[2]) * 1e3 / more if warm and more > 0 else None
        return drawn


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logdir")
    ap.add_argument("--speed", type=float, default=4.0, help="the replay's speed (x the mission clock)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--nice", type=int, default=10, help="niceness of the browser (the tests run it at 10)")
    ap.add_argument("--limit", type=float, default=300.0, help="wall s one replay may take")
    ap.add_argument("--warmup", type=float, default=5.0, help="page s left out of the second rate")
    args = ap.parse_args()
    if chromium_binary() is None:
        print("no Chromium: install the Debian package chromium")
        return 1
    span = LogReplay(args.logdir).t_span
    print(f"replay of {args.logdir} (mission time {span[0]:.1f} to {span[1]:.1f} s) at x{args.speed:g}, "
          f"headless Chromium at nice {min(19, os.nice(0) + args.nice)}, real time, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    print(f"{'round':>5} {'updates':>7} {'page s':>7} {'updates/s':>9} {'after ' + format(args.warmup, 'g') + ' s':>9} "
          f"{'ended':>5} {'draw mean':>9} {'draw max':>9} {'CPU/upd':>8} {'load':>5}")
    for k in range(args.rounds):
        d = one_replay(args.logdir, args.speed, args.nice, args.limit, args.warmup)
        warm = "-" if d["warm_rate"] is None else f"{d['warm_rate']:.2f}"
        cpu = "-" if d["cpu_ms"] is None else f"{d['cpu_ms']:.0f}ms"
        draw = d.get("draw_ms") or {}
        assert isinstance(draw, dict)
        print(f"{k + 1:>5} {d.get('updates', 0):>7} {float(d.get('page_s') or 0):>7.1f} {float(d.get('rate') or 0):>9.2f} {warm:>9} "
              f"{'yes' if d.get('ended') else 'no':>5} {float(draw.get('mean', 0)):>7.1f}ms {float(draw.get('max', 0)):>7.1f}ms "
              f"{cpu:>8} {os.getloadavg()[0]:>5.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
