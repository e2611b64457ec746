"""``gcs-tau replay PLAN.json|LOGDIR (--connect ... | --fleet ... | --sim) [--dry-run]``.

Flies a saved plan verbatim: a plan file, or the ``plan.json`` of a flight log folder
(then the flight options of that flight are the defaults, so the same command line
reproduces it). Refused (exit 1) when the plan does not verify or its hashes show that
it or its mission was edited. ``--dry-run`` prints the timeline and sends nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "replay"
HELP = "fly a saved plan verbatim (refused if edited or not verifying); --dry-run prints the timeline"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gcs_tau.commands.fly import add_connection_arguments

    p.add_argument("plan", metavar="PLAN.json|LOGDIR", help="a plan file, or a flight log folder to fly its plan again")
    p.add_argument("--dry-run", action="store_true", help="print the timeline of the flight (takeoff, pre-positioning, delayed starts, via points, arrival) and send nothing")
    add_connection_arguments(p)


def run(args: argparse.Namespace) -> int:
    from gcs_tau.commands.fly import OPTION_KEYS, flight_options, run_flight
    from gcs_tau.flight.log import SUMMARY, read_summary
    from gcs_tau.flight.timeline import timeline
    from gcs_tau.planning.flyable import FlightRefused, prepare_plan

    src = Path(args.plan)
    defaults = None
    if src.is_dir() and (src / SUMMARY).exists():
        try:
            recorded = read_summary(src).get("options", {})
        except (OSError, json.JSONDecodeError):
            recorded = {}
        defaults = {k: recorded.get(k) for k in OPTION_KEYS}
        if not args.sim:
            defaults.pop("speedup", None)
    try:
        plan, text, verdict = prepare_plan(src, None, allow_mission=False)
    except FlightRefused as err:
        print(f"gcs-tau replay: refused: {err}", file=sys.stderr)
        return 1
    if not args.dry_run:
        from gcs_tau.commands.fly import check_vehicle_choice

        check_vehicle_choice(args)
    if args.dry_run:
        if args.speedup is not None and not args.sim:
            args.sim = True  # only to accept the option for the timeline
        print("\n".join(timeline(plan, flight_options(args, defaults))))
        print("dry run: nothing was sent")
        return 0
    return run_flight(plan, text, verdict, args, option_defaults=defaults, command="replay", extra={"replay_of": str(src)})
