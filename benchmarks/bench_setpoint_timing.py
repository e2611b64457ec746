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
"""

from __future__ import annotations

import argparse
import gc
import os
import socket
import sys
import time

import numpy as np

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.flight.summary import timing_stats
from gcs_tau.flight.table import SetpointTable, TickGrid
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import STREAM_RATES_HZ, VehicleLink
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
            cmds = [link.request_message_interval(message_id(m), hz) for link in links for m, hz in STREAM_RATES_HZ.items()]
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="streaming time per case (s)")
    ap.add_argument("--target", choices=("sim", "sink"), default="sim")
    ap.add_argument("--vehicles", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--rates", type=float, nargs="+", default=[20.0, 50.0])
    a = ap.parse_args(argv)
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
