"""The whole ``gcs-tau plan`` command at fleet scale: wall, CPU, planner time, stage, peak RSS.

    .venv/bin/python benchmarks/bench_plan.py [--repeats 3] [--families paper swap]
        [--sizes 10 20 50 100 200] [--large] [--tree DIR] [--out DIR]

Families (every mission is generated here, deterministically, and written as YAML):

- ``paper``: the paper's section-5 case (:func:`gcs_tau.study.scenario.make_case`, case 0,
  campaign seed 1: start -> slot near a common middle point -> goal, 1.5 x time slack) in
  the paper's 30 m cube up to N = 100; above that the cube grows as ``N^(1/3)`` so the
  density stays that of N = 100 (the rejection sampler cannot place 3 N points 3 m apart
  in 30 m any more).
- ``swap``: an antipodal swap: N vehicles evenly spaced on a circle (3.5 m apart on the arc,
  radius at least 12 m) at 10 m altitude each fly to the opposite point; every straight
  path crosses the centre at the same instant, and when 4 divides N two pairs meet head-on
  on an axis-aligned line (only CR-IIW can separate them).

Each mission is planned by a fresh ``python -m gcs_tau plan MISSION -o PLAN --timings``
process (``--allow-unsolved``, so unsolved plans are reported too): wall time of the whole
command, its CPU time (user + system), its peak RSS, and, from the plan file, the planner's
own time (``metrics.wall_time_s.total``), the stage, the iterations per stage, the total
path length and the verified minimum separation. ``--help`` is timed the same way. Wall
times are the median over ``--repeats`` runs; the load average (1 min) beside each figure
says how busy the machine was. ``--tree DIR`` runs another source tree (e.g. a checkout of
an older commit) with the same missions; ``--out DIR`` keeps the plan files (to compare
plans byte for byte). The last column is the ratio of the median wall time to the figure
kept in ``docs/benchmarks.md`` (table "Planner at fleet scale", column "before").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_from_dict, mission_to_dict
from gcs_tau.study.scenario import SCENARIO, make_case

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "benchmarks.md"


def paper_mission(n: int) -> Mission:
    """The paper-style case 0 of campaign seed 1 with ``n`` vehicles (see the module doc)."""
    cube = SCENARIO.cube * max(1.0, n / 100.0) ** (1.0 / 3.0)
    case = make_case(n, 0, 1, replace(SCENARIO, cube=round(cube, 3)))
    return case.mission


def swap_mission(n: int) -> Mission:
    """``n`` vehicles swap antipodal points of a circle at 10 m altitude (see the module doc)."""
    radius = max(12.0, 3.5 * n / (2.0 * math.pi))
    c = radius + 3.0
    ang = 2.0 * math.pi * np.arange(n) / n
    start = np.stack([c + radius * np.cos(ang), c + radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    goal = np.stack([c - radius * np.cos(ang), c - radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    return mission_from_dict(
        {
            "name": f"swap-{n}uav",
            "arrival_time": float(math.ceil(2.5 * radius)),
            "limits": {"vmax": 5.0, "amax": 2.0},
            "paz": {"diameter": 3.0, "height": 3.0},
            "safe_distance": 1.0,
            "geofence": {"min": [0.0, 0.0, 0.0], "max": [2.0 * c, 2.0 * c, 30.0]},
            "planner": {"strategy": "tau-h", "particles": 40, "iterations": 150, "seed": 1},
            "vehicles": [
                {"id": f"uav{i + 1:03d}", "start": [round(float(x), 3) for x in s], "goal": [round(float(x), 3) for x in g]}
                for i, (s, g) in enumerate(zip(start, goal, strict=True))
            ],
        },
        f"<swap-{n}uav>",
    )


FAMILIES = {"paper": paper_mission, "swap": swap_mission}


@dataclass
class Run:
    """One process: wall and CPU time (s), peak RSS (MB), exit code, the plan document (or None)."""

    wall: float
    cpu: float
    rss_mb: float
    code: int
    load: float
    plan: dict[str, Any] | None


def run_process(args: list[str], tree: Path, plan_path: Path | None) -> Run:
    """Run ``python -m gcs_tau ARGS`` in ``tree`` (``-m`` puts the working directory first on
    the path, so it must be the tree); wait4 gives CPU and RSS."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs_tau", *args], env=env, cwd=tree, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.stderr:
        proc.stderr.close()
    plan = None
    if plan_path is not None and plan_path.exists():
        plan = json.loads(plan_path.read_text())
    elif proc.returncode not in (0, 1):
        print(err, file=sys.stderr)
    return Run(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, proc.returncode, load, plan)


