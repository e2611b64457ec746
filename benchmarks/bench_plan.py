"""The whole ``gcs-tau plan`` command at fleet scale: wall, CPU, peak RSS, stages, each plan checked.

    .venv/bin/python benchmarks/bench_plan.py [--family paper-like swap] [--n 10 50 100]
        [--repeats 1] [--timeout S] [--tree DIR] [--out DIR] [--help-time]

Families (every mission is generated here, deterministically, and written as YAML):

- ``paper-like`` (issue 27): N vehicles fly start -> one slot -> goal, all arriving together, in
  a cube of constant density: 10 vehicles per 30 m cube (the paper's largest case), side
  ``30 (N/10)^(1/3)`` m. The slots are the N points of a 4 m grid nearest a middle point M
  (M uniform in the cube, the grid inside it), as in ``missions/paper-5uav.yaml`` (slots 4 m
  around M); starts and goals uniform in the cube, 3 m from each other and from the slots
  (rejection sampling), slots assigned by minimum route length (Hungarian algorithm), the
  arrival time 1.5 x the slowest straight flight (:func:`gcs_tau.study.scenario.arrival_time`),
  the paper's limits and PAZ; seed 1.
- ``swap`` (issue 27): N vehicles evenly on one circle at 10 m altitude, 9.4 m apart along it,
  each flying to the antipodal point (every path crosses the centre); arrival time by the
  same rule; when 4 divides N two pairs meet head-on on an axis-aligned line (only CR-IIW
  can separate them).
- ``paper``: the study's section-5 case (:func:`gcs_tau.study.scenario.make_case`, case 0,
  campaign seed 1) in the paper's 30 m cube up to N = 100, the cube growing as ``N^(1/3)``
  above; ``swap-3.5``: the earlier swap (3.5 m on the arc, radius >= 12 m, T = 2.5 radius s).

Each mission is planned by a fresh ``python -m gcs_tau plan MISSION -o PLAN --timings -q
--allow-unsolved`` process (the whole command), then checked by a fresh ``gcs-tau check PLAN
--mission MISSION`` (the verifier, from the file alone). Printed per case: wall time of the
command, its CPU time (user + system) and peak RSS (``wait4``: ``ru_maxrss``), the planner's and
the verifier's own seconds (``metrics.wall_time_s``), the 1-minute load average, the stage, the
check's verdict and seconds, the total path length, the verified minimum separation, the ratio
to the "before" column of ``docs/benchmarks.md``'s first plan table, the iterations per stage
and the conflicts left after each stage (``metrics.stage_conflicts``). ``--repeats`` runs the
missions below N = 200 that many times (median wall time); ``--timeout`` kills a planning
that runs longer; ``--tree DIR`` runs another source tree (e.g. a checkout of an older commit);
``--out DIR`` keeps the missions and plans (to compare plans byte for byte).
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
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_from_dict, mission_to_dict
from gcs_tau.study.scenario import SCENARIO, arrival_time, case_rng, make_case

Array = NDArray[np.float64]

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "benchmarks.md"

GRID_SPACING = 4.0
"""m: the paper-like family's slot grid."""
PAPER_LIKE_SIDE, PAPER_LIKE_FLEET = 30.0, 10
"""The paper-like family's density: the paper's largest case, 10 vehicles in a 30 m cube."""
PAPER_LIKE_SEED = 27
"""Case seed of the paper-like family (issue 27)."""
SWAP_ARC = 9.4
"""m: the swap family's spacing along the circle."""


def paper_mission(n: int) -> Mission:
    """The paper-style case 0 of campaign seed 1 with ``n`` vehicles (see the module doc)."""
    cube = SCENARIO.cube * max(1.0, n / 100.0) ** (1.0 / 3.0)
    case = make_case(n, 0, 1, replace(SCENARIO, cube=round(cube, 3)))
    return case.mission


