"""The planning problem: a mission on its planning time grid, and how routes are judged there.

:class:`Problem` holds what every stage shares: the grid ``t`` (chosen so that the chord
bound of :mod:`gcs_tau.planning.conflict` is ``Tuning.margin`` PAZ units for a plan at the
acceleration limit), the conservative peak table, ``L0``, the k box, the fastest time of
every route segment, the pairs only waypoints can separate, the PSO settings and the one
seeded random generator. A :class:`Route` is one vehicle's current solution;
:class:`GridStatus` is how a set of routes is judged there (conflicts on the grid, limits from
the peak table; computed by :mod:`gcs_tau.planning.fleet`): a plan is *feasible* when it has neither.

The grid follows the motion, not the mission length: a pair is in conflict when its
closest chord approach on the grid is below ``1 + (A_i + A_j) dt^2 / 8`` PAZ units (at
least ``1 + Tuning.margin``), with ``A_i`` the candidate's own peak acceleration
(:func:`pair_thresholds`), so a slow, long mission on a coarse grid (the grid has at most
``Tuning.max_samples`` samples) keeps a threshold close to the PAZ itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.mission import Mission, law_of
from gcs_tau.planning import conflict
from gcs_tau.planning.cost import PeakTable, RouteBatch, limit_penalty, peak_table
from gcs_tau.planning.passing import PassBatch, pass_batch
from gcs_tau.planning.pso import Progress, PSOSettings
from gcs_tau.planning.timing import segment_min_time
from gcs_tau.planning.tuning import Tuning, k_bounds

Array = NDArray[np.float64]
ProgressCallback = Callable[[str, int, float, int], None]
"""``progress(stage, iteration, best_cost, conflicts_left)``, called after every PSO iteration."""


MIN_SEGMENT_SHARE = 1e-3
"""Shortest segment duration as a share of ``arrival_time`` (a zero-length leg, e.g. a via
point equal to the start, still gets a positive duration)."""


@dataclass(frozen=True)
class Route:
    """One vehicle's current solution: ``points`` (m+1, 3), absolute ``times`` (m+1,), ``k`` (m, 3).

    ``mission_point``: for every point, its index in the mission route (start, via..., goal)
    or -1 for an inserted waypoint. ``stage``: the stage that produced it. ``overlap``
    (m+1,): half-overlap (s) of the legs at each point for a ``pass`` vehicle
    (:mod:`gcs_tau.planning.passing`), None for ``stop``.
    """

    points: Array
    times: Array
    k: Array
    mission_point: tuple[int, ...]
    stage: str
    overlap: Array | None = None

    @property
    def t_start(self) -> float:
        """Start of motion (s, mission clock)."""
        return float(self.times[0])


@dataclass(frozen=True)
class Problem:
    """A mission to plan with one strategy (build it with :func:`problem_for`).

    ``law``: the strategy's tau law; ``T``: ``arrival_time`` (s); ``t`` ``(S,)``: the
    planning grid (s, mission clock); ``inv_axes`` ``(3,)``: the PAZ scaling (1/m);
    ``threshold``: the PAZ radius inflated by the interpolation margin (PAZ units);
    ``table``: the law's conservative peak table on ``[k_lo, k_hi]``, the k box searched;
    ``threshold``: also the most any pair's threshold can be (:func:`pair_thresholds`);
    ``L0``: sum of the straight route lengths (m); ``seg_tmin[i]`` ``(m_i,)``: fastest time
    of vehicle i's route segments (s), at least ``MIN_SEGMENT_SHARE * T``; ``pso``: the PSO
    settings with the mission's swarm size and IterMax; ``rng``: the one seeded generator of
    the whole planning; ``pairs``: every vehicle pair ``(i, j)``, i < j; ``accel_cap``: the
    bound of any relative acceleration within the limits (PAZ units, 1/s^2), the most a
    pair's margin uses; ``forced`` ``(n_pairs,)``: the pairs no timing or k can separate
    (:func:`forced_pairs`).
    """

    mission: Mission
    strategy: str
    law: str
    tuning: Tuning
    T: float
    t: Array
    inv_axes: Array
    threshold: float
    table: PeakTable
    L0: float
    k_lo: float
    k_hi: float
    seg_tmin: list[Array]
    pso: PSOSettings
    rng: np.random.Generator
    progress: ProgressCallback | None
    pairs: tuple[NDArray[np.intp], NDArray[np.intp]]
    accel_cap: float
    forced: NDArray[np.bool_]

    @property
    def dt(self) -> float:
        """Planning grid step (s)."""
        return float(self.t[1] - self.t[0])


def problem_for(mission: Mission, strategy: str, tuning: Tuning, progress: ProgressCallback | None) -> Problem:
    """The :class:`Problem` of ``mission`` planned with ``strategy``; its generator is seeded by the mission's seed.

    The grid step ``dt`` makes the chord bound ``A dt^2 / 8`` equal ``tuning.margin``, with
    ``A = 2 amax |(2/D, 2/D, 2/L)|`` the bound of any relative acceleration in PAZ units
    (at least 32 intervals, at most ``tuning.max_samples``).
    """
    law = law_of(strategy)
    k_lo, k_hi = k_bounds(law, tuning)
    T = mission.arrival_time
    inv = mission.paz.inverse_semi_axes
    accel = 2.0 * mission.limits.amax * float(np.linalg.norm(inv))  # |relative accel| bound, PAZ units
    dt = np.sqrt(8.0 * tuning.margin / accel)
    steps = int(np.clip(np.ceil(T / dt), 32, tuning.max_samples))
    t = np.linspace(0.0, T, steps + 1)
    threshold = 1.0 + conflict.interpolation_margin(accel, t[1] - t[0])
    table = peak_table(law, k_lo, k_hi)
    routes = [v.route for v in mission.vehicles]
    L0 = float(sum(np.linalg.norm(np.diff(r, axis=0), axis=1).sum() for r in routes)) or 1.0
    floor = MIN_SEGMENT_SHARE * T
    seg_tmin = [
        np.maximum(
            segment_min_time(np.diff(r, axis=0), mission.limits.vmax, mission.limits.amax, table, straight=strategy == "oaat"),
            floor,
        )
        for r in routes
    ]
    pso = replace(tuning.pso, particles=mission.planner.particles, iterations=mission.planner.iterations)
    pairs = conflict.all_pairs(len(mission.vehicles))
    return Problem(
        mission, strategy, law, tuning, T, t, inv, threshold, table, L0, k_lo, k_hi, seg_tmin, pso,
        np.random.default_rng(mission.planner.seed), progress, pairs, accel,
        forced_pairs([r * inv for r in routes], pairs),
    )  # fmt: skip


def forced_pairs(scaled_routes: list[Array], pairs: tuple[NDArray[np.intp], NDArray[np.intp]]) -> NDArray[np.bool_]:
    """Pairs that collide whatever their timing and k: only inserted waypoints (CR-IIW) can separate them.

    ``scaled_routes[i]`` ``(m_i+1, 3)``: vehicle i's mission route in PAZ units. A route
    all of whose points share two coordinates moves on one axis-aligned line whatever its
    k (a zero gap on an axis stays zero under Eq. 11); a route of one repeated point moves
    on every such line. Two vehicles on lines along the same axis, less than one PAZ unit
    apart across it, whose order along it differs between start and goal, must pass each
    other: at that instant they are exactly their across-distance apart, inside the PAZ.
    Returns ``(n_pairs,)`` flags in the order of ``pairs``.
    """
    a, b = pairs
    routes = scaled_routes
    fixed = np.array([[np.all(r[:, ax] == r[0, ax]) for ax in range(3)] for r in routes])  # (N, 3): axis never moves
    start = np.array([r[0] for r in routes])
    goal = np.array([r[-1] for r in routes])
    out = np.zeros(a.size, dtype=bool)
    for ax in range(3):
        others = [o for o in range(3) if o != ax]
        on_line: NDArray[np.bool_] = np.all(fixed[:, others], axis=1)  # moves along ax only (or not at all)
        cand = on_line[a] & on_line[b]
        if not cand.any():
            continue
        across = np.linalg.norm(start[a][:, others] - start[b][:, others], axis=1)
        before = np.sign(start[a, ax] - start[b, ax])
        after = np.sign(goal[a, ax] - goal[b, ax])
        out |= cand & (across < 1.0) & (before != after)
    return out


def stage_progress(prob: Problem, stage: str) -> Progress | None:
    """The PSO callback reporting ``stage`` to the problem's progress callback (None without one)."""
    progress = prob.progress
    if progress is None:
        return None
    return lambda it, cost, conflicts: progress(stage, it, cost, conflicts)


