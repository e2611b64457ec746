"""The built-in simulator against the real flight stacks: the same missions on ArduCopter 4.6 SITL,
PX4 1.15 SIH and the simulator's ArduPilot and PX4 personalities, side by side.

For each stack and its simulated personality it measures, on three vehicles standing on the ring
of the real-stack tests (``gcs_tau/sitl/ring.py``):

- the boot-to-ready sequence (s from start: HEARTBEAT, 3D GPS fix, EKF origin, LOCAL_POSITION_NED,
  GLOBAL_POSITION_INT, pre-arm checks passing), probed from the start as a ground station sees it;
- the climb (s from NAV_TAKEOFF to within 1 m of the 3 m start altitude);
- the hold floor (RMS error holding the start for ``--hold`` s before the synchronised start);
- a crossing (each vehicle to the antipode of its ring position, 16 m, 20 s, vmax 4, amax 2):
  RMS and max tracking error, time lag (:func:`gcs_tau.flight.summary.time_lag`, the summary's arrival time error), error at the
  arrival time;

and prints one table: the real stack's figure, the simulator's (each a mean with its standard
error), their ratio and their difference in combined standard errors (z). Each real fleet flies
the crossing ``--repeats`` times (default 3) back and forth from where it landed, and so do
:data:`SIM_REPEATS` simulated fleets, each from its own power-on (PX4 SIH's estimate wanders
most in the first flight after it), and a figure is the mean over every vehicle of every flight
(crossing max: the mean over the flights of each flight's largest): PX4 SIH's estimate wanders
0.3-0.5 m with a correlation time of seconds, so one flight of three vehicles is a sample too small
to compare within 1.5x. Between two flights the real fleet is landed and settled as before every
real-stack test (:meth:`gcs_tau.sitl.fleet.RealFleet.settle`: a vehicle that cannot fly by itself is
power-cycled where it lies; each such power-cycle is printed). ``--px4-profile`` also flies PX4
after ``gcs-tau tune --profile px4-sih`` (and writes PX4's defaults back).

    .venv/bin/python benchmarks/bench_sim_vs_real.py            # ~13 min: boots 6 real stacks, 6 real and 18 simulated crossings
    .venv/bin/python benchmarks/bench_sim_vs_real.py --json run1.json --px4-profile --repeats 5   # ~19 min
    .venv/bin/python benchmarks/bench_sim_vs_real.py --pool run1.json run2.json                   # the table of both runs
    .venv/bin/python benchmarks/bench_sim_vs_real.py --real run1.json run2.json --repeats 15      # only the simulator flies

One run's figures are a small sample: PX4 SIH's time lag varies by 0.11 s from one
vehicle-flight to the next, so one run of 15 gives it to +-0.03 s, on a figure of ~0.05 s.
``--json`` keeps every figure with the commit they are of; ``--pool`` tables several runs of one
``gcs_tau/``; ``--real`` flies only the simulator against the real figures of saved runs (they
do not depend on the simulator), for calibrating it.

The stacks come from ``$GCS_TAU_SITL_DIR`` or ``../shared/sitl`` (``gcs_tau.sitl.stacks``). The
simulator runs at ``--speedup`` (default 4); every figure is in vehicle seconds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs_tau.core import geo
from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.flight.figures import climb_times, hold_error
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import fly
from gcs_tau.flight.log import read_events, read_summary, read_track
from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.planning.flyable import prepare_plan
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sim import SimFleet, VehicleSpawn
from gcs_tau.sitl.fleet import RealFleet, recover, stack_starved
from gcs_tau.sitl.ring import AC_TOLERANCE, ORIGIN, PX4_SIH_DRAG, PX4_TOLERANCE, crossing_mission, ring_mission, ring_point, start_ring
from gcs_tau.sitl.stacks import StackFleet, StackKind, missing_reason, sitl_dir

ROOT = Path(__file__).resolve().parent.parent
STACKS_DIR = sitl_dir(ROOT)
STACKS_MISSING = missing_reason(STACKS_DIR)

M = mavlink
LAYOUTS = {
    "arducopter": [("ac1", 0.0), ("ac2", 120.0), ("ac3", 240.0)],
    "px4": [("px1", 60.0), ("px2", 180.0), ("px3", 300.0)],
}
PERSONALITY = {"arducopter": "ardupilot", "px4": "px4"}
STACK_KIND: dict[str, StackKind] = {"arducopter": "arducopter", "px4": "px4"}
BOOT_ITEMS = ("heartbeat", "gps_fix", "origin", "local", "global", "armable")
SIM_REPEATS = 3
"""Simulated fleets per real one, each flying as many crossings from its power-on as the real fleet
(it is cheap: speedup 4), so that the table's noise is mostly the real stacks'."""


# --------------------------------------------------------------------------- boot sequence


def probe_boot(url: str, started: float, speedup: float, timeout: float, out: dict[str, float]) -> None:
    """Record into ``out`` the vehicle seconds from ``started`` (monotonic) to each of :data:`BOOT_ITEMS`."""
    conn = mavutil.mavlink_connection(url, source_system=250, source_component=190, autoreconnect=False)
    try:
        last_hb = 0.0
        requested = False
        deadline = started + timeout
        while time.monotonic() < deadline and len(out) < len(BOOT_ITEMS):
            now = time.monotonic()
            if now - last_hb >= 1.0:
                last_hb = now
                conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = conn.recv_match(blocking=True, timeout=0.1)
            if m is None:
                continue
            t = (time.monotonic() - started) * speedup
            kind = m.get_type()
            if kind == "HEARTBEAT" and m.type != M.MAV_TYPE_GCS:
                out.setdefault("heartbeat", t)
                if not requested:
                    requested = True
                    for mid in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_SYS_STATUS):
                        conn.mav.command_long_send(m.get_srcSystem(), 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 2e5, 0, 0, 0, 0, 0)
            elif kind == "GPS_RAW_INT" and m.fix_type >= 3:
                out.setdefault("gps_fix", t)
            elif kind == "GPS_GLOBAL_ORIGIN":
                out.setdefault("origin", t)
            elif kind == "LOCAL_POSITION_NED":
                out.setdefault("local", t)
            elif kind == "GLOBAL_POSITION_INT" and (m.lat != 0 or m.lon != 0):
                out.setdefault("global", t)
            elif kind == "SYS_STATUS" and m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK:
                out.setdefault("armable", t)
            if "origin" not in out and "heartbeat" in out and int(t) % 2 == 0:
                conn.mav.command_long_send(m.get_srcSystem(), 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                                           0, 0, 0, 0, 0, 0)
    finally:
        conn.close()


def boot_all(urls: dict[str, str], started: dict[str, float], speedup: float, timeout: float) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {v: {} for v in urls}
    threads = [threading.Thread(target=probe_boot, args=(urls[v], started[v], speedup, timeout, out[v])) for v in urls]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout + 30)
    return out


# --------------------------------------------------------------------------- flights


def mission_for(kind: str, folder: Path, tolerance: float) -> Path:
    """The crossing of the fleet of ``kind`` standing at its nominal ring positions."""
    return crossing_mission(folder / f"{kind}.yaml", f"bench-{kind}", [(vid, ring_point(a)) for vid, a in LAYOUTS[kind]],
                            tolerance=tolerance)


def ground_geodetic(p: np.ndarray) -> tuple[float, float, float]:
    lat, lon, _ = geo.local_to_geodetic(np.asarray(p, float)[None, :], ORIGIN, "enu")
    return float(lat[0]), float(lon[0]), ORIGIN[2]


def figures(log: Path, hold: float, speedup: float = 1.0) -> dict[str, Any]:
    """Per vehicle: RMS/max tracking error and error at arrival (m), hold floor (m), time lag (the
    summary's arrival time error) and climb (vehicle s: the events' wall seconds times ``speedup``)."""
    s = read_summary(log)
    plan = load_plan(log / "plan.json")
    climbs = climb_times(read_events(log))
    per = {}
    for vid, v in s["vehicles"].items():  # a vehicle that never held its start (refused before take-off) has no hold floor
        track = log / "track" / f"{vid}.csv"
        held = vid in climbs and track.exists()
        per[vid] = {"rms": v.get("rms_tracking_error"), "max": v.get("peak_tracking_error"), "end": v.get("position_error_at_arrival"),
                    "hold": hold_error(read_track(track), plan.trajectories[vid], -hold) if held else None,
                    "lag": v.get("arrival_time_error"), "climb": None if climbs.get(vid) is None else climbs[vid] * speedup}
    return {"status": s["status"], "reason": s["reason"], "vehicles": per}


def fly_real(mission: Path, fleet: RealFleet, log: Path, hold: float) -> dict[str, Any]:
    plan, text, verdict = prepare_plan(mission)
    entries = {v.id: FleetEntry(v.id, v.stack.connection, drag=PX4_SIH_DRAG if v.stack.spawn.kind == "px4" else 0.0)
               for v in fleet.vehicles}  # the opt-in drag feed-forward of PX4 SIH, as the real-stack tests fly it
    fly(plan, entries, FlyOptions(start_delay=hold, end_action="land"), log, plan_text=text, verdict=verdict)
    return figures(log, hold)


def fly_real_repeated(kind: str, fleet: RealFleet, work: Path, tolerance: float, hold: float, repeats: int) -> list[dict[str, Any]]:
    """``repeats`` crossings of the real fleet of ``kind``: the first from the ring, each next one from
    where the vehicles landed (back across). A flight that failed because a stack failed by itself
    (:func:`gcs_tau.sitl.fleet.stack_starved`) is flown once more after that vehicle's power-cycle
    (:func:`gcs_tau.sitl.fleet.recover`), as the real-stack tests do, and only the second one counts."""
    flights = []
    for k in range(repeats):
        if k == 0:
            mission = mission_for(kind, work, tolerance)
        else:
            mission = mission_from_here(kind, fleet, work / f"{kind}-{k}.yaml", tolerance)
        log = work / f"real-{kind}-{k}"
        flight = fly_real(mission, fleet, log, hold)
        starved = stack_starved(log) if flight["status"] != "completed" else None
        if starved is not None:
            print(f"real {kind}, flight {k + 1}/{repeats}: {flight['status']}, {starved}: flown again after "
                  f"{'; '.join(recover(fleet, fleet.vehicles, starved)) or 'settling'}", flush=True)
            mission = ring_mission(work / f"{kind}-{k}-again.yaml", f"bench-{kind}", fleet.vehicles, tolerance=tolerance)
            flight = fly_real(mission, fleet, work / f"real-{kind}-{k}-again", hold)
        flights.append(flight)
        print(f"real {kind}, flight {k + 1}/{repeats}: {flights[-1]['status']}", flush=True)
    return flights


def fly_simulated_repeated(kind: str, work: Path, tolerance: float, hold: float, speedup: float, repeats: int) -> list[dict[str, Any]]:
    """:data:`SIM_REPEATS` calibrated simulated fleets of ``kind`` (seeds 0, 1, ...), each flying
    ``repeats`` crossings as the real one does: the first from the ring after power-on, each next
    one from where the vehicles landed (the last position of each in the flight log before). A
    fleet per real one's power-on: PX4 SIH's estimate wanders most in the first flight after it,
    and a simulated battery lasts ~18 crossings (then ``fly`` refuses it, as it would a real one)."""
    ap = PERSONALITY[kind]
    spawns = [VehicleSpawn(vid, k + 1, *ground_geodetic(ring_point(a)), ap) for k, (vid, a) in enumerate(LAYOUTS[kind])]
    flights, from_ring = [], mission_for(kind, work, tolerance)
    for seed in range(SIM_REPEATS):
        with SimFleet(spawns, speedup=speedup, calibrated=True, seed=seed, record_dir=str(work / f"sim-{kind}-truth-{seed}")) as fleet:
            entries = {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in fleet.vehicles}
            mission, last = from_ring, None
            for k in range(repeats):
                if last is not None:
                    landed = [read_track(last / "track" / f"{vid}.csv").pos[-1] for vid, _ in LAYOUTS[kind]]
                    mission = crossing_mission(work / f"sim-{kind}-{seed}-{k}.yaml", f"bench-{kind}",
                                               [(vid, np.array([p[0], p[1], 0.0])) for (vid, _), p in zip(LAYOUTS[kind], landed, strict=True)],
                                               tolerance=tolerance)
                plan, text, verdict = prepare_plan(mission)
                last = work / f"sim-{kind}-{seed}-{k}"
                fly(plan, entries, FlyOptions(speedup=speedup, start_delay=hold, end_action="land"), last,
                    plan_text=text, verdict=verdict, follow_vehicle_clock=True)
                flights.append(figures(last, hold, speedup))
                print(f"sim {kind}, fleet {seed + 1}/{SIM_REPEATS}, flight {k + 1}/{repeats}: {flights[-1]['status']}", flush=True)
    return flights


def mission_from_here(kind: str, fleet: RealFleet, path: Path, tolerance: float) -> Path:
    """Land the real fleet of ``kind`` and write the crossing from where it stands. As before every
    real-stack test, a vehicle that cannot fly the next crossing by itself is power-cycled where it
    lies (:meth:`gcs_tau.sitl.fleet.RealFleet.settle`: its process exited, it stays in flight termination,
    or, PX4 SIH, its simulated sensors stopped, seen once after a landing), and one standing inside
    another's PAZ on its ring point (:meth:`gcs_tau.sitl.fleet.RealFleet.spread_out`)."""
    for why in fleet.ready():  # spread out: a flight flown again from mid-way can leave two vehicles inside each other's PAZ
        print(f"power-cycled: {why}", flush=True)
    return ring_mission(path, f"bench-{kind}", fleet.vehicles, tolerance=tolerance)


