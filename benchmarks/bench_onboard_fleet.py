"""Benchmark: a big simulated fleet plays the paper-like mission on board over one simulated radio (issue 30).

Generates the paper-like mission of ``--n`` vehicles (``benchmarks/bench_plan.py``, issue 27: start -> one
slot on the 4 m grid around a middle point -> goal, common arrival, the same density, slots and goals) with its
starts near the ground, as in ``missions/paper-5uav.yaml`` (2-4 m up, 3 m apart horizontally: each vehicle takes
off straight up below its start, and issue 27's starts anywhere in the cube put some vehicles' climbs through
others' starts) and an origin, plans it (``gcs-tau plan``), then flies it
``gcs-tau fly PLAN --sim --sim-shared-port --sim-radio BAUD --playback onboard --yes`` (every vehicle on one UDP
port behind one half-duplex radio) and prints the flight's figures: status, the player and legs upload per
vehicle and in all, the link's bytes up and down during the mission, the start spread (the players' ``start_ms``
on the simulator's one clock, and as the ground station measured it), the arrival spread, tracking RMS and max,
the radio's queue delay and drops. Not a suite test (50 vehicles at ``--speedup 2``: ~6 min wall, ~3 min with
``--player-installed``).

    .venv/bin/python benchmarks/bench_onboard_fleet.py [--n 50] [--baud 57600] [--speedup 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.optimize import linear_sum_assignment

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import PAPER_LIKE_FLEET, PAPER_LIKE_SEED, PAPER_LIKE_SIDE, _far_points, _mission, grid_slots

from gcs_tau.cli import main
from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_to_dict
from gcs_tau.flight.log import read_events, read_summary
from gcs_tau.study.scenario import SCENARIO, arrival_time, case_rng

ORIGIN = {"lat": 47.397742, "lon": 8.545594, "alt": 488.0}
"""The paper-5uav mission's origin (the generator gives none: a mission without one cannot be flown)."""


START_ALTITUDE = (2.0, 4.0)
"""m: the starts' heights (paper-5uav's 2-4 m)."""
SLOWER = 1.5
"""The arrival time this many times the family's (1.5 x the slowest straight flight): at the family's own pace the
simulated ArduCopter lags its plan by up to 0.42 m where the fastest legs brake into their goals (measured on the
simulator's true track, on board, no link involved), beyond the mission's 0.25 m tracking tolerance."""


def ground_starts(rng: np.random.Generator, n: int, side: float, spacing: float) -> np.ndarray:
    """``n`` starts ``spacing`` m apart horizontally in the cube's footprint, :data:`START_ALTITUDE` up (rejection)."""
    lo, hi = SCENARIO.paz_radius, side - SCENARIO.paz_radius
    out: list[np.ndarray] = []
    while len(out) < n:
        p = rng.uniform(lo, hi, size=2)
        if not out or float(np.min(np.sum((np.asarray(out) - p) ** 2, axis=1))) >= spacing * spacing:
            out.append(p)
    return np.column_stack([np.asarray(out), rng.uniform(*START_ALTITUDE, size=n)])


def flyable_paper_like_mission(n: int) -> Mission:
    """``bench_plan.paper_like_mission`` with its starts near the ground (see the module doc)."""
    side = PAPER_LIKE_SIDE * (n / PAPER_LIKE_FLEET) ** (1.0 / 3.0)
    rng = case_rng(PAPER_LIKE_SEED, n, 0)
    offsets = grid_slots(n)
    reach = float(np.abs(offsets).max()) + SCENARIO.paz_radius
    middle = rng.uniform(reach, side - reach, size=3)
    middle[2] = max(middle[2], START_ALTITUDE[1] + SCENARIO.spacing + reach)  # the slots above the starts
    slots = middle + offsets
    starts = ground_starts(rng, n, side, SCENARIO.spacing)
    lo, hi = SCENARIO.paz_radius, side - SCENARIO.paz_radius
    goals = _far_points(rng, np.concatenate([slots, starts]), n, lo, hi, SCENARIO.spacing)
    length = np.linalg.norm(starts[:, None] - slots[None], axis=-1) + np.linalg.norm(slots[None] - goals[:, None], axis=-1)
    rows, cols = linear_sum_assignment(length)
    via = slots[cols[np.argsort(rows)]]
    T = math.ceil(SLOWER * arrival_time(np.stack([starts, via, goals], axis=1)))
    vehicles = [{"id": f"uav{i + 1:04d}", "start": starts[i], "via": [via[i]], "goal": goals[i]} for i in range(n)]
    return _mission(f"paper-like-{n}uav-ground", T, np.full(3, side), vehicles, 1)


def write_mission(n: int, path: Path) -> Path:
    """:func:`flyable_paper_like_mission` of ``n`` vehicles, with :data:`ORIGIN`, as YAML at ``path``."""
    d = mission_to_dict(flyable_paper_like_mission(n))
    d["origin"] = dict(ORIGIN)
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path


