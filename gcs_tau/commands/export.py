"""``gcs-tau export PLAN.json --rate 20 -o DIR``: one setpoint CSV per vehicle.

Columns: ``t`` (mission clock, s), ``x, y, z`` (mission frame, m), ``vx, vy, vz`` (m/s),
``ax, ay, az`` (m/s^2), ``yaw`` (rad, heading from north, clockwise) and, when the mission
has an origin, ``lat, lon`` (deg, WGS-84) and ``alt`` (m AMSL). Each file is written
atomically; the rows run from t = 0 to the arrival time.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from gcs_tau.planning.planfile import Plan

NAME = "export"
HELP = "write a plan's setpoint streams, one CSV per vehicle (mission frame, and lat/lon/alt with an origin)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gcs_tau.flight.setpoints import DEFAULT_RATE_HZ, MAX_RATE_HZ, MIN_RATE_HZ

    parser.add_argument("plan", metavar="PLAN.json", help="plan file written by 'gcs-tau plan'")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ,
                        help=f"setpoint rate in Hz, {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the CSV files")
    parser.add_argument("--yaw", default="0", help="heading: degrees from north, or 'track' (default 0)")


def _yaw(text: str) -> float | Literal["track"]:
    from gcs_tau.core.errors import InputError

    if text == "track":
        return "track"
    try:
        import math

        return math.radians(float(text))
    except ValueError:
        raise InputError(f"--yaw: expected degrees or 'track', got {text!r}") from None


def export_plan(plan: Plan, rate: float, out_dir: str | Path, yaw: float | Literal["track"] = 0.0) -> list[Path]:
    """Write ``<out_dir>/<vehicle id>.csv`` for every vehicle of ``plan``; returns the paths."""
    from gcs_tau.core.fileio import atomic_write_text
    from gcs_tau.flight import setpoints as sp
    from gcs_tau.flight.stream import mission_frame

    mission = plan.mission
    frame = mission_frame(str(mission.frame).lower())
    origin = mission.origin
    vframe = None
    if origin is not None:
        o = (origin.lat, origin.lon, origin.alt)
        vframe = sp.VehicleFrame.build(frame, o, o)
    t_end = max(float(mission.arrival_time), max(tr.t_end for tr in plan.trajectories.values()))
    paths = []
    for vid, traj in plan.trajectories.items():
        stream = sp.sample(traj, rate=rate, t0=0.0, t1=t_end, yaw=yaw, frame=frame)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        head = ["t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw"]
        geodetic = None
        if vframe is not None:
            head += ["lat", "lon", "alt"]
            geodetic = vframe.to_global(stream.pos)
        w.writerow(head)
        for k in range(len(stream)):
            row = [f"{stream.t[k]:.4f}", *(f"{x:.4f}" for x in stream.pos[k]), *(f"{x:.4f}" for x in stream.vel[k]),
                   *(f"{x:.4f}" for x in stream.acc[k]), f"{stream.yaw[k]:.5f}"]
            if geodetic is not None:
                lat, lon, alt = geodetic
                row += [f"{lat[k]:.9f}", f"{lon[k]:.9f}", f"{alt[k]:.3f}"]
            w.writerow(row)
        path = Path(out_dir) / f"{vid}.csv"
        atomic_write_text(path, buf.getvalue())
        paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight import setpoints as sp
    from gcs_tau.planning.planfile import load_plan

    try:
        rate = sp.check_rate(args.rate)
    except ValueError as err:
        raise InputError(f"--rate: {err}") from None
    plan = load_plan(args.plan)
    paths = export_plan(plan, rate, args.output, _yaw(args.yaw))
    for p in paths:
        print(p)
    return 0