# --------------------------------------------------------------------------- table


Stat = tuple[float | None, float | None]
"""A figure: its mean and the standard error of that mean (None with fewer than two values)."""


def stat(values: list[float | None]) -> Stat:
    vals = [v for v in values if v is not None]
    if not vals:
        return None, None
    return float(np.mean(vals)), (float(np.std(vals, ddof=1) / np.sqrt(len(vals))) if len(vals) > 1 else None)


def summarise(boots: list[dict[str, float]], flights: list[dict[str, Any]]) -> dict[str, Stat]:
    """The table's figures: boot steps averaged over the vehicles' boots (the simulated ones are
    fixed), flight figures over every vehicle of every flight, the crossing max over the flights'
    largest, each of these with its standard error; ``vehicle-flights``: how many they are."""
    out: dict[str, Stat] = {f"boot: {k}": (stat([b.get(k) for b in boots])[0], None) for k in BOOT_ITEMS}
    per = [v for f in flights for v in f["vehicles"].values()]
    out["vehicle-flights"] = (float(len(per)), None)
    for key, label in (("climb", "climb to 3 m (s)"), ("hold", "hold floor RMS (m)"), ("rms", "crossing RMS (m)"),
                       ("lag", "time lag (s)"), ("end", "error at arrival (m)")):
        out[label] = stat([v[key] for v in per])
    out["crossing max (m)"] = stat([max((v["max"] for v in f["vehicles"].values() if v["max"] is not None), default=None)
                                    for f in flights])
    moving, hold = out["crossing RMS (m)"][0], out["hold floor RMS (m)"][0]
    out["moving RMS / hold floor"] = (moving / hold if moving and hold else None, None)
    return out


