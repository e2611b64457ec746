"""``gcs-tau check PLAN.json``: re-verify a plan file from its contents alone.

Rebuilds every trajectory from the file, re-runs the continuous-time separation proof,
the limits, geofence, route and arrival checks, and detects a mission or plan edited
after planning (hashes; with ``--mission``, also a mission YAML that differs from the
plan's). Exit 0 valid, 1 invalid, 2 unreadable or malformed file.
"""

from __future__ import annotations

import argparse

NAME = "check"
HELP = "verify a plan file (continuous-time separation, limits, geofence, arrival, integrity)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", metavar="PLAN.json", help="plan file written by gcs-tau plan")
    parser.add_argument(
        "--mission", metavar="MISSION.yaml", default=None, help="also require the plan to be for this mission file"
    )


def run(args: argparse.Namespace) -> int:
    from gcs_tau.commands.plan import summary
    from gcs_tau.core.errors import listed
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.planning.planfile import integrity_problems, mission_problems, plan_from_dict, read_plan_file
    from gcs_tau.planning.verify import plan_metrics, verify_plan

    _, data = read_plan_file(args.plan)
    problems = integrity_problems(data, args.plan)
    plan = plan_from_dict(data, args.plan)
    verdict = verify_plan(plan)
    problems += verdict.problems
    if not plan.solved:
        problems.append('the plan is marked "solved": false (the planner found no collision-free plan)')
    if args.mission is not None:
        problems += mission_problems(plan, load_mission(args.mission))
    plan.metrics.update({k: v for k, v in plan_metrics(plan, verdict).items() if k != "problems"})
    print(summary(plan))
    if problems:
        print(f"INVALID: {args.plan} ({len(problems)} problem{'s' if len(problems) > 1 else ''})")
        print("  - " + listed(problems, "\n  - ", limit=100))
        return 1
    print(f"VALID: {args.plan} ({len(plan.trajectories)} vehicles, arrival at t={plan.mission.arrival_time:g} s)")
    return 0