def route_batch(prob: Problem, pts: Array, times: Array, k: Array, overlap: Array | None = None) -> RouteBatch:
    """:class:`RouteBatch` of points ``(P, N, M+1, 3)``, absolute times ``(P, N, M+1)`` and k ``(P, N, M, 3)``
    (with half-overlaps ``(P, N, M+1)``: a :class:`~gcs_tau.planning.passing.PassBatch`)."""
    if overlap is not None:
        return pass_batch(prob.law, pts, times, k, overlap)
    return RouteBatch(prob.law, pts, times[..., :-1], np.diff(times, axis=-1), k)


def pad_segments(pts: Array, times: Array, k: Array, m: int) -> tuple[Array, Array, Array]:
    """Pad ``(P, G, n_seg...)`` arrays to ``m`` segments with zero-length segments at the goal."""
    extra = m - k.shape[2]
    if extra <= 0:
        return pts, times, k
    P, G = k.shape[:2]
    pts = np.concatenate([pts, np.repeat(pts[:, :, -1:], extra, axis=2)], axis=2)
    times = np.concatenate([times, times[..., -1:] + np.arange(1, extra + 1)], axis=2)
    k = np.concatenate([k, np.ones((P, G, extra, 3))], axis=2)
    return pts, times, k


def limit_penalties(prob: Problem, batch: RouteBatch) -> tuple[Array, Array, Array]:
    """The velocity and acceleration penalties ``f_v``, ``f_a`` of Eq. 16 per particle and vehicle
    ``(P, N)``, and each vehicle's peak acceleration bound ``(P, N)`` in PAZ units (1/s^2)."""
    pv, pa = batch.peaks(prob.table)
    fv, fa = limit_penalty(pv, prob.mission.limits.vmax), limit_penalty(pa, prob.mission.limits.amax)
    if isinstance(batch, PassBatch):  # via points passed farther than via_tolerance count as f_v
        fv = fv + batch.miss_penalty(prob.mission.via_tolerance)
    accel = np.sqrt(np.sum((pa.max(axis=2) * prob.inv_axes) ** 2, axis=-1))
    return fv, fa, accel


