"""Benchmark of the simulated fleet: N vehicles, physics at P Hz, telemetry, in real time.

Starts a ``SimFleet`` (one process), registers one GCS socket per vehicle, optionally
streams SET_POSITION_TARGET_LOCAL_NED at 20 Hz to every vehicle (GUIDED, flying), and
measures over the window: the sim clock against the wall clock (real-time factor), the
achieved physics rate, loop overruns, telemetry messages received per vehicle per
second, and the CPU share of the fleet process (utime + stime from /proc).

    .venv/bin/python benchmarks/bench_sim.py --vehicles 50 --physics 50 100 --seconds 20
"""

from __future__ import annotations

import argparse
import os
import selectors
import socket
import time

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.sim import SimFleet, default_spawns

M = mavlink


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(n: int, physics_hz: float, seconds: float, setpoints: bool) -> dict:
    with SimFleet(default_spawns(n), speedup=1.0, physics_hz=physics_hz) as fleet:
        pid = fleet._proc.pid  # the benchmark measures that process
        socks, mavs = [], []
        sel = selectors.DefaultSelector()
        for k, v in enumerate(fleet.vehicles):
            host, port = v.connection.split(":")[1:]
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.connect((host, int(port)))
            s.setblocking(False)
            mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
            s.send(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav))
            sel.register(s, selectors.EVENT_READ, k)
            socks.append(s)
            mavs.append(mav)

        def send(k, msg):
            socks[k].send(msg.pack(mavs[k]))

        time.sleep(1.5)  # position estimate ready
        if setpoints:
            for k in range(n):
                send(k, mavs[k].command_long_encode(k + 1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0))
                send(k, mavs[k].command_long_encode(k + 1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
                send(k, mavs[k].command_long_encode(k + 1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 5.0))
            time.sleep(1.0)
        counts = [0] * n
        s0, c0, w0 = fleet.stats(), cpu_seconds(pid), time.monotonic()
        next_sp = w0
        sent = 0
        while time.monotonic() - w0 < seconds:
            now = time.monotonic()
            if setpoints and now >= next_sp:
                for k in range(n):
                    send(k, mavs[k].set_position_target_local_ned_encode(
                        0, k + 1, 1, M.MAV_FRAME_LOCAL_NED, 3520, 2.0, 0.0, -5.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0))
                sent += n
                next_sp += 0.05
            for key, _ev in sel.select(max(0.0, min(0.01, next_sp - time.monotonic()))):
                s = key.fileobj
                while True:
                    try:
                        s.recv(4096)
                    except BlockingIOError:
                        break
                    counts[key.data] += 1
        w1, c1, s1 = time.monotonic(), cpu_seconds(pid), fleet.stats()
        for s in socks:
            s.close()
    wall = w1 - w0
    sim = s1["t"] - s0["t"]
    return {
        "vehicles": n, "physics_hz": physics_hz, "setpoints_hz": 20.0 if setpoints else 0.0,
        "wall_s": wall, "realtime_factor": sim / wall, "physics_rate_hz": (s1["steps"] - s0["steps"]) / wall,
        "overruns": s1["overruns"] - s0["overruns"], "cpu_share": (c1 - c0) / wall,
        "telemetry_per_vehicle_hz": sum(counts) / n / wall, "setpoints_sent_hz": sent / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, nargs="+", default=[50])
    ap.add_argument("--physics", type=float, nargs="+", default=[50.0, 100.0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--no-setpoints", action="store_true")
    args = ap.parse_args()
    print(f"{'N':>4} {'phys Hz':>8} {'sp Hz':>6} {'RT factor':>9} {'phys rate':>10} {'overruns':>8} "
          f"{'CPU':>6} {'telem/veh':>10}")
    for n in args.vehicles:
        for hz in args.physics:
            r = run(n, hz, args.seconds, not args.no_setpoints)
            print(f"{r['vehicles']:>4} {r['physics_hz']:>8.0f} {r['setpoints_hz']:>6.0f} {r['realtime_factor']:>9.4f} "
                  f"{r['physics_rate_hz']:>10.2f} {r['overruns']:>8d} {100 * r['cpu_share']:>5.1f}% "
                  f"{r['telemetry_per_vehicle_hz']:>9.1f}/s", flush=True)


if __name__ == "__main__":
    main()
