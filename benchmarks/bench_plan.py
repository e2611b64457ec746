"""Median wall time of the whole ``plan`` (all stages + verification) for N UAVs.

    .venv/bin/python benchmarks/bench_plan.py [--repeats 3] [--sizes 2 5 10 20 50]

N = 10 is ``missions/arrival-10uav.yaml``; the other sizes are the same kind of
simultaneous-arrival mission generated here (two-or-more rows of starts, a scrambled
ring of goals whose radius grows with N so goals stay outside each other's PAZ).
Prints one line per N: median / min wall time over the repeats, stage reached,
iterations, solved. The process first plans a 2-UAV mission once so that one-time costs
(numpy warm-up, the cached peak-factor tables, about 0.1-0.2 s) are not counted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import load_mission, mission_from_dict
from gcs_tau.planning.planner import plan_mission

ROOT = Path(__file__).resolve().parent.parent


def arrival_mission(n: int, seed: int = 1) -> Mission:
    """``n`` UAVs from rows of starts (4 m apart, z = 2) to a scrambled ring (z = 20)."""
    if n == 10:
        return load_mission(ROOT / "missions" / "arrival-10uav.yaml")
    per_row = max(2, int(np.ceil(np.sqrt(2 * n))))
    starts = [(3.0 + 4.0 * (i % per_row), 3.0 + 4.0 * (i // per_row), 2.0) for i in range(n)]
    radius = max(7.0, 4.0 * n / (2 * np.pi))
    centre = (3.0 + 2.0 * per_row, 3.0 + 4.0 * (n // per_row + 1) + radius, 20.0)
    perm = np.random.default_rng(seed).permutation(n)
    goals = [
        (centre[0] + radius * np.cos(2 * np.pi * p / n), centre[1] + radius * np.sin(2 * np.pi * p / n), centre[2])
        for p in perm.tolist()
    ]
    span = max(np.linalg.norm(np.subtract(g, s)) for s, g in zip(starts, goals, strict=True))
    return mission_from_dict(
        {
            "name": f"arrival-{n}uav",
            "arrival_time": float(max(30.0, np.ceil(span / 2.0))),
            "limits": {"vmax": 5.0, "amax": 2.0},
            "paz": {"diameter": 3.0, "height": 3.0},
            "safe_distance": 1.0,
            "planner": {"strategy": "tau-h", "particles": 40, "iterations": 150, "seed": seed},
            "vehicles": [
                {"id": f"uav{i + 1:02d}", "start": list(s), "goal": [float(x) for x in g]}
                for i, (s, g) in enumerate(zip(starts, goals, strict=True))
            ],
        },
        f"<arrival-{n}uav>",
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 5, 10, 20, 50])
    args = ap.parse_args()
    plan_mission(arrival_mission(2))  # warm-up: one-time table building is not part of the figures
    print(f"{'N':>3}  {'median s':>9}  {'min s':>7}  {'stage':<7} {'solved':<6} iterations")
    for n in args.sizes:
        mission = arrival_mission(n)
        times = []
        plan = None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            plan = plan_mission(mission)
            times.append(time.perf_counter() - t0)
        assert plan is not None
        iters = ", ".join(f"{k} {v}" for k, v in plan.metrics["iterations"].items())
        print(
            f"{n:>3}  {statistics.median(times):>9.3f}  {min(times):>7.3f}  {plan.stage:<7} {plan.solved!s:<6} {iters}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