def pair_thresholds(prob: Problem, accel_a: Array, accel_b: Array) -> Array:
    """Conflict thresholds (PAZ units) of pairs whose vehicles' peak accelerations are
    ``accel_a``, ``accel_b`` (broadcast): ``1 + min(max(m_ab, margin), m_cap)`` with the
    chord bound ``m_ab = (A_a + A_b) dt^2 / 8`` and ``m_cap`` its value at the limits.

    Sound for any plan within the limits: the relative curve leaves its chord by at most
    ``m_ab`` between samples (:func:`gcs_tau.planning.conflict.interpolation_margin`), and
    beyond ``m_cap`` the plan is over the limits (penalised, infeasible) anyway. At least
    ``Tuning.margin`` is kept as a clearance: a mission whose grid meets the margin at the
    limits (every mission but the long ones) gets ``1 + m_cap``, the fixed threshold.
    """
    chord = conflict.interpolation_margin(accel_a + accel_b, prob.dt)
    margin = np.maximum(chord, prob.tuning.margin)
    return np.where(margin < prob.threshold - 1.0, 1.0 + margin, prob.threshold)  # the cap exactly


def stack_routes(routes: list[Route], m: int) -> tuple[Array, Array, Array, Array | None]:
    """Points ``(1, N, m+1, 3)``, times ``(1, N, m+1)``, k ``(1, N, m, 3)`` of ``routes``, padded to ``m`` segments,
    and their half-overlaps ``(1, N, m+1)`` (None when no route has any)."""
    pts, times, ks = [], [], []
    for r in routes:
        p, t, k = pad_segments(r.points[None, None], r.times[None, None], r.k[None, None], m)
        pts.append(p[0, 0])
        times.append(t[0, 0])
        ks.append(k[0, 0])
    overlap = None
    if any(r.overlap is not None for r in routes):
        overlap = np.stack([np.pad(np.zeros(r.times.size) if r.overlap is None else r.overlap,
                                   (0, m + 1 - r.times.size)) for r in routes])[None]
    return np.stack(pts)[None], np.stack(times)[None], np.stack(ks)[None], overlap


@dataclass
class GridStatus:
    """Conflicts and limit flags of a plan on the planning grid.

    ``C`` ``(N, N)``: symmetric conflict matrix; ``t_conflict`` ``(N, N)``: grid time of the
    closest approach of each conflicting pair (inf otherwise); ``over_limit`` ``(N,)``:
    some segment-axis over ``vmax`` or ``amax`` (peak table); ``lengths`` ``(N,)`` (m).
    """

    C: NDArray[np.bool_]
    t_conflict: Array
    over_limit: NDArray[np.bool_]
    lengths: Array

    @property
    def n_conflicts(self) -> int:
        """Conflicting pairs."""
        return int(self.C.sum() // 2)

    @property
    def feasible(self) -> bool:
        """No conflict and every vehicle within the limits."""
        return self.n_conflicts == 0 and not self.over_limit.any()