def _mission(name: str, arrival: float, box: Array, vehicles: list[dict[str, Any]], seed: int) -> Mission:
    """A mission with the paper's limits, PAZ and planner settings (geofence ``box`` = max corner, m)."""
    r3 = lambda p: [round(float(x), 3) for x in p]  # readable missions
    return mission_from_dict(
        {
            "name": name,
            "arrival_time": arrival,
            "limits": {"vmax": SCENARIO.vmax, "amax": SCENARIO.amax},
            "paz": {"diameter": 2.0 * SCENARIO.paz_radius, "height": 2.0 * SCENARIO.paz_radius},
            "safe_distance": SCENARIO.safe_distance,
            "geofence": {"min": [0.0, 0.0, 0.0], "max": [float(x) for x in box]},
            "planner": {"strategy": "tau-h", "particles": 40, "iterations": 150, "seed": seed},
            "vehicles": [{k: (r3(v) if k in ("start", "goal") else ([r3(v[0])] if k == "via" else v))
                          for k, v in veh.items()} for veh in vehicles],
        },
        f"<{name}>",
    )


def grid_slots(n: int, spacing: float = GRID_SPACING) -> Array:
    """The ``n`` points of a cubic grid (``spacing`` m) nearest its centre point, offsets (n, 3) m:
    by distance, ties in lexicographic order (deterministic)."""
    half = math.ceil(0.5 * n ** (1.0 / 3.0)) + 1
    ax = np.arange(-half, half + 1)
    pts = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    order = np.lexsort((pts[:, 2], pts[:, 1], pts[:, 0], np.sum(pts * pts, axis=1)))
    return pts[order[:n]] * spacing


def _far_points(rng: np.random.Generator, taken: Array, count: int, lo: float, hi: float, spacing: float) -> Array:
    """``count`` points uniform in the cube ``[lo, hi]^3``, each ``spacing`` m from ``taken`` and each other (rejection)."""
    out = list(taken)
    for _ in range(count):
        arr = np.asarray(out)
        for _draw in range(SCENARIO.max_draws):
            p = rng.uniform(lo, hi, size=3)
            if arr.size == 0 or np.min(np.sum((arr - p) ** 2, axis=1)) >= spacing * spacing:
                break
        else:
            raise RuntimeError(f"no point {spacing} m from {len(out)} others")
        out.append(p)
        arr = np.asarray(out)
    return np.asarray(out[len(taken):])


def paper_like_mission(n: int) -> Mission:
    """``n`` vehicles: start -> one slot on a 4 m grid around a middle point M -> goal, in a cube
    of constant density (the paper's largest case, 10 vehicles in 30 m; see the module doc)."""
    side = PAPER_LIKE_SIDE * (n / PAPER_LIKE_FLEET) ** (1.0 / 3.0)
    rng = case_rng(PAPER_LIKE_SEED, n, 0)
    offsets = grid_slots(n)
    reach = float(np.abs(offsets).max()) + SCENARIO.paz_radius
    middle = rng.uniform(reach, side - reach, size=3)
    slots = middle + offsets
    lo, hi = SCENARIO.paz_radius, side - SCENARIO.paz_radius
    starts = _far_points(rng, slots, n, lo, hi, SCENARIO.spacing)
    goals = _far_points(rng, np.concatenate([slots, starts]), n, lo, hi, SCENARIO.spacing)
    length = np.linalg.norm(starts[:, None] - slots[None], axis=-1) + np.linalg.norm(slots[None] - goals[:, None], axis=-1)
    rows, cols = linear_sum_assignment(length)
    via = slots[cols[np.argsort(rows)]]
    T = arrival_time(np.stack([starts, via, goals], axis=1))
    vehicles = [{"id": f"uav{i + 1:04d}", "start": starts[i], "via": [via[i]], "goal": goals[i]} for i in range(n)]
    return _mission(f"paper-like-{n}uav", T, np.full(3, side), vehicles, 1)  # mission files take seeds <= 1e9