def table(results: dict[str, dict[str, dict[str, Stat]]]) -> str:
    """Markdown: per stack the real figure, the simulator's (mean +- standard error), and
    ``ratio (z)``: simulator / real, and their difference in combined standard errors."""
    rows = list(next(iter(next(iter(results.values())).values())))
    head = "| figure | ArduCopter SITL | sim ardupilot | ratio (z) | PX4 SIH | sim px4 | ratio (z) |"
    lines = [head, "|---|---|---|---|---|---|---|"]

    def cell(x: Stat) -> str:
        m, se = x
        return "-" if m is None else f"{m:.2f}" + ("" if se is None else f" ± {se:.2f}")

    for r in rows:
        cells = [r]
        for kind in ("arducopter", "px4"):
            real, sim = results[kind]["real"].get(r, (None, None)), results[kind]["sim"].get(r, (None, None))
            if r == "vehicle-flights":
                cells += [f"{real[0]:.0f}", f"{sim[0]:.0f}", ""]
                continue
            ratio = "-"
            if real[0] and sim[0] is not None and abs(real[0]) > 1e-9:
                ratio = f"{sim[0] / real[0]:.2f}"
                if real[1] is not None and sim[1] is not None and (real[1] > 0 or sim[1] > 0):
                    ratio += f" ({abs(sim[0] - real[0]) / float(np.hypot(real[1], sim[1])):.1f})"
            cells += [cell(real), cell(sim), ratio]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tabulate(real: list[dict[str, Any]], sim: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Stat]]]:
    """The table's figures (:func:`summarise`): the real columns of the runs ``real``, the simulated
    ones of the runs ``sim`` (raw figures, ``--json``'s ``raw``; a run flown with ``--real`` has no
    real figures of its own), every vehicle-flight and boot of them pooled."""
    results: dict[str, dict[str, dict[str, Stat]]] = {kind: {} for kind in LAYOUTS}
    for side, raws in (("real", real), ("sim", sim)):
        boots = [r.get(f"{side}_boot", {}) for r in raws]
        for kind, layout in LAYOUTS.items():
            results[kind][side] = summarise([b[v] for b in boots for v, _ in layout if v in b],
                                            [f for r in raws for f in r.get(f"{side}_{kind}", [])])
    return results


