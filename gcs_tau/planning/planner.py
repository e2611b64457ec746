"""tau-H-PSO: global PSO, then CR-DST (Alg. 2), then CR-IIW (Alg. 3); four strategies.

:func:`plan_mission` turns a :class:`~gcs_tau.core.mission.Mission` into a
:class:`~gcs_tau.planning.planfile.Plan` whose every vehicle reaches its goal exactly at
``arrival_time``, through its ``via`` points in order. No I/O: the only outside read is the
clock, for the wall time of each stage (``metrics["wall_time_s"]``, not written to plan
files by default).

Decision variables of one vehicle (all normalised into the k box by Eq. 18):
``[t_s] [T_1..T_M] [waypoints] [k]`` — the delayed start (CR stages, and ``oaat``
globally), the raw segment durations when the route has several segments (rescaled to
fill ``T - t_s`` exactly; Eq. 15 is the cost's ``f_T``), inserted waypoints (CR-IIW),
and the coupling coefficients (3 per segment; 1 per segment for ``oaat``, whose
segments are straight lines).

Decision variables are laid out by :mod:`gcs_tau.planning.layout`; the problem every stage
shares (grid, tables, seeded generator) is :mod:`gcs_tau.planning.problem`; the arrival time
is checked first by :func:`gcs_tau.planning.timing.precheck_timing`; the constants are
:class:`gcs_tau.planning.tuning.Tuning`.

Stages (the first that gives a feasible plan wins):

- ``global``: one PSO over every vehicle's parameters (no delays, except ``oaat``
  whose global stage optimises delays too: the paper's "global OAAT-PSO is a
  combination of the global optimisation and CR-DST").
- ``cr-dst``: while conflicts remain, the not-yet-replanned vehicle with the most
  conflicts gets a local PSO over ``t_s``, its durations and ``k``, the other vehicles
  fixed; its new trajectory is kept if it has no conflict left. Skipped for ``oaat``.
- ``cr-iiw``: the same with ``N_w = 1, 2, ... max_waypoints`` waypoints inserted into
  the route segment where the vehicle's first conflict happens.

(:mod:`gcs_tau.planning.global_stage`, :mod:`gcs_tau.planning.resolution`.)

Strategies: ``tau-h`` (default), ``tau-g``, ``tau-j`` (the law of every segment), and
``oaat`` (tau-H time law on straight segments: equal k on every axis).

``via_mode: pass`` vehicles fly through their via points: their legs overlap in time, the
half-overlap at each via point being one more decision variable
(:mod:`gcs_tau.planning.layout`, :mod:`gcs_tau.planning.passing`); ``stop`` vehicles are
planned exactly as before.

``arrival_time: auto`` (:func:`plan_mission`): the planner searches the shortest arrival
time with a verified plan, from the timing pre-check's bound upwards
(:func:`search_arrival_time`), then plans at ``arrival_slack`` times it.

"Feasible" means no conflict on the planning grid with the PAZ inflated by the
interpolation margin (sound between samples for any plan within ``amax``, see
:mod:`gcs_tau.planning.conflict`) and per-axis peaks within the limits (conservative tables,
:mod:`gcs_tau.planning.cost`). The result is then checked by :func:`gcs_tau.planning.verify.verify_plan`
(exact peaks, continuous-time proof); ``Plan.solved`` is that verdict.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.core.limits import MAX_MAGNITUDE
from gcs_tau.core.mission import STRATEGIES, Mission, with_arrival_time, with_planner
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning.fleet import grid_status
from gcs_tau.planning.global_stage import global_stage
from gcs_tau.planning.planfile import STAGES, Plan
from gcs_tau.planning.problem import ProgressCallback, problem_for
from gcs_tau.planning.resolution import cr_dst, cr_iiw
from gcs_tau.planning.timing import arrival_bound, precheck_timing
from gcs_tau.planning.tuning import Tuning
from gcs_tau.planning.verify import plan_metrics, verify_plan

Array = NDArray[np.float64]


TIME_QUANTUM = 2.0**-20
"""s: start and joint times are multiples of this (~1 us) so that every ``t0 + duration`` is exact."""


def build_trajectory(
    law: str, points: Array, times: Array, k: Array, overlap: Array | None = None, via_mode: str = "stop"
) -> Trajectory:
    """Trajectory through ``points`` ``(m+1, 3)`` at absolute ``times`` ``(m+1,)`` with ``k`` ``(m, 3)``.

    The start and joint times are rounded to multiples of :data:`TIME_QUANTUM` (the last
    time, the arrival, is kept as is): differences of such numbers are exact in floating
    point, so each segment's ``t0 + duration`` equals the next ``t0`` and the last one
    equals ``times[-1]`` exactly.

    ``pass`` (``overlap`` ``(m+1,)``: half-overlaps, s): leg ``j`` runs from
    ``times[j] - overlap[j]`` to ``times[j+1] + overlap[j+1]``; its start and end are
    rounded the same way, and a leg's start is raised, if rounding put it before the end
    of the leg two before it, to that end (at most two legs move at once, exactly).
    """
    tq = np.asarray(times, dtype=float).copy()
    tq[:-1] = np.round(tq[:-1] / TIME_QUANTUM) * TIME_QUANTUM
    m = len(points) - 1
    if via_mode == "stop":
        starts, ends = tq[:-1], tq[1:]
    else:
        w = np.zeros(m + 1) if overlap is None else np.asarray(overlap, dtype=float)
        starts = np.round((tq[:-1] - w[:-1]) / TIME_QUANTUM) * TIME_QUANTUM
        ends = np.round((tq[1:] + w[1:]) / TIME_QUANTUM) * TIME_QUANTUM
        ends[-1] = tq[-1]
        starts[0] = tq[0]
        for j in range(2, m):
            starts[j] = max(starts[j], ends[j - 2])
    segs = []
    for j in range(m):
        t0, t1 = float(starts[j]), float(ends[j])
        segs.append(Segment(law, t0, t1 - t0, tuple(points[j]), tuple(points[j + 1]), tuple(k[j])))
    return Trajectory(tuple(segs), via_mode)


def plan_mission(
    mission: Mission,
    *,
    strategy: str | None = None,
    seed: int | None = None,
    particles: int | None = None,
    iterations: int | None = None,
    progress: ProgressCallback | None = None,
    tuning: Tuning | None = None,
    stages: Sequence[str] = STAGES,
) -> Plan:
    """Plan collision-free, time-synchronised trajectories for ``mission``.

    ``None`` arguments take the mission's ``planner`` settings. ``progress(stage,
    iteration, best_cost, conflicts_left)`` is called after every PSO iteration.
    ``stages``: the stages allowed to run, in order, always starting with ``global``
    (default all three; ``("global",)`` is the paper's global-only experiment).
    Raises ``InputError`` if a pre-check fails (arrival time too short). The plan's
    ``solved`` is the verifier's verdict; ``metrics`` hold per-stage iterations and
    wall times, the global cost history and the verification figures.
    """
    if strategy is not None and strategy not in STRATEGIES:
        raise InputError(f"strategy: expected one of {', '.join(STRATEGIES)}, got {strategy!r}")
    mission = with_planner(mission, strategy=strategy, seed=seed, particles=particles, iterations=iterations)
    if mission.planner.particles < 2 or mission.planner.iterations < 1 or mission.planner.seed < 0:
        raise InputError("planner: particles must be >= 2, iterations >= 1 and seed >= 0")
    stages = tuple(stages)
    if not stages or stages[0] != "global" or any(x not in STAGES for x in stages) or list(stages) != sorted(
        stages, key=STAGES.index
    ):
        raise ValueError(f"stages must be 'global' followed by a subset of {STAGES[1:]} in order, got {stages}")
    tuning = tuning or Tuning()
    if mission.auto_arrival:
        return search_arrival_time(mission, progress=progress, tuning=tuning, stages=stages)
    return _plan_fixed(mission, progress, tuning, stages)


def _plan_fixed(mission: Mission, progress: ProgressCallback | None, tuning: Tuning, stages: Sequence[str]) -> Plan:
    """:func:`plan_mission` for a fixed arrival time (arguments already checked)."""
    strat = mission.planner.strategy
    precheck_timing(mission, strat, tuning)
    prob = problem_for(mission, strat, tuning, progress)
    wall: dict[str, float] = {}
    iterations_used: dict[str, int] = {}
    t0 = time.perf_counter()
    routes, result = global_stage(prob)
    wall["global"] = time.perf_counter() - t0
    iterations_used["global"] = result.iterations
    stage = "global"
    status = grid_status(prob, routes)
    stage_conflicts = {"global": status.n_conflicts}
    for name, resolve in (("cr-dst", cr_dst), ("cr-iiw", cr_iiw)):
        if status.feasible or name not in stages or (name == "cr-dst" and strat == "oaat"):
            continue
        t0 = time.perf_counter()
        routes, iterations_used[name] = resolve(prob, routes)
        wall[name] = time.perf_counter() - t0
        stage = name
        status = grid_status(prob, routes)
        stage_conflicts[name] = status.n_conflicts
    trajectories = {
        v.id: build_trajectory(prob.law, r.points, r.times, r.k, r.overlap, v.via_mode)
        for v, r in zip(mission.vehicles, routes, strict=True)
    }
    metrics: dict[str, Any] = {
        "global_cost_history": list(result.history),
        "iterations": iterations_used,
        "vehicle_stage": {v.id: r.stage for v, r in zip(mission.vehicles, routes, strict=True)},
        "conflicts_left": status.n_conflicts,
        "stage_conflicts": stage_conflicts,
        "planning_grid": {"samples": int(prob.t.size), "dt": float(prob.t[1] - prob.t[0]), "threshold": prob.threshold},
    }
    plan = Plan(
        mission=mission,
        strategy=strat,
        seed=mission.planner.seed,
        solved=False,
        stage=stage,
        trajectories=trajectories,
        metrics=metrics,
    )
    t0 = time.perf_counter()
    verdict = verify_plan(plan)
    wall["verify"] = time.perf_counter() - t0
    metrics.update(plan_metrics(plan, verdict))
    metrics["wall_time_s"] = {**wall, "total": float(sum(wall.values()))}
    return replace(plan, solved=status.feasible and verdict.ok, metrics=metrics)


AUTO_STEP = 0.01
"""s: the arrival times ``arrival_time: auto`` tries are multiples of this."""
AUTO_GROWTH = 1.1
"""Factor between the arrival times tried while no verified plan has been found."""
AUTO_RESOLUTION = 0.01
"""The search stops when the shortest verified time is within this fraction of a failed one."""
AUTO_MAX_PLANNINGS = 40
"""Plannings an ``arrival_time: auto`` search may make before it gives up."""


def _up(t: float) -> float:
    """``t`` rounded up to a multiple of :data:`AUTO_STEP` (s), as the shortest decimal."""
    return round(math.ceil(t / AUTO_STEP - 1e-9) * AUTO_STEP, 6)


def search_arrival_time(
    mission: Mission,
    *,
    progress: ProgressCallback | None = None,
    tuning: Tuning | None = None,
    stages: Sequence[str] = STAGES,
) -> Plan:
    """``arrival_time: auto``: the plan at ``arrival_slack`` times the shortest arrival time
    for which the planner gives a verified plan.

    1. ``bound``: the timing pre-check's bound (:func:`~gcs_tau.planning.timing.arrival_bound`;
       no shorter time can be flown within the limits);
    2. from ``bound`` up by :data:`AUTO_GROWTH` until a plan verifies, then bisection between
       the last failure and the first success until they are within :data:`AUTO_RESOLUTION`
       (times are multiples of :data:`AUTO_STEP`): ``minimum``, the shortest verified time found;
    3. the plan at ``slack x minimum`` (if that one does not verify, the next times up by
       :data:`AUTO_RESOLUTION` until one does).

    Times tried are at most :data:`~gcs_tau.core.limits.MAX_MAGNITUDE` (the longest
    ``arrival_time`` a mission file may give); a ``bound`` beyond it is an ``InputError``.
    Each planning is a whole, seeded :func:`plan_mission` run, so the search is
    deterministic. The plan's mission holds the chosen time; ``metrics["arrival_search"]``
    is ``{"bound", "minimum", "slack", "chosen", "plannings": [[time, solved], ...]}``
    (``minimum`` null if no time verified within :data:`AUTO_MAX_PLANNINGS` plannings;
    the plan is then the last one tried, unsolved).
    """
    if mission.arrival_slack is None:
        raise ValueError("search_arrival_time needs a mission with arrival_time: auto")
    tuning = tuning or Tuning()
    slack = mission.arrival_slack
    started = time.perf_counter()
    bound = arrival_bound(mission, mission.planner.strategy, tuning)
    if not bound <= MAX_MAGNITUDE:
        raise InputError(
            f"arrival_time: auto: even the fastest motion within the limits needs {bound:.4g} s, more than the "
            f"longest arrival time a mission may have ({MAX_MAGNITUDE:.0f} s)"
        )
    tries: list[list[Any]] = []

    def attempt(t: float) -> Plan:
        plan = _plan_fixed(with_arrival_time(mission, t), progress, tuning, stages)
        tries.append([t, plan.solved])
        return plan

    t = _up(bound)
    plan = attempt(t)
    failed: float | None = None
    while not plan.solved and len(tries) < AUTO_MAX_PLANNINGS and t < MAX_MAGNITUDE:
        failed = t
        t = min(_up(max(t * AUTO_GROWTH, t + AUTO_STEP)), MAX_MAGNITUDE)
        plan = attempt(t)
    minimum = t if plan.solved else None
    best = plan
    while minimum is not None and failed is not None and len(tries) < AUTO_MAX_PLANNINGS:
        if minimum - failed <= max(AUTO_STEP, AUTO_RESOLUTION * minimum) + 1e-9:
            break
        mid = _up(0.5 * (failed + minimum))
        if not failed < mid < minimum:
            break
        trial = attempt(mid)
        if trial.solved:
            minimum, best = mid, trial
        else:
            failed = mid
    chosen = minimum
    if minimum is not None and min(_up(slack * minimum), MAX_MAGNITUDE) != minimum:
        chosen = min(_up(slack * minimum), MAX_MAGNITUDE)
        best = attempt(chosen)
        while not best.solved and len(tries) < AUTO_MAX_PLANNINGS and chosen < MAX_MAGNITUDE:
            chosen = min(_up(max(chosen * (1.0 + AUTO_RESOLUTION), chosen + AUTO_STEP)), MAX_MAGNITUDE)
            best = attempt(chosen)
        if not best.solved:
            chosen = None
    metrics = dict(best.metrics)
    metrics["arrival_search"] = {"bound": bound, "minimum": minimum, "slack": slack, "chosen": chosen, "plannings": tries}
    metrics["wall_time_s"] = {**metrics.get("wall_time_s", {}), "arrival_search": time.perf_counter() - started}
    return replace(best, metrics=metrics)
