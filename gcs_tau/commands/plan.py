"""``gcs-tau plan MISSION.yaml -o PLAN.json``: plan the mission and write the plan file.

Exit codes: 0 solved (plan written); 1 no collision-free plan found (nothing written,
unless ``--allow-unsolved`` writes it with ``"solved": false``); 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs_tau.planning.planfile import Plan

NAME = "plan"
HELP = "plan collision-free 4D trajectories for a mission (tau-H-PSO) and write the plan file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gcs_tau.commands._planner_options import add_planner_arguments

    parser.add_argument("mission", metavar="MISSION.yaml", help="mission file (see docs/mission-format.md)")
    parser.add_argument("-o", "--output", required=True, metavar="PLAN.json", help="plan file to write")
    add_planner_arguments(parser)
    parser.add_argument(
        "--allow-unsolved",
        action="store_true",
        help='write the plan even when it is not collision-free (with "solved": false; exit code still 1)',
    )
    parser.add_argument(
        "--timings",
        action="store_true",
        help="also write wall-clock times into metrics.wall_time_s (the file is then not byte-reproducible)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def summary(plan: Plan) -> str:
    """The per-vehicle table and the verdict line printed after planning (and by ``check``)."""
    m = plan.metrics
    lim = plan.mission.limits
    rows = [("vehicle", "stage", "delay s", "length m", "peak v m/s", "peak a m/s^2")]
    stages = m.get("vehicle_stage", {})
    for vid, tr in plan.trajectories.items():
        pv, pa = tr.peak_velocity().max(), tr.peak_acceleration().max()
        rows.append(
            (
                vid,
                stages.get(vid, "-"),
                f"{tr.t_start:.2f}",
                f"{tr.length():.2f}",
                f"{pv:.2f} / {lim.vmax:g}",
                f"{pa:.2f} / {lim.amax:g}",
            )
        )
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    sep = m.get("min_separation") or {}
    if sep.get("value") is not None:
        a, b = sep.get("pair", ["?", "?"])
        lines.append(
            f"min separation {sep['value']:.3f} m between {a} and {b} at t={sep['t']:.2f} s "
            f"(safe distance {plan.mission.safe_distance:g} m, PAZ D={plan.mission.paz.diameter:g} m "
            f"L={plan.mission.paz.height:g} m)"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from gcs_tau.commands._planner_options import PlanProgress, planner_overrides
    from gcs_tau.core.fileio import check_output_file
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.planning.planfile import save_plan
    from gcs_tau.planning.planner import plan_mission

    check_output_file(args.output, "-o")  # before the planning, not after it
    mission = load_mission(args.mission)
    overrides = planner_overrides(args)
    bar = PlanProgress(mission, overrides["iterations"], enabled=not args.quiet)
    try:
        plan = plan_mission(mission, progress=bar, **overrides)
    finally:
        bar.close()
    print(summary(plan))
    wall = plan.metrics.get("wall_time_s", {})
    iters = ", ".join(f"{k} {v}" for k, v in plan.metrics.get("iterations", {}).items())
    print(
        f"strategy {plan.strategy}, seed {plan.seed}: {'solved' if plan.solved else 'NOT solved'} "
        f"at stage {plan.stage} (iterations: {iters}; {wall.get('total', 0.0):.2f} s)"
    )
    if not plan.solved:
        for p in plan.metrics.get("problems", [])[:20]:
            print(f"  problem: {p}", file=sys.stderr)
        left = plan.metrics.get("conflicts_left", 0)
        if not args.allow_unsolved:
            print(
                f"gcs-tau plan: no collision-free plan found ({left} conflict(s) left); nothing written "
                "(--allow-unsolved writes it anyway)",
                file=sys.stderr,
            )
            return 1
        save_plan(plan, args.output, include_timings=args.timings)
        print(f"gcs-tau plan: wrote UNSOLVED plan to {args.output}", file=sys.stderr)
        return 1
    save_plan(plan, args.output, include_timings=args.timings)
    print(f"wrote {args.output}")
    return 0