def commit() -> str:
    """The code the figures are of: ``git describe --always --dirty`` of this checkout ("unknown" without git)."""
    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True, timeout=10)
    except OSError:
        return "unknown"
    return done.stdout.strip() or "unknown"


def saved(paths: list[str]) -> list[tuple[str, dict[str, Any]]]:
    """``(commit, raw figures)`` of each run saved in ``paths`` (``--json``); exit 2 naming a file
    that is not one."""
    runs = []
    for path in paths:
        try:
            data = json.loads(Path(path).read_text())
            runs.append((str(data.get("commit", "unknown")), data["raw"]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"{path}: not a run saved by --json ({exc})", file=sys.stderr)
            raise SystemExit(2) from None
    return runs


def pooled(paths: list[str]) -> list[dict[str, Any]]:
    """The raw figures of the runs saved in ``paths`` (``--json``), which must be of one ``gcs_tau/``
    (the simulator and ``fly``; the commits may differ elsewhere, in tests or docs), each of a clean
    commit of this repository: pooling the simulator's figures of two versions of it would compare
    neither."""
    raws, trees = [], {}
    for path, (code, raw) in zip(paths, saved(paths), strict=True):
        raws.append(raw)
        done = subprocess.run(["git", "rev-parse", "--verify", "-q", f"{code}:gcs_tau"], cwd=ROOT, capture_output=True, text=True)
        trees[path] = (code, done.stdout.strip() if done.returncode == 0 and not code.endswith("-dirty") else None)
    if len({tree for _, tree in trees.values()}) != 1 or None in {tree for _, tree in trees.values()}:
        print("--pool: the runs are not of one gcs_tau/ of a clean commit of this repository: "
              + ", ".join(f"{p} {c}" for p, (c, _) in trees.items()), file=sys.stderr)
        raise SystemExit(2)
    print(f"pooled {len(raws)} runs of gcs_tau/ {next(iter(trees.values()))[1][:10]} (commits "
          f"{', '.join(sorted({c for c, _ in trees.values()}))})")
    return raws


def fly_real_stacks(work: Path, tolerance: dict[str, float], args: argparse.Namespace) -> dict[str, Any]:
    """Boot the real stacks (all six at once), probe their boot, fly each fleet's crossings, with
    ``--px4-profile`` one more PX4 flight after ``gcs-tau tune --profile px4-sih``: the raw figures."""
    raw: dict[str, Any] = {}
    with StackFleet(STACKS_DIR) as stacks:
        by_kind = {kind: start_ring(stacks, [(vid, STACK_KIND[kind], a) for vid, a in layout], hold=False) for kind, layout in LAYOUTS.items()}
        vehicles = [v for fleet in by_kind.values() for v in fleet.vehicles]
        raw["real_boot"] = boot_all({v.id: v.stack.connection for v in vehicles}, {v.id: v.stack.started for v in vehicles}, 1.0, 150.0)
        for kind in LAYOUTS:
            raw[f"real_{kind}"] = fly_real_repeated(kind, by_kind[kind], work, tolerance[kind], args.hold, args.repeats)
            print(f"real {kind}: {[f['status'] for f in raw[f'real_{kind}']]}", flush=True)
        if args.px4_profile:
            from gcs_tau.cli import main as cli

            back = mission_from_here("px4", by_kind["px4"], work / "px4-profile.yaml", PX4_TOLERANCE)
            con = by_kind["px4"].connect_args(drag=False)
            cli(["tune", "--profile", "px4-sih", *con])
            try:
                raw["real_px4_profile"] = fly_real(back, by_kind["px4"], work / "real-px4-profile", args.hold)
            finally:
                cli(["tune", "--profile", "px4-defaults", *con])
            print("real px4 with px4-sih:", json.dumps(summarise([], [raw["real_px4_profile"]])), flush=True)
    return raw


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hold", type=float, default=10.0, help="s held at the start before the synchronised start (the hold floor)")
    ap.add_argument("--speedup", type=float, default=4.0, help="the simulator's speedup")
    ap.add_argument("--repeats", type=int, default=3, help=f"crossings flown by each real fleet ({SIM_REPEATS}x as many by each simulated one)")
    ap.add_argument("--px4-profile", action="store_true", help="also fly PX4 after gcs-tau tune --profile px4-sih")
    ap.add_argument("--json", metavar="OUT", help="write every figure, and the commit they are of, to OUT")
    ap.add_argument("--pool", nargs="+", metavar="RUN", help="fly nothing: print the table of these runs (--json) of one gcs_tau/, pooled")
    ap.add_argument("--real", nargs="+", metavar="RUN", help="fly only the simulator: the real stacks' figures are those of these "
                    "runs (--json), pooled (they do not depend on the simulator; calibrating it, its side is what is flown again)")
    args = ap.parse_args()
    if args.pool:
        raws = pooled(args.pool)
        profiles = [r["real_px4_profile"] for r in raws if "real_px4_profile" in r]
        if profiles:
            print("real px4 with px4-sih:", json.dumps(summarise([], profiles)))
        print(table(tabulate(raws, raws)))
        return 0
    if STACKS_MISSING and not args.real:
        print(STACKS_MISSING, file=sys.stderr)
        return 2
    raw: dict[str, Any] = {}
    code = commit()
    work = Path(tempfile.mkdtemp(prefix="bench-sim-vs-real-"))
    tolerance = {"arducopter": AC_TOLERANCE, "px4": PX4_TOLERANCE}
    if args.real:
        runs = saved(args.real)
        real = [r for _, r in runs]
        raw["real_from"] = [c for c, _ in runs]
        print(f"real stacks: {len(runs)} saved runs, of {', '.join(raw['real_from'])}", flush=True)
    else:
        raw.update(fly_real_stacks(work, tolerance, args))
        real = [raw]
    # ---- the simulator: the same spawns, realistic boot, the same missions
    spawns = [VehicleSpawn(vid, 40 + 10 * (kind == "px4") + k, *ground_geodetic(ring_point(a)), PERSONALITY[kind])
              for kind, layout in LAYOUTS.items() for k, (vid, a) in enumerate(layout)]
    with SimFleet(spawns, speedup=args.speedup, calibrated=True) as fleet:
        t0 = time.monotonic()
        raw["sim_boot"] = boot_all({v.name: v.connection for v in fleet.vehicles}, {v.name: t0 for v in fleet.vehicles}, args.speedup, 150.0)
    for kind in LAYOUTS:
        raw[f"sim_{kind}"] = fly_simulated_repeated(kind, work, tolerance[kind], args.hold, args.speedup, args.repeats)
        print(f"sim {kind}: {[f['status'] for f in raw[f'sim_{kind}']]}", flush=True)
    results = tabulate(real, [raw])
    print()
    print(table(results))
    if args.json:
        atomic_write_text(args.json, json.dumps({"commit": code, "summary": results, "raw": raw}, indent=1, default=float))
    print(f"\nflight logs: {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