def figures(log: Path) -> dict[str, Any]:
    """The benchmark's figures from one flight's log folder."""
    s = read_summary(log)
    events = read_events(log)
    ob = (s.get("onboard") or {}).get("vehicles") or {}
    ups = [v["upload_s"] for v in ob.values()]
    t_checks = next((e["t"] for e in events if e["event"] == "checks passed"), None)
    t_ready = [e["t"] for e in events if e["event"] == "onboard ready"]
    starts = [v["start_ms"] for v in ob.values() if v.get("start_ms") is not None]
    vehicles = s.get("vehicles") or {}
    rms = [v["rms_tracking_error"] for v in vehicles.values() if v.get("rms_tracking_error") is not None]
    peak = [v["peak_tracking_error"] for v in vehicles.values() if v.get("peak_tracking_error") is not None]
    (link,) = (s.get("links") or {"-": {}}).values()
    radio = next(iter(((s.get("sim") or {}).get("radio") or {}).values()), {})
    mission = link.get("mission") or {}
    return {
        "status": s["status"], "reason": s.get("reason"), "vehicles": len(vehicles),
        "upload_s_per_vehicle": {"mean": round(statistics.mean(ups), 2), "min": round(min(ups), 2), "max": round(max(ups), 2)} if ups else None,
        "upload_total_s": round(max(t_ready) - t_checks, 1) if t_ready and t_checks is not None else None,
        "upload_bytes_per_vehicle": max((v["upload_bytes"] for v in ob.values()), default=None),
        "upload_requests": sum(v["upload_requests"] for v in ob.values()),
        "upload_retries": sum(v.get("upload_retries", 0) for v in ob.values()),
        "players_kept": sum(1 for v in ob.values() if v.get("player_kept")),
        "mission_link_Bps": {"up": mission.get("up_Bps"), "down": mission.get("down_Bps")},
        "mission_link_s": mission.get("seconds"),
        "start_ms_spread": max(starts) - min(starts) if starts else None,
        "start_spread_ms_measured": (s.get("onboard") or {}).get("start_spread_ms"),
        "start_lead_s": min((v["start_lead_s"] for v in ob.values() if v.get("start_lead_s") is not None), default=None),
        "arrival_spread_s": s.get("arrival_spread"),
        "tracking_rms_m": {"min": min(rms), "max": max(rms), "mean": round(statistics.mean(rms), 4)} if rms else None,
        "tracking_max_m": max(peak) if peak else None,
        "tracking_limit_m": s.get("tracking_limit"),
        "radio": {"peak_queue_s": radio.get("peak_queue_s"),
                  "dropped_up_down": [radio.get("up", {}).get("dropped"), radio.get("down", {}).get("dropped")],
                  "bytes_up_down": [radio.get("up", {}).get("bytes"), radio.get("down", {}).get("bytes")],
                  "queue_p99_up_down_s": [radio.get("up", {}).get("queue_p99_s"), radio.get("down", {}).get("queue_p99_s")],
                  "busy": radio.get("busy")} if radio else None,
    }


def fly_installed(plan_path: Path, baud: int, speedup: float, log: Path) -> None:
    """The same flight (default options) with the player already on every simulated vehicle."""
    from dataclasses import replace

    from gcs_tau.flight.console import Console
    from gcs_tau.flight.options import FlyOptions
    from gcs_tau.flight.simflight import fly_sim
    from gcs_tau.planning.flyable import prepare_plan
    from gcs_tau.sim import spawns_for_plan

    plan, text, verdict = prepare_plan(plan_path)
    spawns = [replace(s, player_installed=True) for s in spawns_for_plan(plan)]
    fly_sim(plan, FlyOptions(speedup=speedup, playback="onboard"), log, plan_text=text, verdict=verdict, spawns=spawns,
            sim_shared_port=True, sim_config={"radio_baud": baud}, console=Console())


def run() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--baud", type=int, default=57600)
    p.add_argument("--speedup", type=float, default=2.0)
    p.add_argument("--plan", type=Path, help="fly this plan (of the same mission) instead of planning it")
    p.add_argument("--keep", type=Path, help="keep the mission, plan and flight log here")
    p.add_argument("--fly-args", default="", help="more fly options, one string")
    p.add_argument("--player-installed", action="store_true",
                   help="every simulated vehicle has the player already (an SD card of an earlier flight): only the legs go up")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-onboard-fleet-") as tmp:
        out = args.keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        plan = args.plan
        if plan is None:
            mission = write_mission(args.n, out / f"paper-like-{args.n}.yaml")
            plan = out / f"paper-like-{args.n}.plan.json"
            t0 = time.monotonic()
            code = main(["plan", str(mission), "-o", str(plan), "-q"])
            print(f"planned in {time.monotonic() - t0:.1f} s (exit {code})", flush=True)
        log = out / "flight"
        t0 = time.monotonic()
        if args.player_installed:
            fly_installed(plan, args.baud, args.speedup, log)
        else:
            main(["fly", str(plan), "--sim", "--sim-shared-port", "--sim-radio", str(args.baud), "--playback", "onboard",
                  "--speedup", f"{args.speedup:g}", *args.fly_args.split(), "--yes", "--log", str(log)])
        wall = time.monotonic() - t0
        fig = {"n": args.n, "baud": args.baud, "speedup": args.speedup, "fly_wall_s": round(wall, 1), **figures(log),
               "load_average": [round(x, 1) for x in os.getloadavg()]}
        print(json.dumps(fig, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(run())
