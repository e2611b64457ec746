"""Flying the flyability study's cases (the I/O side): each case planned by each method and flown,
on the calibrated simulated fleet or on real ArduCopter 4.6 SITL; one flight log per (case, method).

- :func:`fly_sim_cases`: cases of ``bench paper`` (:func:`gcs_tau.study.flycases.sim_case`), each
  method's plan flown by a fresh calibrated simulated fleet (:class:`gcs_tau.sim.SimFleet`
  ``calibrated=True``: the real stacks' boot, estimate wander and drag) standing below its starts,
  at ``speedup``; the fleet's seed is the case's, the same for every method of a case.
- :func:`fly_real_cases`: the ring cases (:func:`gcs_tau.study.flycases.ring_case_mission`) on three
  ArduCopter 4.6 SITL vehicles of the real-stack tests' ring (:func:`gcs_tau.sitl.ring.start_ring`),
  in real time, case after case. Every plan is made from the case's nominal ring points, never from
  where the vehicles stand (:mod:`gcs_tau.study.ringplan`: the same plan files on every rerun); the
  fleet flies it from the side of the ring it stands on (the plan turned by 180 degrees on the
  antipodes), ``fly`` taking each vehicle from where it landed to its start. Each flight folder
  holds ``mission.yaml`` and ``plan.json`` (the nominal plan), ``plan-LOG.json`` (the one flown) and
  in ``done.json`` the nominal plan's ``plan_sha256`` and per attempt the side, the flown plan's
  hash and where the vehicles stood. The order of the methods turns by
  one every case (a method is not always first after a power-cycle). Before every flight the
  fleet is landed and settled (:meth:`gcs_tau.sitl.fleet.RealFleet.ready`: a vehicle whose battery
  is below 50 % is power-cycled). A flight that did not complete is flown once more; the second
  decides (both logs are kept).

Plans are made in a child process at ``nice`` :data:`PLAN_NICE` (the planner is the CPU-heavy part;
the ground station flying beside it keeps its priority). Finished flights are kept: rerunning
with the same ``out`` folder flies only what is missing (``done.json`` in each flight's folder).
The figures are computed from the logs afterwards (:mod:`gcs_tau.study.flown`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs_tau.core.fileio import atomic_write_text

if TYPE_CHECKING:
    from gcs_tau.study.ringplan import Side

PLAN_SEED_LIMIT = 10**9
"""A ``bench paper`` case's own PSO seed (up to 2^63) is taken modulo this for its flown plans: plan files
held seeds below it when R6 (``docs/study.md``) was flown, and the modulo keeps R6 remakeable."""
PLAN_NICE = 10
"""Niceness of the planning child process."""

SIM_LINK_TIMEOUT = 8.0
"""Vehicle s a simulated vehicle may be silent (``--link-timeout``; 2 s at speedup 4 is 0.5 wall s, which a
loaded machine's scheduler can stall the simulator for: that is not what is measured here)."""
SIM_ABORT_LIMIT = 2.0
"""m: the simulated flights' abort limit (``--max-tracking-error``): the study's missions keep a tracking
tolerance of 0.25 m, which the calibrated ArduCopter exceeds at speed (0.3 m); an abort would cut the
very error measured here. The real flights keep their missions' limit."""
REAL_ABORT_LIMIT = 1.5
"""m: the real flights' abort limit (``--max-tracking-error``), above the ring missions' 0.5 m tolerance, so that
a flight is not cut where it tracks worst (on a loaded machine ArduCopter SITL exceeded 0.5 m); whether a
vehicle-flight stayed within the mission's tolerance is a figure of its own (``within_tolerance``)."""
ATTITUDE_HZ = 10.0
"""Hz (vehicle time): ATTITUDE, VFR_HUD and ATTITUDE_TARGET in the study's flights (``FlyOptions.attitude_rate``), logged in their
``.tlog``s for the attitude and thrust figures (:mod:`gcs_tau.study.attitude`); GLOBAL_POSITION_INT's top rate."""
BOOT_TIMEOUT = 180.0
"""s: the longest wait for the fleet's first boot (a loaded machine boots ArduCopter SITL slowly)."""

Say = Callable[[str], None]


def _nice() -> None:
    os.nice(PLAN_NICE)


def _sim_plan_text(n_uav: int, index: int, seed: int, layout: str, method: str, iterations: int, particles: int,
                   back: bool) -> str:
    """Plan case ``index`` (flown ``back`` or not) with ``method`` as ``bench paper``'s whole-method job does (in the child)."""
    from gcs_tau.planning import planfile
    from gcs_tau.planning.planner import plan_mission
    from gcs_tau.study.flycases import sim_case
    from gcs_tau.study.job import Job, method_mission, planner_tuning

    job = Job("whole", method, n_uav, index, seed, iterations, particles, layout=layout)
    mission, strategy = method_mission(job, sim_case(n_uav, index, seed, layout, back=back))
    mission = replace(mission, planner=replace(mission.planner, seed=mission.planner.seed % PLAN_SEED_LIMIT))
    plan = plan_mission(mission, strategy=strategy, iterations=iterations, particles=particles, tuning=planner_tuning(job))
    if not plan.solved:
        return f"UNSOLVED: stage {plan.stage}, {plan.metrics.get('conflicts_left')} conflicting pair(s) left"
    return planfile.plan_text(plan)


def _done(folder: Path) -> dict[str, Any] | None:
    try:
        data: dict[str, Any] = json.loads((folder / "done.json").read_text())
        return data
    except (OSError, ValueError):
        return None


def _mark(folder: Path, **info: Any) -> None:
    atomic_write_text(folder / "done.json", json.dumps(info, indent=1) + "\n")


def flight_folder(out: Path, fleet: str, case: int, method: str) -> Path:
    """Where the flight of ``case`` by ``method`` is logged: ``OUT/FLEET/cCCC-METHOD``."""
    return out / fleet / f"c{case:03d}-{method}"


def sim_case_id(index: int, back: bool) -> int:
    """The record's case of ``bench paper`` case ``index`` flown there (``2 index``) or back (``2 index + 1``)."""
    return 2 * index + int(back)


def fly_sim_cases(out: Path, cases: Sequence[int], methods: Sequence[str], *, n_uav: int, seed: int, layout: str,
                  speedup: float, iterations: int, particles: int, workers: int = 1, say: Say = print) -> None:
    """Plan every (case, direction, method) (``workers`` niced child processes) and fly them: per case
    one calibrated simulated fleet (seed ``1000 seed + case``) standing below its starts flies the case
    there and back with each method in turn, the methods' order turned by one every case, at
    ``speedup``. A case is flown whole again unless all of its flights are in ``out``."""
    from gcs_tau.flight.fleetfile import FleetEntry
    from gcs_tau.flight.flight import fly
    from gcs_tau.flight.options import FlyOptions
    from gcs_tau.planning.flyable import prepare_plan
    from gcs_tau.sim import SimFleet, spawns_for_plan

    todo = [c for c in cases if any(_done(flight_folder(out, "sim", sim_case_id(c, b), m)) is None
                                    for m in methods for b in (False, True))]
    with ProcessPoolExecutor(max_workers=max(1, workers), initializer=_nice) as pool:
        futures = {(c, m, b): pool.submit(_sim_plan_text, n_uav, c, seed, layout, m, iterations, particles, b)
                   for c in todo for m in _ring_order(methods, c) for b in (False, True)}
        for c in todo:
            plans = {}
            for m in _ring_order(methods, c):
                for b in (False, True):
                    folder = flight_folder(out, "sim", sim_case_id(c, b), m)
                    folder.mkdir(parents=True, exist_ok=True)
                    text = futures[(c, m, b)].result()
                    if text.startswith("UNSOLVED"):
                        _mark(folder, status="unsolved", reason=text)
                        continue
                    atomic_write_text(folder / "plan.json", text)
                    plans[(m, b)] = prepare_plan(folder / "plan.json")
            if not plans:
                continue
            fleet_seed = 1000 * seed + c
            first = next(iter(plans.values()))[0]
            with SimFleet(spawns_for_plan(first), speedup=speedup, calibrated=True, seed=fleet_seed,
                          record_dir=str(flight_folder(out, "sim", sim_case_id(c, False), "fleet") / "truth")) as sim:
                entries = {v.name: FleetEntry(v.name, v.connection, None, v.sysid) for v in sim.vehicles}
                for m in _ring_order(methods, c):
                    for b in (False, True):
                        if (m, b) not in plans:
                            continue
                        folder = flight_folder(out, "sim", sim_case_id(c, b), m)
                        plan, text, verdict = plans[(m, b)]
                        opts = FlyOptions(speedup=speedup, end_action="land", link_timeout=SIM_LINK_TIMEOUT,
                                          max_tracking_error=SIM_ABORT_LIMIT, attitude_rate=ATTITUDE_HZ)
                        res = fly(plan, entries, opts, folder / "log", plan_text=text, verdict=verdict, follow_vehicle_clock=True,
                                  extra={"sim": {"speedup": speedup, "calibrated": True, "seed": fleet_seed}})
                        _mark(folder, status=res.status, reason=res.reason, log="log")
                        say(f"sim case {c}{' back' if b else ''} {m}: {res.status}{'' if res.reason is None else ', ' + res.reason}")


def _ready(fleet: Any, say: Say) -> None:
    """:meth:`RealFleet.ready`, once more after a failure (a fleet spread out again after a power-cycle)."""
    try:
        whys = fleet.ready()
    except AssertionError as err:
        say(f"getting the fleet ready failed ({err}); once more")
        fleet.settle(timeout=BOOT_TIMEOUT)
        whys = fleet.ready()
    for why in whys:
        say(f"power-cycled: {why}")


def _ring_order(methods: Sequence[str], case: int) -> list[str]:
    k = case % len(methods)
    return [*methods[k:], *methods[:k]]


def _to_side(fleet: Any, say: Say) -> Side:
    """The side (:mod:`gcs_tau.study.ringplan`) the ready fleet stands on; a fleet on neither side within
    :data:`gcs_tau.study.ringplan.SIDE_LIMIT` is power-cycled at its home points (the ``ring`` side) first."""
    from gcs_tau.study.ringplan import SIDE_LIMIT, fleet_side

    side, off = fleet_side([v.ground for v in fleet.vehicles])
    if off <= SIDE_LIMIT:
        return side
    for v in fleet.vehicles:
        v.ground = v.home.copy()
        fleet.restart(v, f"a vehicle stood {off:.2f} m off its ring point (more than {SIDE_LIMIT:g} m): restarted at its home point")
    say(f"the fleet stood {off:.2f} m off its ring points: power-cycled at its home points")
    fleet.settle(timeout=BOOT_TIMEOUT)
    side, off = fleet_side([v.ground for v in fleet.vehicles])
    if off > SIDE_LIMIT:
        raise AssertionError(f"the fleet stands {off:.2f} m off its home points after a power-cycle there")
    return side


def real_plans(out: Path, cases: Sequence[int], methods: Sequence[str], seed: int) -> dict[tuple[int, str], str]:
    """Plan every (case, method) from the nominal ring points (:func:`gcs_tau.study.ringplan.nominal_plan_text`,
    in a niced child process), write ``mission.yaml`` and ``plan.json`` (or ``done.json`` ``unsolved``) into
    each flight folder; the plan texts (solved ones only)."""
    from gcs_tau.study.ringplan import case_mission_text, nominal_plan_text

    plans: dict[tuple[int, str], str] = {}
    with ProcessPoolExecutor(max_workers=1, initializer=_nice) as pool:
        futures = {(c, m): pool.submit(nominal_plan_text, c, m, seed) for c in cases for m in methods}
        for (c, m), fut in futures.items():
            folder = flight_folder(out, "real", c, m)
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_text(folder / "mission.yaml", case_mission_text(c, m, seed))
            text = fut.result()
            if text.startswith("UNSOLVED"):
                _mark(folder, status="unsolved", reason=text)
                continue
            atomic_write_text(folder / "plan.json", text)
            plans[(c, m)] = text
    return plans


def fly_real_cases(out: Path, cases: Sequence[int], methods: Sequence[str], *, seed: int, say: Say = print) -> None:
    """Fly every ring case with every method on three real ArduCopter 4.6 SITL vehicles (see the module docstring)."""
    from gcs_tau.flight.fleetfile import FleetEntry
    from gcs_tau.flight.flight import fly
    from gcs_tau.flight.options import FlyOptions
    from gcs_tau.planning.flyable import prepare_plan
    from gcs_tau.sitl.ring import start_ring
    from gcs_tau.sitl.stacks import StackFleet, sitl_dir
    from gcs_tau.study.ringplan import RING_LAYOUT, plan_for_side, text_sha256

    todo = [(c, m) for c in cases for m in _ring_order(methods, c) if _done(flight_folder(out, "real", c, m)) is None]
    if not todo:
        return
    plans = real_plans(out, sorted({c for c, _ in todo}), methods, seed)
    todo = [(c, m) for c, m in todo if (c, m) in plans]
    if not todo:
        return
    root = Path(__file__).resolve().parents[2]
    with StackFleet(sitl_dir(root)) as stacks:
        fleet = start_ring(stacks, [(vid, "arducopter", a) for vid, a in RING_LAYOUT])
        stacks.let_go()  # booting since started (held); the port is the probes' and the flights' now
        fleet.settle(timeout=BOOT_TIMEOUT)  # the first boot, on a loaded machine
        for c, m in todo:
            folder = flight_folder(out, "real", c, m)
            nominal = plans[(c, m)]
            attempts: list[dict[str, Any]] = []
            for attempt in ("log", "log-again"):
                _ready(fleet, say)
                side = _to_side(fleet, say)
                text = plan_for_side(nominal, side)
                atomic_write_text(folder / f"plan-{attempt}.json", text)
                plan, text, verdict = prepare_plan(folder / f"plan-{attempt}.json")
                entries = {v.id: FleetEntry(v.id, v.stack.connection) for v in fleet.vehicles}
                opts = FlyOptions(end_action="land", max_tracking_error=REAL_ABORT_LIMIT, attitude_rate=ATTITUDE_HZ)
                res = fly(plan, entries, opts, folder / attempt, plan_text=text, verdict=verdict)
                attempts.append({"log": attempt, "status": res.status, "reason": res.reason, "side": side,
                                 "flown_plan_sha256": text_sha256(text),
                                 "stood": {v.id: [round(float(x), 3) for x in v.ground[:2]] for v in fleet.vehicles}})
                say(f"real case {c} {m} ({attempt}, {side} side): {res.status}{'' if res.reason is None else ', ' + res.reason}")
                if res.status == "completed":
                    break
            last = attempts[-1]
            _mark(folder, status=last["status"], reason=last.get("reason"), log=last["log"], attempts=attempts,
                  plan_sha256=text_sha256(nominal), restarted=list(fleet.restarted))


def flight_records(out: Path, fleet: str, cases: Sequence[int], methods: Sequence[str]) -> list[dict[str, Any]]:
    """One record per vehicle-flight of the flights logged in ``OUT/FLEET`` (:func:`flight_folder`):
    ``fleet``, ``case``, ``method``, ``vehicle``, ``status``, the figures of
    :func:`gcs_tau.study.flown.flown_figures`, ``within_tolerance`` and the flight's setpoint timing
    (``gap_max_ms``, ``skipped_ticks``), and the attitude and thrust figures of
    :func:`gcs_tau.study.attitude.attitude_figures` from its ``.tlog`` (a flight that did not complete gives no figures:
    its status only, and ``unsolved`` plans no vehicle rows). The flights not flown yet are left out."""
    from gcs_tau.flight.log import read_events, read_summary, read_track
    from gcs_tau.flight.logfolder import mission_clock, read_tlog
    from gcs_tau.planning.planfile import load_plan
    from gcs_tau.study.attitude import attitude_figures
    from gcs_tau.study.flown import flown_figures

    recs: list[dict[str, Any]] = []
    for c in cases:
        for m in methods:
            folder = flight_folder(out, fleet, c, m)
            done = _done(folder)
            if done is None:
                continue
            tries = done.get("attempts") or [done]
            base = {"fleet": fleet, "case": c, "method": m, "status": done["status"], "first_status": tries[0]["status"],
                    "attempts": len(tries), "plan_sha256": done.get("plan_sha256", ""), "side": tries[-1].get("side", "")}
            if done["status"] == "unsolved":
                recs.append({**base, "vehicle": ""})
                continue
            log = folder / done["log"]
            plan = load_plan(log / "plan.json")
            summary = read_summary(log)
            clock = mission_clock(read_events(log), summary) if done["status"] == "completed" else None
            for vid, traj in plan.trajectories.items():
                rec = {**base, "vehicle": vid}
                track = log / "track" / f"{vid}.csv"
                if done["status"] == "completed" and track.exists():
                    tr = read_track(track)
                    rec.update(flown_figures(tr.t, tr.pos, tr.vel, traj, plan.mission.arrival_time))
                    v = summary.get("vehicles", {}).get(vid, {})
                    rec["within_tolerance"] = float(rec["max"] <= plan.mission.tracking_tolerance)
                    rec["summary_rms"] = v.get("rms_tracking_error")
                    timing = summary.get("setpoint_timing") or {}
                    rec["gap_max_ms"] = timing.get("gap_max_ms")
                    rec["skipped_ticks"] = timing.get("skipped_ticks")
                    rec["arrival_time_error"] = v.get("arrival_time_error")
                    if clock is not None and (log / f"{vid}.tlog").exists():
                        rec.update(attitude_figures(read_tlog(log / f"{vid}.tlog", clock), plan.mission.arrival_time))
                recs.append(rec)
    return recs
