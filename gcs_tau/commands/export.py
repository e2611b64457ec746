"""``gcs-tau export PLAN.json --rate 20 -o DIR``: one setpoint CSV per vehicle.

Columns: ``t`` (mission clock, s), ``x, y, z`` (mission frame, m), ``vx, vy, vz`` (m/s),
``ax, ay, az`` (m/s^2), ``yaw`` (rad, heading from north, clockwise) and, when the mission
has an origin, ``lat, lon`` (deg, WGS-84) and ``alt`` (m AMSL). Each file is written
atomically; the rows run from t = 0 to the arrival time. The plan is checked as ``fly`` checks
it first (it must verify and not have been edited: exit 1 otherwise), and the output folder
before anything is computed.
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
    from gcs_tau.commands._values import real

    parser.add_argument("--rate", type=real(MIN_RATE_HZ, MAX_RATE_HZ), default=DEFAULT_RATE_HZ,
                        help=f"setpoint rate in Hz, {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the CSV files")
    parser.add_argument("--yaw", default="0", help="heading: degrees from north, or 'track' (default 0)")


def _yaw(text: str) -> float | Literal["track"]:
    import math

    from gcs_tau.core.errors import InputError

    if text == "track":
        return "track"
    try:
        heading = float(text)
    except ValueError:
        heading = math.nan
    if not math.isfinite(heading):
        raise InputError(f"--yaw: expected a heading in degrees or 'track', got {text[:40]!r}")
    return math.radians(heading)


def export_plan(plan: Plan, rate: float, out_dir: str | Path, yaw: float | Literal["track"] = 0.0) -> list[Path]:
    """Write ``<out_dir>/<vehicle id>.csv`` for every vehicle of ``plan``; returns the paths."""
    from gcs_tau.core.fileio import atomic_write_text, check_name
    from gcs_tau.flight import setpoints as sp
    from gcs_tau.flight.setpoints import mission_frame

    mission = plan.mission
    frame = mission_frame(str(mission.frame).lower())
    origin = mission.origin
    vframe = None
    if origin is not None:
        o = (origin.lat, origin.lon, origin.alt)
        vframe = sp.VehicleFrame.build(frame, o, o)
    t_end = max(float(mission.arrival_time), max(tr.t_end for tr in plan.trajectories.values()))
    for vid in plan.trajectories:
        check_name(vid, "vehicle id")  # it names a file in out_dir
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
    import sys

    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import check_output_dir
    from gcs_tau.flight import setpoints as sp
    from gcs_tau.planning.flyable import FlightRefused, prepare_plan

    try:
        rate = sp.check_rate(args.rate)
    except ValueError as err:
        raise InputError(f"--rate: {err}") from None
    yaw = _yaw(args.yaw)
    out = check_output_dir(args.output, "-o")
    try:
        plan, _, _ = prepare_plan(args.plan, allow_mission=False)
    except FlightRefused as err:
        print(f"gcs-tau export: refused: {err}", file=sys.stderr)
        return 1
    paths = export_plan(plan, rate, out, yaw)
    for p in paths:
        print(p)
    return 0
