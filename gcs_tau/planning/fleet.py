"""The fleet on the planning grid, kept up to date one vehicle at a time (the CR stages).

:class:`Fleet` holds, for the current route of every vehicle, what judging a plan needs:
its scaled positions on the grid ``q`` ``(N, S, 3)`` (PAZ units), their window boxes, its
peak acceleration bound and limit flags, and the conflict matrix with the time of each
conflict. :meth:`Fleet.replace` changes one vehicle's route: only that vehicle's rows are
recomputed and only its ``N - 1`` pairs re-judged (its boxes against every other
vehicle's, then the chords of the windows within reach), so a CR stage's step costs
``O(N S)`` instead of ``O(N S + pairs)`` and never rebuilds the other ``N - 1`` routes.
The result is the full recomputation's (:func:`fleet_for` on the new routes): the same
chords of the same windows, the same per-pair thresholds (``tests/test_fleet.py``).

Memory: ``q`` and the boxes are ``O(N S)``; the conflict matrices ``O(N^2)`` booleans and
floats, never ``N^2 x S``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning import conflict
from gcs_tau.planning.problem import (
    GridStatus,
    Problem,
    Route,
    limit_penalties,
    pair_thresholds,
    route_batch,
    stack_routes,
)

Array = NDArray[np.float64]

BLOCK = 256
"""Vehicles whose positions are evaluated together when a fleet is built (bounds the temporaries)."""


@dataclass
class Vehicles:
    """Per-vehicle grid figures of some routes: scaled positions ``q`` ``(n, S, 3)``, window
    boxes ``lo``, ``hi`` ``(n, W, 3)``, peak acceleration bound ``accel`` ``(n,)`` (PAZ units,
    1/s^2), over a limit ``over`` ``(n,)``, exact lengths ``lengths`` ``(n,)`` (m)."""

    q: Array
    lo: Array
    hi: Array
    accel: Array
    over: NDArray[np.bool_]
    lengths: Array


def judge_routes(prob: Problem, routes: list[Route]) -> Vehicles:
    """:class:`Vehicles` of ``routes``, each vehicle's figures independent of the others'
    (positions segment by segment inside each window, :meth:`RouteBatch.positions` with
    ``shared_timing=False``)."""
    qs, accels, overs, lengths = [], [], [], []
    for b0 in range(0, len(routes), BLOCK):
        part = routes[b0 : b0 + BLOCK]
        m = max(r.k.shape[0] for r in part)
        batch = route_batch(prob, *stack_routes(part, m))
        q = batch.positions(prob.t, shared_timing=False)[0]
        q *= prob.inv_axes
        fv, fa, accel = limit_penalties(prob, batch)
        qs.append(q)
        accels.append(accel[0])
        overs.append((fv[0] > 0.0) | (fa[0] > 0.0))
        lengths.append(batch.lengths()[0])
    q = np.concatenate(qs)
    lo, hi = conflict.window_boxes(q, prob.tuning.window)
    return Vehicles(q, lo, hi, np.concatenate(accels), np.concatenate(overs), np.concatenate(lengths))


@dataclass
class Fleet:
    """Every vehicle's current route (mission order) judged on the planning grid (see the module doc).

    ``C`` ``(N, N)``: symmetric conflict matrix; ``tc`` ``(N, N)``: grid time of the closest
    approach of each conflicting pair (inf otherwise).
    """

    prob: Problem
    routes: list[Route]
    v: Vehicles
    C: NDArray[np.bool_]
    tc: Array

    def status(self) -> GridStatus:
        """The plan's :class:`~gcs_tau.planning.problem.GridStatus` (copies: later replacements do not change it)."""
        return GridStatus(self.C.copy(), self.tc.copy(), self.v.over.copy(), self.v.lengths.copy())

    def replace(self, i: int, route: Route) -> None:
        """Give vehicle ``i`` the new ``route``: its figures and its pairs are recomputed, nothing else."""
        new = judge_routes(self.prob, [route])
        v = self.v
        v.q[i], v.lo[i], v.hi[i] = new.q[0], new.lo[0], new.hi[0]
        v.accel[i], v.over[i], v.lengths[i] = new.accel[0], new.over[0], new.lengths[0]
        self.routes[i] = route
        others = np.flatnonzero(np.arange(len(self.routes)) != i)
        limit = pair_thresholds(self.prob, v.accel[i], v.accel[others])
        close = against(self.prob, new.q, (new.lo, new.hi), v, i, float(limit.max(initial=1.0)))
        flags = close.distance[0] < limit
        self.C[i, others] = flags
        self.C[others, i] = flags
        tt = np.where(flags, self.prob.t[np.maximum(close.interval[0], 0)], np.inf)
        self.tc[i, others] = tt
        self.tc[others, i] = tt


def against(
    prob: Problem, qm: Array, boxes_m: tuple[Array, Array], fleet: Vehicles, i: int, reach: float
) -> conflict.Closest:
    """Closest approach of candidates ``qm`` ``(P, S, 3)`` for vehicle ``i`` to every other
    vehicle of ``fleet``: ``Closest`` ``(P, N - 1)``, the others in mission order."""
    close = conflict.closest_to_fixed(
        qm, fleet.q, reach, window=prob.tuning.window, fixed_boxes=(fleet.lo, fleet.hi), moving_boxes=boxes_m
    )
    return conflict.Closest(np.delete(close.distance, i, axis=1), np.delete(close.interval, i, axis=1))


def fleet_for(prob: Problem, routes: list[Route]) -> Fleet:
    """The :class:`Fleet` of ``routes`` (one per vehicle, mission order): every pair judged by the
    windowed broad phase of :func:`gcs_tau.planning.conflict.closest_approach`."""
    v = judge_routes(prob, routes)
    a, b = prob.pairs
    limit = pair_thresholds(prob, v.accel[a], v.accel[b])
    close = conflict.closest_approach(
        v.q[None], prob.pairs, float(limit.max(initial=1.0)), window=prob.tuning.window, boxes=(v.lo[None], v.hi[None])
    )
    flags = close.distance[0] < limit
    n = len(routes)
    C = conflict.conflict_matrix(flags, prob.pairs, n)
    tc = np.full((n, n), np.inf)
    tt = np.where(flags, prob.t[np.maximum(close.interval[0], 0)], np.inf)
    tc[a, b] = tt
    tc[b, a] = tt
    return Fleet(prob, list(routes), v, C, tc)


def grid_status(prob: Problem, routes: list[Route]) -> GridStatus:
    """Judge ``routes`` (one per vehicle, mission order) on the planning grid."""
    return fleet_for(prob, routes).status()
