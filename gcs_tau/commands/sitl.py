"""``gcs-tau sitl MISSION.yaml [--autopilot [ID=]ardupilot|px4 ...] [--sitl-dir DIR] [--no-wait] [--fleet-out FLEET.yaml]``:
start one real flight stack per mission vehicle (ArduCopter SITL, or PX4 SIH), on the ground below
its start (:mod:`gcs_tau.sitl.stacks`; the stacks' folder: ``--sitl-dir``, else ``$GCS_TAU_SITL_DIR``,
else ``../shared/sitl``), wait until every one is ready (3D fix, pre-arm checks passing, PX4 SIH's
simulated sensors healthy, its estimate still: :meth:`gcs_tau.sitl.fleet.RealFleet.settle`, which
power-cycles one that cannot get there by itself; ``--no-wait``: not), then write the fleet file that flies them
(``gcs-tau fly MISSION --fleet FLEET.yaml``) and keep them running until Ctrl-C or SIGTERM, then
stop every one. A stack whose process exits meanwhile is power-cycled where it stands and waited
for again. ArduCopter SITL runs only while a client is connected: between ``sitl``'s checks and the
ground station's connection it stands still, its clock stopped. PX4 SIH stands at its own ground
altitude.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs_tau.sitl.stacks import StackKind

NAME = "sitl"
HELP = "start real ArduCopter SITL / PX4 SIH vehicles below a mission's starts, wait until each is ready and write the fleet file to fly them"
KIND: dict[str, StackKind] = {"ardupilot": "arducopter", "px4": "px4"}
"""``--autopilot`` name -> the stack that runs it."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="MISSION.yaml", help="the mission (its origin places the vehicles)")
    p.add_argument("--autopilot", action="append", metavar="[ID=]ardupilot|px4",
                   help="the stack of every vehicle, or of vehicle ID (default ardupilot); repeatable")
    p.add_argument("--sitl-dir", metavar="DIR", help="folder holding start-arducopter, start-px4, arducopter/ and px4/")
    p.add_argument("--no-wait", action="store_true",
                   help="write the fleet file at once, without waiting until every vehicle is ready (fly waits for them)")
    p.add_argument("--fleet-out", metavar="FLEET.yaml", default="sitl-fleet.yaml", help="fleet file to write (default sitl-fleet.yaml)")


def fleet_text(stacks: dict[str, tuple[str, str, int]]) -> str:
    """The fleet file of ``{id: (connection, autopilot, sysid)}`` (:mod:`gcs_tau.flight.fleetfile`)."""
    lines = ["# written by gcs-tau sitl: the real stacks it started (they stop with it)", "vehicles:"]
    lines += [f"  {vid}: {{connect: '{url}', autopilot: {ap}, sysid: {sysid}}}" for vid, (url, ap, sysid) in stacks.items()]
    return "\n".join(lines) + "\n"


def _stop_on_sigterm(signum: int, frame: object) -> None:
    """SIGTERM (``kill``) stops the vehicles as Ctrl-C does."""
    raise KeyboardInterrupt


def tolerance_warnings(tracking_tolerance: float, kinds: set[StackKind]) -> list[str]:
    """A warning per stack kind whose vehicles track looser than ``tracking_tolerance`` m (:data:`gcs_tau.sitl.ring.TOLERANCE`)."""
    from gcs_tau.sitl.ring import TOLERANCE

    names = {"arducopter": "ArduCopter SITL", "px4": "PX4 SIH"}
    return [f"warning: the mission's tracking_tolerance {tracking_tolerance:g} m is tighter than {names[k]} keeps "
            f"(give it {TOLERANCE[k]:g} m): fly may abort for a tracking error" for k in sorted(kinds) if tracking_tolerance < TOLERANCE[k]]


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gcs_tau.core import geo
    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import atomic_write_text, check_output_file
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.flight.fleetfile import parse_autopilot_args
    from gcs_tau.flight.setpoints import mission_frame
    from gcs_tau.sitl.fleet import RealFleet
    from gcs_tau.sitl.stacks import StackError, StackFleet, StackSpawn, missing_reason, sitl_dir

    mission = load_mission(args.mission)
    if mission.origin is None:
        raise InputError(f"{args.mission}: origin: needed to place the vehicles (lat, lon, alt)")
    out = check_output_file(args.fleet_out, "--fleet-out")
    folder = Path(args.sitl_dir) if args.sitl_dir else sitl_dir()
    ids = [v.id for v in mission.vehicles]
    autopilots = parse_autopilot_args(args.autopilot, ids)
    kinds = {KIND[autopilots.get(v, "ardupilot")] for v in ids}
    why = missing_reason(folder, sorted(kinds))
    if why is not None:
        raise InputError(f"--sitl-dir {folder}: {why}")
    o = mission.origin
    spawns = []
    for v in mission.vehicles:
        lat, lon, alt = geo.local_to_geodetic([float(v.start[0]), float(v.start[1]), 0.0], (o.lat, o.lon, o.alt), mission_frame(mission.frame))
        spawns.append(StackSpawn(v.id, KIND[autopilots.get(v.id, "ardupilot")], float(lat), float(lon), float(alt)))
    for line in tolerance_warnings(mission.tracking_tolerance, kinds):
        print(line, file=sys.stderr)
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    with StackFleet(folder) as stacks:
        try:
            fleet = RealFleet.start(stacks, spawns, (o.lat, o.lon, o.alt), hold=not args.no_wait)  # ArduCopter boots now
            if not args.no_wait:
                stacks.let_go()  # the checks' clients, then the ground station's, keep it running
                print(f"waiting until {', '.join(ids)} are ready (about a minute)", file=sys.stderr, flush=True)
                fleet.settle()
            for r in fleet.restarted:
                print(f"power-cycled {r}", file=sys.stderr)
            text = fleet_text({v.id: (v.stack.connection, v.stack.autopilot, v.stack.sysid) for v in fleet.vehicles})
            atomic_write_text(out, text)
            print(text, end="")
            ready = "" if args.no_wait else "every vehicle is ready; "
            print(f"fleet file: {out}\n{ready}fly them with: gcs-tau fly {args.mission} --fleet {out}   "
                  "(Ctrl-C here stops every vehicle)", flush=True)
            while True:
                dead = [v for v in fleet.vehicles if not v.stack.alive()]
                if dead:
                    print(f"gcs-tau sitl: {', '.join(v.id for v in dead)} exited; power-cycling where it stands", file=sys.stderr, flush=True)
                    fleet.settle(dead)  # restarts a stack whose process exited, then waits until it is ready
                    print(f"{', '.join(v.id for v in dead)} ready again", file=sys.stderr, flush=True)
                time.sleep(0.5)
        except (StackError, AssertionError, OSError) as err:
            print(f"gcs-tau sitl: {err}; stopping every vehicle", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("stopping every vehicle", file=sys.stderr)
            return 0
