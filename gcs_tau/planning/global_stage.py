"""The global stage: one PSO over every vehicle's decision variables at once.

Vehicles with the same number of via points share a :class:`~gcs_tau.planning.layout.Layout`;
the swarm's particle is the concatenation of every group's variables. No delays, except
for ``oaat``, whose global stage optimises the delays too (the paper's "global OAAT-PSO is
a combination of the global optimisation and CR-DST"). With ``Tuning.seed_initial`` one
particle is the straight-line plan (durations split by the fastest leg times, k at the top
of the box). Its IterMax shrinks for fleets above ``Tuning.full_budget_fleet``
(:func:`~gcs_tau.planning.tuning.global_iterations`). A candidate counts as feasible here when its only conflicts are
:attr:`Problem.forced` pairs: this stage cannot remove them, CR-IIW will.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning import conflict
from gcs_tau.planning.cost import RouteBatch, collision_penalty_sparse, total_cost
from gcs_tau.planning.layout import encode, layout_for, routes_from
from gcs_tau.planning.problem import (
    Problem,
    Route,
    limit_penalties,
    pad_segments,
    pair_thresholds,
    route_batch,
    stage_progress,
)
from gcs_tau.planning.pso import Evaluation, PSOResult, minimize
from gcs_tau.planning.tuning import global_iterations

Array = NDArray[np.float64]


def global_stage(prob: Problem) -> tuple[list[Route], PSOResult]:
    """The global PSO: every vehicle's route (mission order) and the PSO's result (iterations, cost history)."""
    n = len(prob.mission.vehicles)
    delay = prob.strategy == "oaat"
    groups: dict[tuple[int, str], list[int]] = {}
    for i, v in enumerate(prob.mission.vehicles):
        groups.setdefault((len(v.via), v.via_mode), []).append(i)
    layouts = [layout_for(prob, idx, delay=delay) for _, idx in sorted(groups.items())]
    sizes = [lay.size * len(lay.vehicles) for lay in layouts]
    offsets = np.cumsum([0, *sizes])
    m_max = max(lay.n_seg for lay in layouts)
    order = np.argsort(np.concatenate([lay.vehicles for lay in layouts]), kind="stable")
    in_order = len(layouts) == 1 and bool(np.all(order == np.arange(n)))  # one group in mission order: no reordering
    a, b = prob.pairs

    def decode_all(z: Array) -> tuple[RouteBatch, Array]:
        P = z.shape[0]
        parts = []
        overlaps = []
        f_T = np.zeros(P)
        for lay, o, s in zip(layouts, offsets[:-1], sizes, strict=True):
            pts, times, k, ft, ov = lay.decode(z[:, o : o + s].reshape(P, len(lay.vehicles), lay.size), prob.T)
            parts.append(pad_segments(pts, times, k, m_max))
            overlaps.append(np.zeros(times.shape) if ov is None else ov)
            f_T += ft.sum(axis=1)
        if in_order:
            pts, times, k = parts[0]
        else:
            pts = np.concatenate([p[0] for p in parts], axis=1)[:, order]
            times = np.concatenate([p[1] for p in parts], axis=1)[:, order]
            k = np.concatenate([p[2] for p in parts], axis=1)[:, order]
        overlap = None  # pass vehicles: half-overlaps of their legs, padded with zeros (gcs_tau.planning.passing)
        if any(lay.overlap_at for lay in layouts):
            overlap = np.concatenate([np.pad(w, ((0, 0), (0, 0), (0, m_max + 1 - w.shape[2]))) for w in overlaps],
                                     axis=1)[:, order]
        return route_batch(prob, pts, times, k, overlap), f_T

    def objective(z: Array) -> Evaluation:
        batch, f_T = decode_all(z)
        q = batch.positions(prob.t)
        q *= prob.inv_axes  # in place: (P, N, S, 3) is the largest array of the planner
        P = q.shape[0]
        fv, fa, accel = limit_penalties(prob, batch)
        # the largest pair threshold (it grows with the pair's summed accelerations): the broad phase's reach
        top = np.sort(accel, axis=1)[:, -2:]
        reach = float(pair_thresholds(prob, top[:, -1], top[:, 0]).max()) if n > 1 else 1.0
        close = conflict.closest_pairs(q, prob.pairs, reach, window=prob.tuning.window)  # the close pairs only
        limit = pair_thresholds(prob, accel[close.particle, a[close.pair]], accel[close.particle, b[close.pair]])
        f_c, flags = collision_penalty_sparse(close.particle, close.distance, limit, P)
        fv, fa = fv.sum(axis=1), fa.sum(axis=1)
        cost = total_cost(batch.lengths().sum(axis=1), f_c, fv, fa, f_T, prob.L0, prob.tuning.weights)
        nconf = np.bincount(close.particle[flags], minlength=P)
        # pairs only waypoints can separate (CR-IIW) do not keep this stage from finishing
        solvable = np.bincount(close.particle[flags & ~prob.forced[close.pair]], minlength=P)
        return Evaluation(cost, (solvable == 0) & (fv == 0.0) & (fa == 0.0), nconf)

    lo = np.full(offsets[-1], prob.k_lo)
    hi = np.full(offsets[-1], prob.k_hi)
    initial = None
    if prob.tuning.seed_initial:
        blocks = []
        for lay in layouts:
            G = len(lay.vehicles)
            tmin = np.stack([prob.seg_tmin[i] for i in lay.vehicles])
            dur = prob.T * tmin / np.where(tmin.sum(axis=1, keepdims=True) > 0, tmin.sum(axis=1, keepdims=True), 1.0)
            dur = np.where(tmin.sum(axis=1, keepdims=True) > 0, dur, prob.T / lay.n_seg)
            k = np.full((G, lay.n_seg, 3), prob.k_hi)
            blocks.append(encode(lay, np.zeros(G), dur, np.zeros((G, 0, 3)), k).ravel())
        initial = np.concatenate(blocks)[None]
    budget = global_iterations(prob.tuning, prob.pso.iterations, n)
    res = minimize(
        objective, lo, hi, prob.pso, prob.rng, initial=initial, callback=stage_progress(prob, "global"), budget=budget
    )
    routes: list[Route | None] = [None] * n
    for lay, o, s in zip(layouts, offsets[:-1], sizes, strict=True):
        z = res.x[o : o + s].reshape(len(lay.vehicles), lay.size)
        for g, r in enumerate(routes_from(lay, z, prob, "global")):
            routes[lay.vehicles[g]] = r
    return [r for r in routes if r is not None], res
