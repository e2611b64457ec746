"""``gcs-tau replay PLAN.json|LOGDIR (--connect ... | --fleet ... | --sim) [--dry-run]``.

Flies a saved plan verbatim: a plan file, or the ``plan.json`` of a flight log folder
(then the flight options of that flight are the defaults, so the same command line
reproduces it). Refused (exit 1) when the plan does not verify or its hashes show that
it or its mission was edited. ``--dry-run`` prints the timeline and sends nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs_tau.commands._signals import interruptible

NAME = "replay"
HELP = "fly a saved plan verbatim (refused if edited or not verifying); --dry-run prints the timeline"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gcs_tau.commands.fly import add_connection_arguments

    p.add_argument("plan", metavar="PLAN.json|LOGDIR", help="a plan file, or a flight log folder to fly its plan again")
    p.add_argument("--dry-run", action="store_true", help="print the timeline of the flight (takeoff, pre-positioning, delayed starts, via points, arrival) and send nothing")
    add_connection_arguments(p)


def recorded_options(src: Path, sim: bool) -> dict[str, Any] | None:
    """The flight options recorded in the log folder ``src`` (its ``summary.json``), as defaults
    of this flight's options; None when ``src`` is not a log folder. ``InputError`` naming the
    file when they are not valid options (the file is input like any other)."""
    from gcs_tau.commands.fly import OPTION_KEYS
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.log import SUMMARY, read_summary
    from gcs_tau.flight.options import FlyOptions

    if not (src.is_dir() and (src / SUMMARY).exists()):
        return None
    recorded = read_summary(src).get("options") or {}
    if not isinstance(recorded, dict):
        raise InputError(f"{src / SUMMARY}: options: expected an object, got {type(recorded).__name__}")
    defaults = {k: recorded.get(k) for k in OPTION_KEYS}
    choice = recorded.get("rate_choice")
    if isinstance(choice, dict) and choice.get("source") == "plan":
        defaults.pop("rate", None)  # chosen from the plan, not given: chosen again for this fleet
    if not sim:
        defaults.pop("speedup", None)
    try:
        FlyOptions(**{k: v for k, v in defaults.items() if v is not None})
    except InputError as err:
        raise InputError(f"{src / SUMMARY}: recorded options: {err}") from None
    return defaults


@interruptible("replay", "plan")  # [issue 26 hook] SIGINT/SIGTERM/SIGHUP: abort, or a refusal log before arming
def run(args: argparse.Namespace) -> int:
    from gcs_tau.commands.fly import check_flight_arguments, flight_options, refusal, run_flight, signing_key, sim_options
    from gcs_tau.flight.fleetfile import check_autopilot_names
    from gcs_tau.flight.timeline import timeline
    from gcs_tau.planning.flyable import FlightRefused, prepare_plan

    src = Path(args.plan)
    defaults = recorded_options(src, args.sim)
    if args.dry_run:
        if args.speedup is not None and not args.sim:
            args.sim = True  # only to accept the option for the timeline
        opts = flight_options(args, defaults)
        signing_key(args)
        sim_options(args)
        check_autopilot_names(args.autopilot)
    else:
        opts = check_flight_arguments(args, defaults)  # bad options fail before anything is read or connected
    try:
        plan, text, verdict = prepare_plan(src, None, allow_mission=False)
    except FlightRefused as err:
        if args.dry_run:
            print(f"gcs-tau replay: refused: {err}", file=sys.stderr)
            return 1
        return refusal(args, err, command="replay", source=str(src), mission=err.mission)
    if args.dry_run:
        from gcs_tau.flight.fleetfile import parse_autopilot_args

        parse_autopilot_args(args.autopilot, list(plan.trajectories))
        print("\n".join(timeline(plan, opts)))
        print("dry run: nothing was sent")
        return 0
    return run_flight(plan, text, verdict, args, opts, command="replay", extra={"replay_of": str(src)})
