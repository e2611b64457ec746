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

"Feasible" means no conflict on the planning grid with the PAZ inflated by the
interpolation margin (sound between samples for any plan within ``amax``, see
:mod:`gcs_tau.planning.conflict`) and per-axis peaks within the limits (conservative tables,
:mod:`gcs_tau.planning.cost`). The result is then checked by :func:`gcs_tau.planning.verify.verify_plan`
(exact peaks, continuous-time proof); ``Plan.solved`` is that verdict.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import STRATEGIES, Mission, with_planner
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning.global_stage import global_stage
from gcs_tau.planning.planfile import STAGES, Plan
from gcs_tau.planning.problem import ProgressCallback, grid_status, problem_for
from gcs_tau.planning.resolution import cr_dst, cr_iiw
from gcs_tau.planning.timing import precheck_timing
from gcs_tau.planning.tuning import Tuning
from gcs_tau.planning.verify import plan_metrics, verify_plan

Array = NDArray[np.float64]


TIME_QUANTUM = 2.0**-20
"""s: start and joint times are multiples of this (~1 us) so that every ``t0 + duration`` is exact."""


def build_trajectory(law: str, points: Array, times: Array, k: Array) -> Trajectory:
    """Trajectory through ``points`` ``(m+1, 3)`` at absolute ``times`` ``(m+1,)`` with ``k`` ``(m, 3)``.

    The start and joint times are rounded to multiples of :data:`TIME_QUANTUM` (the last
    time, the arrival, is kept as is): differences of such numbers are exact in floating
    point, so each segment's ``t0 + duration`` equals the next ``t0`` and the last one
    equals ``times[-1]`` exactly.
    """
    tq = np.asarray(times, dtype=float).copy()
    tq[:-1] = np.round(tq[:-1] / TIME_QUANTUM) * TIME_QUANTUM
    segs = []
    for j in range(len(points) - 1):
        t0, t1 = float(tq[j]), float(tq[j + 1])
        segs.append(Segment(law, t0, t1 - t0, tuple(points[j]), tuple(points[j + 1]), tuple(k[j])))
    return Trajectory(tuple(segs))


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
    for name, resolve in (("cr-dst", cr_dst), ("cr-iiw", cr_iiw)):
        if status.feasible or name not in stages or (name == "cr-dst" and strat == "oaat"):
            continue
        t0 = time.perf_counter()
        routes, iterations_used[name] = resolve(prob, routes)
        wall[name] = time.perf_counter() - t0
        stage = name
        status = grid_status(prob, routes)
    trajectories = {
        v.id: build_trajectory(prob.law, r.points, r.times, r.k) for v, r in zip(mission.vehicles, routes, strict=True)
    }
    metrics: dict[str, Any] = {
        "global_cost_history": list(result.history),
        "iterations": iterations_used,
        "vehicle_stage": {v.id: r.stage for v, r in zip(mission.vehicles, routes, strict=True)},
        "conflicts_left": status.n_conflicts,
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
