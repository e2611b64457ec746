"""``gcs-tau sitl MISSION.yaml [--autopilot [ID=]ardupilot|px4 ...] [--sitl-dir DIR] [--fleet-out FLEET.yaml]``:
start one real flight stack per mission vehicle (ArduCopter SITL, or PX4 SIH), on the ground below
its start, write the fleet file that flies them (``gcs-tau fly MISSION --fleet FLEET.yaml``) and keep
them running until Ctrl-C, then stop every one (:mod:`gcs_tau.sim.stacks`; the stacks' folder:
``--sitl-dir``, else ``$GCS_TAU_SITL_DIR``, else ``../shared/sitl``). ArduCopter SITL boots when the
ground station first connects; PX4 SIH stands at its own ground altitude.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs_tau.sim.stacks import StackKind

NAME = "sitl"
HELP = "start real ArduCopter SITL / PX4 SIH vehicles below a mission's starts and write the fleet file to fly them"
KIND: dict[str, StackKind] = {"ardupilot": "arducopter", "px4": "px4"}
"""``--autopilot`` name -> the stack that runs it."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="MISSION.yaml", help="the mission (its origin places the vehicles)")
    p.add_argument("--autopilot", action="append", metavar="[ID=]ardupilot|px4",
                   help="the stack of every vehicle, or of vehicle ID (default ardupilot); repeatable")
    p.add_argument("--sitl-dir", metavar="DIR", help="folder holding start-arducopter, start-px4, arducopter/ and px4/")
    p.add_argument("--fleet-out", metavar="FLEET.yaml", default="sitl-fleet.yaml", help="fleet file to write (default sitl-fleet.yaml)")


def fleet_text(stacks: dict[str, tuple[str, str, int]]) -> str:
    """The fleet file of ``{id: (connection, autopilot, sysid)}`` (:mod:`gcs_tau.flight.fleetfile`)."""
    lines = ["# written by gcs-tau sitl: the real stacks it started (they stop with it)", "vehicles:"]
    lines += [f"  {vid}: {{connect: '{url}', autopilot: {ap}, sysid: {sysid}}}" for vid, (url, ap, sysid) in stacks.items()]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gcs_tau.core import geo
    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import atomic_write_text, check_output_file
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.flight.fleetfile import parse_autopilot_args
    from gcs_tau.flight.setpoints import mission_frame
    from gcs_tau.sim.stacks import StackError, StackFleet, StackSpawn, missing_reason, sitl_dir

    mission = load_mission(args.mission)
    if mission.origin is None:
        raise InputError(f"{args.mission}: origin: needed to place the vehicles (lat, lon, alt)")
    out = check_output_file(args.fleet_out, "--fleet-out")
    folder = Path(args.sitl_dir) if args.sitl_dir else sitl_dir()
    ids = [v.id for v in mission.vehicles]
    autopilots = parse_autopilot_args(args.autopilot, ids)
    why = missing_reason(folder, sorted({KIND[autopilots.get(v, "ardupilot")] for v in ids}))
    if why is not None:
        raise InputError(f"--sitl-dir {folder}: {why}")
    o = mission.origin
    spawns = []
    for v in mission.vehicles:
        lat, lon, alt = geo.local_to_geodetic([float(v.start[0]), float(v.start[1]), 0.0], (o.lat, o.lon, o.alt), mission_frame(mission.frame))
        spawns.append(StackSpawn(v.id, KIND[autopilots.get(v.id, "ardupilot")], float(lat), float(lon), float(alt)))
    with StackFleet(folder) as fleet:
        try:
            started = fleet.start(spawns, hold=False)
        except StackError as err:
            print(f"gcs-tau sitl: {err}", file=sys.stderr)
            return 1
        text = fleet_text({st.name: (st.connection, st.autopilot, st.sysid) for st in started})
        atomic_write_text(out, text)
        print(text, end="")
        print(f"fleet file: {out}\nfly them with: gcs-tau fly {args.mission} --fleet {out}   (Ctrl-C here stops every vehicle)", flush=True)
        try:
            while all(st.alive() for st in started):
                time.sleep(0.5)
            dead = [st.name for st in started if not st.alive()]
            print(f"gcs-tau sitl: {', '.join(dead)} exited; stopping every vehicle", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("stopping every vehicle", file=sys.stderr)
            return 0
