"""The on-board tau player on one real ArduCopter 4.6 SITL vehicle: loads, plays, tracks.

Boots ArduCopter SITL (``SCR_ENABLE 1`` in an extra parameter file, ``tau_player.lua`` in its
``WORKDIR/scripts/``), waits for its EKF origin, writes the legs file of a two-leg ``pass`` plan
in its LOCAL_NED (``gcs_tau.onboard.legs``; the player polls for it), sets GUIDED, arms, takes off
to 5 m, writes the start file for the vehicle's boot time + 4 s (LOCAL_POSITION_NED's: a stand-in
for issue 30's synchronised start), and records LOCAL_POSITION_NED at 20 Hz until the plan's end.
Prints the player's STATUSTEXTs and the tracking error against ``core/trajectory.py`` (RMS, max,
at the end; LOCAL_POSITION_NED's ``time_boot_ms`` on the plan's clock). Not part of the test
suite (issue 30 item 6 makes real-SITL tests); ~80 s, one vehicle, niced.

    .venv/bin/python benchmarks/bench_onboard_sitl.py [--instance 17]
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.setpoints import VehicleFrame
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.onboard import PLAYER_NAME, player_source
from gcs_tau.onboard.legs import write_legs
from gcs_tau.sitl.stacks import arducopter_ports, missing_reason, sitl_dir

HOME = (47.397742, 8.545594, 488.0)
PLAN = Trajectory((Segment("tau-h", 0.0, 12.0, (0, 0, 5), (8, 4, 8), (0.9, 0.7, 1.0)),
                   Segment("tau-h", 8.0, 10.0, (8, 4, 8), (2, 12, 6), (0.6, 0.9, 0.8))), "pass")
"""Mission frame ENU at the vehicle's EKF origin, starting where the take-off leaves it."""


def port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed connection's TIME_WAIT is not a user
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def fly(instance: int, work: Path) -> int:
    sysid = instance
    port = arducopter_ports(instance)["mavlink"]
    (work / "scripts").mkdir(parents=True)
    (work / "scripts" / PLAYER_NAME).write_text(player_source(), encoding="ascii")
    (work / "extra.parm").write_text("SCR_ENABLE 1\n")
    cmd = ["nice", "-n", "10", str(sitl_dir() / "start-arducopter"), str(instance), str(sysid),
           ",".join(str(x) for x in (*HOME, 0)), str(work), str(work / "extra.parm")]
    proc = subprocess.Popen(cmd, stdout=(work / "sitl.out").open("w"), stderr=subprocess.STDOUT)
    t0 = time.monotonic()
    st: dict[str, object] = {"origin": None, "pos": None, "armed": False}
    track: list[tuple[int, float, float, float]] = []

    def say(*a: object) -> None:
        print(f"{time.monotonic() - t0:6.1f} s", *a, flush=True)

    try:
        link = None
        for _ in range(100):
            try:
                link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255)
                break
            except OSError:
                time.sleep(0.2)
        if link is None:
            print("SITL did not open its port", file=sys.stderr)
            return 1
        beat = [0.0]

        def pump() -> None:
            if time.monotonic() - beat[0] > 1.0:
                link.mav.heartbeat_send(6, 8, 0, 0, 0)
                beat[0] = time.monotonic()
            msg = link.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "STATUSTEXT" and msg.text.startswith("tau"):
                say("STATUSTEXT", msg.text)
            elif kind == "GPS_GLOBAL_ORIGIN":
                st["origin"] = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3)
            elif kind == "LOCAL_POSITION_NED":
                st["pos"] = (msg.time_boot_ms, msg.x, msg.y, msg.z)
                track.append(st["pos"])  # type: ignore[arg-type]
            elif kind == "HEARTBEAT" and msg.get_srcSystem() == sysid:
                st["armed"] = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

        def until(done: object, seconds: float, every: object = None) -> bool:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if done():  # type: ignore[operator]
                    return True
                if every is not None:
                    every()  # type: ignore[operator]
                for _ in range(5):
                    pump()
            return False

        link.wait_heartbeat(timeout=30)

        def ask() -> None:  # LOCAL_POSITION_NED at 20 Hz, GPS_GLOBAL_ORIGIN once
            link.mav.command_long_send(sysid, 1, 511, 0, 32, 50_000, 0, 0, 0, 0, 0)
            link.mav.command_long_send(sysid, 1, 512, 0, 49, 0, 0, 0, 0, 0, 0)

        if not until(lambda: st["origin"] is not None and st["pos"] is not None, 120, ask):
            print("no EKF origin within 120 s", file=sys.stderr)
            return 1
        vf = VehicleFrame.build("enu", st["origin"], st["origin"])  # type: ignore[arg-type]
        h = write_legs(work / "scripts" / "tau_legs.txt", "uav1", PLAN, vf)
        say("EKF origin", st["origin"], "legs written, hash", h)
        if not until(lambda: st["armed"], 90, lambda: (link.mav.command_long_send(sysid, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0),
                                                      link.mav.command_long_send(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))):
            print("did not arm in GUIDED within 90 s", file=sys.stderr)
            return 1
        link.mav.command_long_send(sysid, 1, 22, 0, 0, 0, 0, 0, 0, 0, 5.0)  # NAV_TAKEOFF 5 m
        until(lambda: st["pos"] is not None and st["pos"][3] < -4.8, 30)  # type: ignore[index]
        until(lambda: False, 2)
        start = int(st["pos"][0]) + 4000  # type: ignore[index]  # the vehicle's boot clock, as millis()
        tmp = work / "scripts" / "tau_start.txt.tmp"
        tmp.write_text(f"gcs-tau-start 1\nhash {h}\nstart_ms {start}\n")
        tmp.replace(work / "scripts" / "tau_start.txt")
        say("start file written: start_ms", start)
        track.clear()
        until(lambda: st["pos"] is not None and st["pos"][0] > start + (PLAN.t_end + 3) * 1000, PLAN.t_end + 30)  # type: ignore[index]
        arr = np.array(track, dtype=float)
        arr = arr[arr[:, 0] >= start]
        t = (arr[:, 0] - start) / 1000.0
        want = vf.to_local_ned(PLAN.state(t)[0])
        err = np.linalg.norm(arr[:, 1:] - want, axis=1)
        print(f"tracking over {t.size} samples (t 0..{t.max():.1f} s; plan ends at {PLAN.t_end:g} s, peak speed "
              f"{np.max(np.linalg.norm(PLAN.state(np.linspace(0, PLAN.t_end, 2001))[1], axis=1)):.2f} m/s): "
              f"RMS {np.sqrt(np.mean(err ** 2)):.3f} m, max {err.max():.3f} m, at the end {err[-1]:.3f} m")
        return 0
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instance", type=int, default=17, help="ArduCopter SITL instance (TCP 5760 + 10 * N); default 17")
    args = ap.parse_args()
    reason = missing_reason(sitl_dir(), ("arducopter",))
    if reason:
        print(reason, file=sys.stderr)
        return 2
    if not port_free(arducopter_ports(args.instance)["mavlink"]):
        print(f"instance {args.instance}: its port is in use; pick another --instance", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="onboard-sitl-") as work:
        return fly(args.instance, Path(work) / "vehicle")


if __name__ == "__main__":
    sys.exit(main())
