"""Collision resolution: replan one conflicting vehicle at a time, the others fixed.

- CR-DST (Alg. 2, :func:`cr_dst`): while conflicts remain, the not-yet-replanned vehicle
  with the most conflicts gets a local PSO over its delayed start ``t_s``, its durations
  and ``k``; its new trajectory is kept if it has no conflict left. Vehicles of a
  :attr:`~gcs_tau.planning.problem.Problem.forced` pair are not tried (no delay or k can
  separate them).
- CR-IIW (Alg. 3, :func:`cr_iiw`): the same with ``N_w = 1, 2, ... max_waypoints``
  waypoints inserted into the route segment where the vehicle's first conflict happens.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning import conflict
from gcs_tau.planning.cost import collision_penalty, total_cost
from gcs_tau.planning.fleet import Fleet, against, fleet_for
from gcs_tau.planning.layout import Layout, encode, layout_for, routes_from
from gcs_tau.planning.problem import (
    GridStatus,
    Problem,
    Route,
    limit_penalties,
    pair_thresholds,
    route_batch,
    stage_progress,
)
from gcs_tau.planning.pso import Evaluation, minimize

Array = NDArray[np.float64]


def _local(
    prob: Problem,
    fleet: Fleet,
    i: int,
    stage: str,
    layout: Layout,
    seed_z: Array | None,
    others_conflicts: int,
) -> tuple[Route | None, int]:
    """Local PSO for vehicle ``i`` (the others fixed, as ``fleet`` has them). Returns (new
    route if feasible, iterations)."""
    fixed = fleet.v
    accel_f = np.delete(fixed.accel, i)  # (N - 1,): the others in mission order

    def objective(z: Array) -> Evaluation:
        pts, times, k, f_T, overlap = layout.decode(z[:, None, :], prob.T)
        batch = route_batch(prob, pts, times, k, overlap)
        qm = batch.positions(prob.t)[:, 0] * prob.inv_axes
        fv, fa, accel = limit_penalties(prob, batch)
        limit = pair_thresholds(prob, accel[:, :1], accel_f[None, :])  # (P, N - 1)
        boxes = conflict.window_boxes(qm, prob.tuning.window)
        close = against(prob, qm, boxes, fixed, i, float(limit.max(initial=1.0)))
        f_c, flags = collision_penalty(close.distance, limit)
        cost = total_cost(batch.lengths()[:, 0], f_c, fv[:, 0], fa[:, 0], f_T[:, 0], prob.L0, prob.tuning.weights)
        nconf = flags.sum(axis=1)
        return Evaluation(cost, (nconf == 0) & (fv[:, 0] == 0.0) & (fa[:, 0] == 0.0), nconf + others_conflicts)

    lo = np.full(layout.size, prob.k_lo)
    hi = np.full(layout.size, prob.k_hi)
    initial = seed_z[None] if (seed_z is not None and prob.tuning.seed_initial) else None
    res = minimize(objective, lo, hi, prob.pso, prob.rng, initial=initial, callback=stage_progress(prob, stage))
    if not res.feasible:
        return None, res.iterations
    return routes_from(layout, res.x[None], prob, stage)[0], res.iterations


def _pick(status: GridStatus, done: set[int]) -> int | None:
    """Vehicle with the most conflicts (then over a limit) not yet replanned; lowest index on ties."""
    counts = status.C.sum(axis=1) + status.over_limit.astype(int)
    best, best_count = None, 0
    for i, c in enumerate(counts.tolist()):
        if i not in done and c > best_count:
            best, best_count = i, c
    return best


def _resolve(
    prob: Problem,
    fleet: Fleet,
    stage: str,
    prepare: Callable[[int, Route, GridStatus], tuple[Layout, Array | None]],
    skip: frozenset[int] = frozenset(),
) -> tuple[int, GridStatus]:
    """The inner loop of Alg. 2 and Alg. 3: replan the vehicle with the most conflicts (each
    at most once, never one in ``skip``) by a local PSO on ``prepare(i, route, status) ->
    (layout, seed)``; keep the new trajectory only if it is feasible (``fleet`` is updated
    in place: that vehicle's pairs only); stop when the plan is feasible or every
    conflicting vehicle has been replanned."""
    done: set[int] = set(skip)
    iters = 0
    status = fleet.status()
    while not status.feasible:
        i = _pick(status, done)
        if i is None:
            break
        done.add(i)
        layout, seed = prepare(i, fleet.routes[i], status)
        own = int(status.C[i].sum())
        new, it = _local(prob, fleet, i, stage, layout, seed, status.n_conflicts - own)
        iters += it
        if new is not None:
            fleet.replace(i, new)
            status = fleet.status()
    return iters, status


def cr_dst(prob: Problem, routes: list[Route]) -> tuple[list[Route], int]:
    """Alg. 2: delayed start, new durations and k for one conflicting vehicle at a time."""

    def prepare(i: int, r: Route, status: GridStatus) -> tuple[Layout, Array | None]:
        lay = layout_for(prob, [i], delay=True)
        if len(r.mission_point) != lay.base.shape[1]:
            return lay, None
        overlap = None if r.overlap is None else r.overlap[None]
        return lay, encode(lay, np.array([r.t_start]), np.diff(r.times)[None], np.zeros((1, 0, 3)), r.k[None], overlap)[0]

    # a vehicle of a forced pair cannot become conflict-free by delays, durations and k:
    # leave it to CR-IIW at once (its partner may still be replanned here)
    a, b = prob.pairs
    forced = frozenset(a[prob.forced].tolist()) | frozenset(b[prob.forced].tolist())
    fleet = fleet_for(prob, routes)
    iters, _ = _resolve(prob, fleet, "cr-dst", prepare, forced)
    return fleet.routes, iters


def _mission_segment(route: Route, t: float) -> int:
    """Index of the mission route segment the vehicle flies at time ``t``."""
    j = int(np.clip(np.searchsorted(route.times, t, side="right") - 1, 0, len(route.times) - 2))
    mp = np.asarray(route.mission_point[: j + 1])
    return int(max(mp.max(), 0))


def cr_iiw(prob: Problem, routes: list[Route]) -> tuple[list[Route], int]:
    """Alg. 3: N_w = 1, 2, ... waypoints inserted into the leg of the vehicle's first conflict."""
    iters = 0
    fleet = fleet_for(prob, routes)
    for n_way in range(1, prob.tuning.max_waypoints + 1):

        def prepare(i: int, r: Route, status: GridStatus, n_way: int = n_way) -> tuple[Layout, Array | None]:
            t_first = float(np.min(status.t_conflict[i])) if status.C[i].any() else 0.0
            seg = _mission_segment(r, t_first if np.isfinite(t_first) else 0.0)
            lay = layout_for(prob, [i], delay=True, insert=(seg, n_way))
            return lay, _iiw_seed(prob, lay, r, seg, n_way)

        it, status = _resolve(prob, fleet, "cr-iiw", prepare)
        iters += it
        if status.feasible:
            break
    return fleet.routes, iters


def _iiw_seed(prob: Problem, lay: Layout, route: Route, seg: int, n_way: int) -> Array:
    """Start particle for CR-IIW: the mission route with the waypoints on the segment's chord."""
    mission_route = prob.mission.vehicles[lay.vehicles[0]].route
    a, b = mission_route[seg], mission_route[seg + 1]
    frac = np.arange(1, n_way + 1) / (n_way + 1)
    way = a[None] + frac[:, None] * (b - a)[None]
    m_mission = len(mission_route) - 1
    ts = route.t_start
    share = (prob.T - ts) * np.ones(m_mission) / m_mission
    dur = np.concatenate([share[:seg], np.full(n_way + 1, share[seg] / (n_way + 1)), share[seg + 1 :]])
    k = np.full((lay.n_seg, 3), prob.k_hi)
    return encode(lay, np.array([ts]), dur[None], way[None], k[None])[0]