def swap_mission(n: int, arc: float = SWAP_ARC) -> Mission:
    """``n`` vehicles evenly on a circle (``arc`` m apart along it) at 10 m altitude, each flying
    to the antipodal point; arrival time the paper's rule (1.5 x the fastest straight flight)."""
    radius = arc * n / (2.0 * math.pi)
    c = radius + 3.0
    ang = 2.0 * math.pi * np.arange(n) / n
    start = np.stack([c + radius * np.cos(ang), c + radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    goal = np.stack([c - radius * np.cos(ang), c - radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    T = arrival_time(np.stack([start, goal], axis=1))
    vehicles = [{"id": f"uav{i + 1:04d}", "start": start[i], "goal": goal[i]} for i in range(n)]
    return _mission(f"swap-{n}uav", T, np.array([2.0 * c, 2.0 * c, 30.0]), vehicles, 1)


def swap_dense_mission(n: int) -> Mission:
    """The previous swap family: 3.5 m apart on the arc, radius at least 12 m, T = 2.5 radius (s)."""
    radius = max(12.0, 3.5 * n / (2.0 * math.pi))
    c = radius + 3.0
    ang = 2.0 * math.pi * np.arange(n) / n
    start = np.stack([c + radius * np.cos(ang), c + radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    goal = np.stack([c - radius * np.cos(ang), c - radius * np.sin(ang), np.full(n, 10.0)], axis=1)
    vehicles = [{"id": f"uav{i + 1:03d}", "start": start[i], "goal": goal[i]} for i in range(n)]
    return _mission(f"swap-{n}uav", float(math.ceil(2.5 * radius)), np.array([2.0 * c, 2.0 * c, 30.0]), vehicles, 1)


FAMILIES = {"paper-like": paper_like_mission, "swap": swap_mission, "paper": paper_mission, "swap-3.5": swap_dense_mission}


@dataclass
class Run:
    """One process: wall and CPU time (s), peak RSS (MB), exit code (None: killed at the
    timeout), load average, the plan document (or None)."""

    wall: float
    cpu: float
    rss_mb: float
    code: int | None
    load: float
    plan: dict[str, Any] | None


def run_process(args: list[str], tree: Path, plan_path: Path | None, timeout: float | None = None) -> Run:
    """Run ``python -m gcs_tau ARGS`` in ``tree`` (``-m`` puts the working directory first on
    the path, so it must be the tree); wait4 gives CPU and RSS; killed after ``timeout`` s."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    load = os.getloadavg()[0]
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "gcs_tau", *args], env=env, cwd=tree,
                                stdout=subprocess.DEVNULL, stderr=err)
        deadline = math.inf if timeout is None else t0 + timeout
        killed = False
        while True:  # wait4 (not Popen.wait) so that the child's CPU time and peak RSS come back
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline and not killed:
                proc.kill()
                killed = True
            time.sleep(0.05)
        wall = time.perf_counter() - t0
        proc.returncode = code = None if killed else os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode(errors="replace")
    plan = None
    if plan_path is not None and plan_path.exists():
        plan = json.loads(plan_path.read_text())
    elif code not in (0, 1):
        print(text[-4000:], file=sys.stderr)
    return Run(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, code, load, plan)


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
        m = re.fullmatch(r"([\w.-]+)\s+N\s*=\s*(\d+)", cells[0])
        if m and len(cells) > 1:
            before = re.match(r"[\d.]+", cells[1])
            if before:
                out[(m.group(1), int(m.group(2)))] = float(before.group(0))
    return out


@dataclass
class Figures:
    """What a plan document says: stage, solved, iterations and conflicts left per stage,
    planner and verification seconds (``--timings``), total length m, verified min separation m."""

    stage: str = "-"
    solved: str = "-"
    iterations: str = "-"
    conflicts: str = "-"
    planner_s: float = math.nan
    verify_s: float = math.nan
    length: float = math.nan
    separation: float = math.nan


def summarise(plan: dict[str, Any] | None) -> Figures:
    """The :class:`Figures` of a plan document (defaults when there is none)."""
    if plan is None:
        return Figures()
    m = plan["metrics"]
    sep = (m.get("min_separation") or {}).get("value")
    wall = m.get("wall_time_s", {})
    return Figures(
        plan["stage"],
        "yes" if plan["solved"] else "NO",
        ",".join(f"{k}:{v}" for k, v in m.get("iterations", {}).items()),
        ",".join(f"{k}:{v}" for k, v in m.get("stage_conflicts", {}).items()),
        float(wall.get("total", math.nan)),
        float(wall.get("verify", math.nan)),
        float(sum(m.get("length", {}).values())),
        float(sep) if sep is not None else math.nan,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--family", nargs="+", choices=list(FAMILIES), default=["paper-like", "swap"])
    ap.add_argument("--n", type=int, nargs="+", default=[10, 50, 100], help="fleet sizes (up to 1000 and more)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per mission below N = 200 (median wall time)")
    ap.add_argument("--timeout", type=float, default=None, help="s: kill a planning that runs longer")
    ap.add_argument("--tree", type=Path, default=ROOT, help="source tree to run (default: this one)")
    ap.add_argument("--out", type=Path, default=None, help="keep the missions and plan files here")
    ap.add_argument("--help-time", action="store_true", help="also time gcs-tau --help")
    args = ap.parse_args()
    previous = previous_figures()
    work = Path(tempfile.mkdtemp(prefix="bench-plan-")) if args.out is None else args.out
    work.mkdir(parents=True, exist_ok=True)
    print(f"tree {args.tree}; {os.cpu_count()} cores; load at start {os.getloadavg()[0]:.2f}; files in {work}", flush=True)
    if args.help_time:
        runs = [run_process(["--help"], args.tree, None) for _ in range(max(args.repeats, 3))]
        walls = [r.wall for r in runs]
        print(
            f"--help: median {statistics.median(walls):.3f} s, min {min(walls):.3f} s, "
            f"cpu {statistics.median([r.cpu for r in runs]):.3f} s, load {runs[0].load:.2f}",
            flush=True,
        )
    print(
        f"{'mission':<17} {'wall s':>7} {'cpu s':>7} {'plan s':>7} {'verif s':>7} {'RSS MB':>7} {'load':>5} "
        f"{'stage':<7} {'solved':<6} {'check':<5} {'check s':>7} {'length m':>9} {'min sep':>7} {'ratio':>6}  "
        "iterations; conflicts after each stage",
        flush=True,
    )
    for family in args.family:
        for n in args.n:
            mission = FAMILIES[family](n)
            mpath = work / f"{family}-{n}.yaml"
            mpath.write_text(yaml.safe_dump(mission_to_dict(mission), sort_keys=False))
            runs = []
            for r in range(1 if n >= 200 else args.repeats):
                ppath = work / f"{family}-{n}-run{r}.json"
                ppath.unlink(missing_ok=True)
                cmd = ["plan", str(mpath), "-o", str(ppath), "--timings", "-q", "--allow-unsolved"]
                runs.append(run_process(cmd, args.tree, ppath, args.timeout))
            # independent verification: gcs-tau check, a fresh process, from the file alone
            check = run_process(["check", str(ppath), "--mission", str(mpath)], args.tree, None) if ppath.exists() else None
            verified = "-" if check is None else ("yes" if check.code == 0 else "NO")
            walls = [x.wall for x in runs]
            med = statistics.median(walls)
            f = summarise(runs[-1].plan)
            if runs[-1].code is None:
                f.stage = "killed"
            before = previous.get((family, n))
            print(
                f"{family + ' N=' + str(n):<17} {med:>7.1f} {statistics.median([x.cpu for x in runs]):>7.1f} "
                f"{f.planner_s:>7.1f} {f.verify_s:>7.1f} {max(x.rss_mb for x in runs):>7.0f} "
                f"{statistics.median([x.load for x in runs]):>5.2f} {f.stage:<7} {f.solved:<6} {verified:<5} "
                f"{check.wall if check else math.nan:>7.1f} {f.length:>9.1f} {f.separation:>7.3f} "
                f"{(f'{med / before:6.2f}' if before else '     -')}  {f.iterations}; {f.conflicts}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