def previous_figures(path: Path = DOCS) -> dict[tuple[str, int], float]:
    """``(family, N) -> wall s`` from the "before" column of the fleet-scale table in the docs."""
    out: dict[tuple[str, int], float] = {}
    if not path.exists():
        return out
    text = path.read_text()
    start = text.find("<!-- bench_plan table -->")
    if start < 0:
        return out
    for line in text[start:].splitlines()[1:]:
        if not line.startswith("|"):
            if out:
                break
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        m = re.fullmatch(r"(\w+)\s+N\s*=\s*(\d+)", cells[0])
        if m and len(cells) > 1:
            before = re.match(r"[\d.]+", cells[1])
            if before:
                out[(m.group(1), int(m.group(2)))] = float(before.group(0))
    return out


def summarise(plan: dict[str, Any] | None) -> tuple[str, str, str, float, float, float]:
    """(stage, solved, iterations, planner s, total length m, min separation m) of a plan document."""
    if plan is None:
        return "-", "-", "-", math.nan, math.nan, math.nan
    m = plan["metrics"]
    iters = ",".join(f"{k}:{v}" for k, v in m.get("iterations", {}).items())
    sep = (m.get("min_separation") or {}).get("value")
    return (
        plan["stage"],
        "yes" if plan["solved"] else "NO",
        iters,
        float(m.get("wall_time_s", {}).get("total", math.nan)),
        float(sum(m.get("length", {}).values())),
        float(sep) if sep is not None else math.nan,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--families", nargs="+", choices=sorted(FAMILIES), default=["paper", "swap"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 100, 200])
    ap.add_argument("--large", action="store_true", help="also N = 500 (one run)")
    ap.add_argument("--tree", type=Path, default=ROOT, help="source tree to run (default: this one)")
    ap.add_argument("--out", type=Path, default=None, help="keep the missions and plan files here")
    ap.add_argument("--no-help", action="store_true", help="do not time gcs-tau --help")
    args = ap.parse_args()
    previous = previous_figures()
    work = Path(tempfile.mkdtemp(prefix="bench-plan-")) if args.out is None else args.out
    work.mkdir(parents=True, exist_ok=True)
    print(f"tree {args.tree}; {os.cpu_count()} cores; load at start {os.getloadavg()[0]:.2f}", flush=True)
    if not args.no_help:
        runs = [run_process(["--help"], args.tree, None) for _ in range(max(args.repeats, 3))]
        walls = [r.wall for r in runs]
        print(
            f"--help: median {statistics.median(walls):.3f} s, min {min(walls):.3f} s, "
            f"cpu {statistics.median([r.cpu for r in runs]):.3f} s, load {runs[0].load:.2f}",
            flush=True,
        )
    header = (
        f"{'mission':<14} {'wall s':>7} {'min s':>7} {'cpu s':>7} {'planner s':>9} {'RSS MB':>7} {'load':>5} "
        f"{'stage':<7} {'solved':<6} {'length m':>9} {'min sep m':>9} {'ratio':>6}  iterations"
    )
    print(header, flush=True)
    sizes = list(args.sizes) + ([500] if args.large else [])
    for family in args.families:
        for n in sizes:
            mission = FAMILIES[family](n)
            mpath = work / f"{family}-{n}.yaml"
            mpath.write_text(yaml.safe_dump(mission_to_dict(mission), sort_keys=False))
            runs = []
            for r in range(1 if n >= 500 else args.repeats):
                ppath = work / f"{family}-{n}-run{r}.json"
                ppath.unlink(missing_ok=True)
                runs.append(
                    run_process(
                        ["plan", str(mpath), "-o", str(ppath), "--timings", "-q", "--allow-unsolved"], args.tree, ppath
                    )
                )
            walls = [x.wall for x in runs]
            med = statistics.median(walls)
            stage, solved, iters, _, length, sep = summarise(runs[-1].plan)
            planner_med = statistics.median([summarise(x.plan)[3] for x in runs])
            before = previous.get((family, n))
            ratio = f"{med / before:6.2f}" if before else "     -"
            print(
                f"{family + ' N=' + str(n):<14} {med:>7.2f} {min(walls):>7.2f} "
                f"{statistics.median([x.cpu for x in runs]):>7.2f} {planner_med:>9.2f} "
                f"{max(x.rss_mb for x in runs):>7.0f} {statistics.median([x.load for x in runs]):>5.2f} "
                f"{stage:<7} {solved:<6} {length:>9.1f} {sep:>9.3f} {ratio}  {iters}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
