"""tau-H-PSO: global PSO, then CR-DST (Alg. 2), then CR-IIW (Alg. 3); four strategies.

Pure numerical core (no I/O). :func:`plan_mission` turns a :class:`~gcs_tau.core.mission.Mission`
into a :class:`~gcs_tau.planning.planfile.Plan` whose every vehicle reaches its goal exactly at
``arrival_time``, through its ``via`` points in order.

Decision variables of one vehicle (all normalised into the k box by Eq. 18):
``[t_s] [T_1..T_M] [waypoints] [k]`` — the delayed start (CR stages, and ``oaat``
globally), the raw segment durations when the route has several segments (rescaled to
fill ``T - t_s`` exactly; Eq. 15 is the cost's ``f_T``), inserted waypoints (CR-IIW),
and the coupling coefficients (3 per segment; 1 per segment for ``oaat``, whose
segments are straight lines).

Stages (the first that gives a feasible plan wins):

- ``global``: one PSO over every vehicle's parameters (no delays, except ``oaat``
  whose global stage optimises delays too: the paper's "global OAAT-PSO is a
  combination of the global optimisation and CR-DST").
- ``cr-dst``: while conflicts remain, the not-yet-replanned vehicle with the most
  conflicts gets a local PSO over ``t_s``, its durations and ``k``, the other vehicles
  fixed; its new trajectory is kept if it has no conflict left. Skipped for ``oaat``.
- ``cr-iiw``: the same with ``N_w = 1, 2, ... max_waypoints`` waypoints inserted into
  the route segment where the vehicle's first conflict happens.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core import tau
from gcs_tau.core.errors import InputError
from gcs_tau.core.mission import STRATEGIES, Mission, law_of, with_planner
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning import conflict
from gcs_tau.planning.cost import (
    CostWeights,
    PeakTable,
    RouteBatch,
    collision_penalty,
    limit_penalty,
    peak_table,
    total_cost,
)
from gcs_tau.planning.planfile import STAGES, Plan
from gcs_tau.planning.pso import Evaluation, Normalisation, PSOSettings, minimize

__all__ = [
    "STAGES",
    "STRATEGIES",
    "TIME_QUANTUM",
    "Tuning",
    "build_trajectory",
    "k_bounds",
    "law_of",
    "plan_mission",
    "precheck_timing",
    "segment_min_time",
]

Array = NDArray[np.float64]
ProgressCallback = Callable[[str, int, float, int], None]


@dataclass(frozen=True)
class Tuning:
    """Planner constants (defaults documented in ``docs/plan-format.md`` and the module doc).

    ``k_low``: smallest k searched; ``k_high_open``: largest k for the open ranges of
    tau-G/tau-J (tau-H searches up to its closed bound 1); ``margin``: target
    interpolation margin in PAZ units (sets the planning time step); ``max_waypoints``:
    the largest ``N_w`` of CR-IIW; ``max_samples``: cap of the planning grid (longer
    missions get a coarser grid and a proportionally larger margin: still sound);
    ``seed_initial``: put one deterministic particle in
    every swarm (straight lines for the global stage, the current trajectory for the
    CR stages) so no stage returns worse than its starting point; ``pso``: the constants
    of Eq. 17 and the termination patience (its ``particles``/``iterations`` are replaced
    by the mission's planner settings).
    """

    weights: CostWeights = field(default_factory=CostWeights)
    k_low: float = 0.05
    k_high_open: float = 0.495
    margin: float = 0.02
    max_waypoints: int = 3
    seed_initial: bool = True
    window: int = conflict.DEFAULT_WINDOW
    max_samples: int = 2000
    pso: PSOSettings = field(default_factory=PSOSettings)


def k_bounds(law: str, tuning: Tuning) -> tuple[float, float]:
    """The k box searched for ``law``: ``[k_low, 1]`` for tau-H, ``[k_low, k_high_open]`` otherwise."""
    return (tuning.k_low, 1.0 if tau.K_RANGE[law].high_closed else tuning.k_high_open)


# --------------------------------------------------------------------------- timing pre-check


def segment_min_time(delta: Array, limits_v: float, limits_a: float, table: PeakTable, *, straight: bool) -> Array:
    """Shortest duration (s) of rest-to-rest segments ``delta`` ``(..., 3)`` within the limits.

    Per axis the duration needed with coefficient k is ``max(|d| pv(k)/vmax,
    sqrt(|d| pa(k)/amax))``; with ``straight`` the same k serves every axis (minimised
    jointly), otherwise each axis takes its best k.
    """
    d = np.abs(np.asarray(delta, dtype=float))[..., None, :]  # (..., 1, 3)
    pv = table.pv[:, None]
    pa = table.pa[:, None]
    need = np.maximum(d * pv / limits_v, np.sqrt(d * pa / limits_a))  # (..., G, 3)
    if straight:
        return need.max(axis=-1).min(axis=-1)
    return need.min(axis=-2).max(axis=-1)


def _exact_table(law: str, tuning: Tuning) -> PeakTable:
    lo, hi = k_bounds(law, tuning)
    k = np.linspace(lo, hi, 1025)
    pv, pa = tau.peak_factors_sampled(law, k)  # never above the exact peaks: a lower bound of the time
    return PeakTable(law, k, pv, pa)


def precheck_timing(mission: Mission, strategy: str, tuning: Tuning | None = None) -> None:
    """Raise ``InputError`` if ``arrival_time`` is too short for some vehicle's route.

    The bound is the fastest admissible trajectory of the strategy's law on every route
    segment (the vehicle stops at each via point): per axis for the tau laws, on the
    straight line for ``oaat``.
    """
    tuning = tuning or Tuning()
    law = law_of(strategy)
    table = _exact_table(law, tuning)
    problems = []
    for i, v in enumerate(mission.vehicles):
        route = v.route
        tmin = segment_min_time(
            np.diff(route, axis=0), mission.limits.vmax, mission.limits.amax, table, straight=strategy == "oaat"
        )
        need = float(tmin.sum())
        if need > mission.arrival_time * (1.0 + 1e-9):
            worst = int(np.argmax(tmin))
            names = ["start"] + [f"via[{j}]" for j in range(len(v.via))] + ["goal"]
            problems.append(
                f"vehicles[{i}] ({v.id!r}): arrival_time {mission.arrival_time:g} s is too short; even the fastest "
                f"{'straight ' if strategy == 'oaat' else ''}{law} trajectory through its route needs {need:.3g} s "
                f"within vmax={mission.limits.vmax:g} m/s, amax={mission.limits.amax:g} m/s^2 "
                f"(longest leg {names[worst]} -> {names[worst + 1]}: {tmin[worst]:.3g} s)"
            )
    if problems:
        raise InputError("arrival_time: " + ("\n  ".join([""] + problems) if len(problems) > 1 else problems[0]))


# --------------------------------------------------------------------------- routes and layouts


@dataclass(frozen=True)
class Route:
    """One vehicle's current solution: ``points`` (m+1, 3), absolute ``times`` (m+1,), ``k`` (m, 3).

    ``mission_point``: for every point, its index in the mission route (start, via..., goal)
    or -1 for an inserted waypoint. ``stage``: the stage that produced it.
    """

    points: Array
    times: Array
    k: Array
    mission_point: tuple[int, ...]
    stage: str

    @property
    def t_start(self) -> float:
        return float(self.times[0])


@dataclass(frozen=True)
class Layout:
    """Decision variables of a group of ``G`` vehicles sharing one structure.

    ``base`` ``(G, n_pts, 3)``: route points, NaN at the free waypoint slots ``free``.
    Variables per vehicle, in order: ``[t_s]`` if ``delay``, ``n_seg`` raw durations if
    ``n_seg > 1``, ``3 * len(free)`` waypoint coordinates, ``n_seg * axes_k`` k values.
    ``norm``: Eq. 18 per variable, arrays ``(G, D)``.
    """

    vehicles: tuple[int, ...]
    base: Array
    free: tuple[int, ...]
    delay: bool
    axes_k: int
    norm: Normalisation
    mission_point: tuple[int, ...]

    @property
    def n_seg(self) -> int:
        return self.base.shape[1] - 1

    @property
    def size(self) -> int:
        """Variables per vehicle."""
        return int(self.delay) + (self.n_seg if self.n_seg > 1 else 0) + 3 * len(self.free) + self.n_seg * self.axes_k

    def decode(self, z: Array, T: float) -> tuple[Array, Array, Array, Array]:
        """Normalised ``z`` ``(P, G, D)`` -> points ``(P,G,n_pts,3)``, times ``(P,G,n_pts)``,
        k ``(P,G,n_seg,3)``, f_T ``(P,G)``."""
        x = self.norm.inverse(z)
        P, G = x.shape[:2]
        o = 0
        if self.delay:
            ts = x[..., 0]
            o = 1
        else:
            ts = np.zeros((P, G))
        avail = T - ts
        m = self.n_seg
        if m > 1:
            raw = x[..., o : o + m]
            o += m
            total = raw.sum(axis=-1)
            dur = raw * (avail / total)[..., None]
            f_T = np.abs(total - avail) / T
        else:
            dur = avail[..., None]
            f_T = np.zeros((P, G))
        pts = np.broadcast_to(self.base, (P,) + self.base.shape).copy()
        if self.free:
            w = x[..., o : o + 3 * len(self.free)].reshape(P, G, len(self.free), 3)
            pts[:, :, list(self.free)] = w
            o += 3 * len(self.free)
        k = x[..., o : o + m * self.axes_k].reshape(P, G, m, self.axes_k)
        if self.axes_k == 1:
            k = np.repeat(k, 3, axis=-1)
        times = np.concatenate([ts[..., None], ts[..., None] + np.cumsum(dur, axis=-1)], axis=-1)
        times[..., -1] = T
        return pts, times, k, f_T


@dataclass
class _Context:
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


def _context(mission: Mission, strategy: str, tuning: Tuning, progress: ProgressCallback | None) -> _Context:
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
    seg_tmin = [
        segment_min_time(np.diff(r, axis=0), mission.limits.vmax, mission.limits.amax, table, straight=strategy == "oaat")
        for r in routes
    ]
    pso = replace(tuning.pso, particles=mission.planner.particles, iterations=mission.planner.iterations)
    return _Context(
        mission, strategy, law, tuning, T, t, inv, threshold, table, L0, k_lo, k_hi, seg_tmin, pso,
        np.random.default_rng(mission.planner.seed), progress, conflict.all_pairs(len(mission.vehicles)),
    )  # fmt: skip


def _layout(
    ctx: _Context,
    vehicles: list[int],
    *,
    delay: bool,
    insert: tuple[int, int] = (-1, 0),
) -> Layout:
    """Layout of ``vehicles`` (same route structure). ``insert = (segment, n)``: n waypoints
    inserted into mission segment ``segment``."""
    routes = np.stack([ctx.mission.vehicles[i].route for i in vehicles])  # (G, n_pts, 3)
    seg, n_way = insert
    mission_point = list(range(routes.shape[1]))
    tmin = np.stack([ctx.seg_tmin[i] for i in vehicles])  # (G, m)
    free: tuple[int, ...] = ()
    way_lo = way_hi = np.zeros((len(vehicles), 0, 3))
    if n_way > 0:
        a, b = routes[:, seg], routes[:, seg + 1]
        pad = 2.0 * max(ctx.mission.paz.diameter, ctx.mission.paz.height) + 0.25 * np.linalg.norm(b - a, axis=-1)
        lo = np.minimum(a, b) - pad[:, None]
        hi = np.maximum(a, b) + pad[:, None]
        if ctx.mission.geofence is not None:
            lo = np.maximum(lo, ctx.mission.geofence.min)
            hi = np.minimum(hi, ctx.mission.geofence.max)
        way_lo = np.repeat(lo[:, None], n_way, axis=1)
        way_hi = np.repeat(hi[:, None], n_way, axis=1)
        nan = np.full((len(vehicles), n_way, 3), np.nan)
        routes = np.concatenate([routes[:, : seg + 1], nan, routes[:, seg + 1 :]], axis=1)
        free = tuple(range(seg + 1, seg + 1 + n_way))
        mission_point = mission_point[: seg + 1] + [-1] * n_way + mission_point[seg + 1 :]
        sub = np.full((len(vehicles), n_way + 1), 0.02 * ctx.T)
        tmin = np.concatenate([tmin[:, :seg], sub, tmin[:, seg + 1 :]], axis=1)
    m = routes.shape[1] - 1
    axes_k = 1 if ctx.strategy == "oaat" else 3
    lo_parts, hi_parts = [], []
    G = len(vehicles)
    if delay:
        slack = np.maximum(ctx.T - np.stack([ctx.seg_tmin[i] for i in vehicles]).sum(axis=1), 0.0)
        lo_parts.append(np.zeros((G, 1)))
        hi_parts.append(slack[:, None])
    if m > 1:
        lo_parts.append(np.minimum(tmin, ctx.T))
        hi_parts.append(np.full((G, m), ctx.T))
    if n_way > 0:
        lo_parts.append(way_lo.reshape(G, -1))
        hi_parts.append(way_hi.reshape(G, -1))
    lo_parts.append(np.full((G, m * axes_k), ctx.k_lo))
    hi_parts.append(np.full((G, m * axes_k), ctx.k_hi))
    norm = Normalisation.between(np.concatenate(lo_parts, axis=1), np.concatenate(hi_parts, axis=1), ctx.k_lo, ctx.k_hi)
    return Layout(tuple(vehicles), routes, free, delay, axes_k, norm, tuple(mission_point))


def _encode(layout: Layout, ts: Array, dur: Array, way: Array, k: Array) -> Array:
    """Physical parameters (per vehicle, ``(G, ...)``) -> normalised ``(G, D)``."""
    parts = []
    if layout.delay:
        parts.append(ts[:, None])
    if layout.n_seg > 1:
        parts.append(dur)
    if layout.free:
        parts.append(way.reshape(way.shape[0], -1))
    kk = k[..., :1] if layout.axes_k == 1 else k
    parts.append(kk.reshape(kk.shape[0], -1))
    return layout.norm.forward(np.concatenate(parts, axis=1))


def _batch(ctx: _Context, pts: Array, times: Array, k: Array) -> RouteBatch:
    return RouteBatch(ctx.law, pts, times[..., :-1], np.diff(times, axis=-1), k)


def _pad(pts: Array, times: Array, k: Array, m: int) -> tuple[Array, Array, Array]:
    """Pad ``(P, G, n_seg...)`` arrays to ``m`` segments with zero-length segments at the goal."""
    extra = m - k.shape[2]
    if extra <= 0:
        return pts, times, k
    P, G = k.shape[:2]
    pts = np.concatenate([pts, np.repeat(pts[:, :, -1:], extra, axis=2)], axis=2)
    times = np.concatenate([times, times[..., -1:] + np.arange(1, extra + 1)], axis=2)
    k = np.concatenate([k, np.ones((P, G, extra, 3))], axis=2)
    return pts, times, k


def _limits(ctx: _Context, batch: RouteBatch) -> tuple[Array, Array]:
    pv, pa = batch.peaks(ctx.table)
    return limit_penalty(pv, ctx.mission.limits.vmax), limit_penalty(pa, ctx.mission.limits.amax)


# --------------------------------------------------------------------------- stages


def _route_arrays(routes: list[Route], m: int) -> tuple[Array, Array, Array]:
    pts, times, ks = [], [], []
    for r in routes:
        p, t, k = _pad(r.points[None, None], r.times[None, None], r.k[None, None], m)
        pts.append(p[0, 0])
        times.append(t[0, 0])
        ks.append(k[0, 0])
    return np.stack(pts)[None], np.stack(times)[None], np.stack(ks)[None]


@dataclass
class _Status:
    """Conflicts and limit flags of the current plan (planning grid)."""

    C: NDArray[np.bool_]
    t_conflict: Array  # (N, N) time of the closest approach of conflicting pairs
    over_limit: NDArray[np.bool_]
    lengths: Array

    @property
    def n_conflicts(self) -> int:
        return int(self.C.sum() // 2)

    @property
    def feasible(self) -> bool:
        return self.n_conflicts == 0 and not self.over_limit.any()


def _status(ctx: _Context, routes: list[Route]) -> _Status:
    m = max(r.k.shape[0] for r in routes)
    batch = _batch(ctx, *_route_arrays(routes, m))
    q = batch.positions(ctx.t) * ctx.inv_axes
    close = conflict.closest_approach(q, ctx.pairs, ctx.threshold, window=ctx.tuning.window)
    flags = close.distance[0] < ctx.threshold
    n = len(routes)
    C = conflict.conflict_matrix(flags, ctx.pairs, n)
    tc = np.full((n, n), np.inf)
    a, b = ctx.pairs
    tt = np.where(flags, ctx.t[np.maximum(close.interval[0], 0)], np.inf)
    tc[a, b] = tt
    tc[b, a] = tt
    fv, fa = _limits(ctx, batch)
    return _Status(C, tc, (fv[0] > 0.0) | (fa[0] > 0.0), batch.lengths()[0])


def _routes_from(layout: Layout, z: Array, ctx: _Context, stage: str) -> list[Route]:
    pts, times, k, _ = layout.decode(z[None], ctx.T)
    return [Route(pts[0, g], times[0, g], k[0, g], layout.mission_point, stage) for g in range(len(layout.vehicles))]


def _global_stage(ctx: _Context) -> tuple[list[Route], dict[str, Any]]:
    n = len(ctx.mission.vehicles)
    delay = ctx.strategy == "oaat"
    groups: dict[int, list[int]] = {}
    for i, v in enumerate(ctx.mission.vehicles):
        groups.setdefault(len(v.via), []).append(i)
    layouts = [_layout(ctx, idx, delay=delay) for _, idx in sorted(groups.items())]
    sizes = [lay.size * len(lay.vehicles) for lay in layouts]
    offsets = np.cumsum([0] + sizes)
    m_max = max(lay.n_seg for lay in layouts)
    order = np.argsort(np.concatenate([lay.vehicles for lay in layouts]), kind="stable")

    def decode_all(z: Array) -> tuple[RouteBatch, Array]:
        P = z.shape[0]
        parts = []
        f_T = np.zeros(P)
        for lay, o, s in zip(layouts, offsets[:-1], sizes):
            pts, times, k, ft = lay.decode(z[:, o : o + s].reshape(P, len(lay.vehicles), lay.size), ctx.T)
            parts.append(_pad(pts, times, k, m_max))
            f_T += ft.sum(axis=1)
        pts = np.concatenate([p[0] for p in parts], axis=1)[:, order]
        times = np.concatenate([p[1] for p in parts], axis=1)[:, order]
        k = np.concatenate([p[2] for p in parts], axis=1)[:, order]
        return _batch(ctx, pts, times, k), f_T

    def objective(z: Array) -> Evaluation:
        batch, f_T = decode_all(z)
        q = batch.positions(ctx.t) * ctx.inv_axes
        close = conflict.closest_approach(q, ctx.pairs, ctx.threshold, window=ctx.tuning.window)
        f_c, flags = collision_penalty(close.distance, ctx.threshold)
        fv, fa = _limits(ctx, batch)
        fv, fa = fv.sum(axis=1), fa.sum(axis=1)
        cost = total_cost(batch.lengths().sum(axis=1), f_c, fv, fa, f_T, ctx.L0, ctx.tuning.weights)
        nconf = flags.sum(axis=1)
        return Evaluation(cost, (nconf == 0) & (fv == 0.0) & (fa == 0.0), nconf)

    lo = np.full(offsets[-1], ctx.k_lo)
    hi = np.full(offsets[-1], ctx.k_hi)
    initial = None
    if ctx.tuning.seed_initial:
        blocks = []
        for lay in layouts:
            G = len(lay.vehicles)
            tmin = np.stack([ctx.seg_tmin[i] for i in lay.vehicles])
            dur = ctx.T * tmin / np.where(tmin.sum(axis=1, keepdims=True) > 0, tmin.sum(axis=1, keepdims=True), 1.0)
            dur = np.where(tmin.sum(axis=1, keepdims=True) > 0, dur, ctx.T / lay.n_seg)
            k = np.full((G, lay.n_seg, 3), ctx.k_hi)
            blocks.append(_encode(lay, np.zeros(G), dur, np.zeros((G, 0, 3)), k).ravel())
        initial = np.concatenate(blocks)[None]
    cb = None if ctx.progress is None else (lambda it, c, nc: ctx.progress("global", it, c, nc))
    res = minimize(objective, lo, hi, ctx.pso, ctx.rng, initial=initial, callback=cb)
    routes: list[Route | None] = [None] * n
    for lay, o, s in zip(layouts, offsets[:-1], sizes):
        z = res.x[o : o + s].reshape(len(lay.vehicles), lay.size)
        for g, r in enumerate(_routes_from(lay, z, ctx, "global")):
            routes[lay.vehicles[g]] = r
    info = {"iterations": res.iterations, "history": list(res.history), "cost": res.cost}
    return [r for r in routes if r is not None], info


def _local(
    ctx: _Context,
    routes: list[Route],
    i: int,
    stage: str,
    layout: Layout,
    seed_z: Array | None,
    others_conflicts: int,
) -> tuple[Route | None, int]:
    """Local PSO for vehicle ``i`` (others fixed). Returns (new route if feasible, iterations)."""
    others = [j for j in range(len(routes)) if j != i]
    m = max(routes[j].k.shape[0] for j in others)
    fixed = _batch(ctx, *_route_arrays([routes[j] for j in others], m))
    qf = fixed.positions(ctx.t)[0] * ctx.inv_axes  # (F, S, 3)
    boxes = conflict.window_boxes(qf, ctx.tuning.window)

    def objective(z: Array) -> Evaluation:
        pts, times, k, f_T = layout.decode(z[:, None, :], ctx.T)
        batch = _batch(ctx, pts, times, k)
        qm = batch.positions(ctx.t)[:, 0] * ctx.inv_axes
        close = conflict.closest_to_fixed(qm, qf, ctx.threshold, window=ctx.tuning.window, fixed_boxes=boxes)
        f_c, flags = collision_penalty(close.distance, ctx.threshold)
        fv, fa = _limits(ctx, batch)
        cost = total_cost(batch.lengths()[:, 0], f_c, fv[:, 0], fa[:, 0], f_T[:, 0], ctx.L0, ctx.tuning.weights)
        nconf = flags.sum(axis=1)
        return Evaluation(cost, (nconf == 0) & (fv[:, 0] == 0.0) & (fa[:, 0] == 0.0), nconf + others_conflicts)

    lo = np.full(layout.size, ctx.k_lo)
    hi = np.full(layout.size, ctx.k_hi)
    cb = None if ctx.progress is None else (lambda it, c, nc: ctx.progress(stage, it, c, nc))
    initial = seed_z[None] if (seed_z is not None and ctx.tuning.seed_initial) else None
    res = minimize(objective, lo, hi, ctx.pso, ctx.rng, initial=initial, callback=cb)
    if not res.feasible:
        return None, res.iterations
    return _routes_from(layout, res.x[None], ctx, stage)[0], res.iterations


def _pick(status: _Status, done: set[int]) -> int | None:
    """Vehicle with the most conflicts (then over a limit) not yet replanned; lowest index on ties."""
    counts = status.C.sum(axis=1) + status.over_limit.astype(int)
    best, best_count = None, 0
    for i, c in enumerate(counts.tolist()):
        if i not in done and c > best_count:
            best, best_count = i, c
    return best


def _resolve(
    ctx: _Context,
    routes: list[Route],
    stage: str,
    prepare: Callable[[int, Route, _Status], tuple[Layout, Array | None]],
) -> tuple[list[Route], int, _Status]:
    """The inner loop of Alg. 2 and Alg. 3: replan the vehicle with the most conflicts (each
    at most once) by a local PSO on ``prepare(i, route, status) -> (layout, seed)``; keep
    the new trajectory only if it is feasible; stop when the plan is feasible or every
    conflicting vehicle has been replanned."""
    routes = list(routes)
    done: set[int] = set()
    iters = 0
    status = _status(ctx, routes)
    while not status.feasible:
        i = _pick(status, done)
        if i is None:
            break
        done.add(i)
        layout, seed = prepare(i, routes[i], status)
        own = int(status.C[i].sum())
        new, it = _local(ctx, routes, i, stage, layout, seed, status.n_conflicts - own)
        iters += it
        if new is not None:
            routes[i] = new
            status = _status(ctx, routes)
    return routes, iters, status


def _cr_dst(ctx: _Context, routes: list[Route]) -> tuple[list[Route], int]:
    """Alg. 2: delayed start, new durations and k for one conflicting vehicle at a time."""

    def prepare(i: int, r: Route, status: _Status) -> tuple[Layout, Array | None]:
        lay = _layout(ctx, [i], delay=True)
        if len(r.mission_point) != lay.base.shape[1]:
            return lay, None
        return lay, _encode(lay, np.array([r.t_start]), np.diff(r.times)[None], np.zeros((1, 0, 3)), r.k[None])[0]

    routes, iters, _ = _resolve(ctx, routes, "cr-dst", prepare)
    return routes, iters


def _mission_segment(route: Route, t: float) -> int:
    """Index of the mission route segment the vehicle flies at time ``t``."""
    j = int(np.clip(np.searchsorted(route.times, t, side="right") - 1, 0, len(route.times) - 2))
    mp = np.asarray(route.mission_point[: j + 1])
    return int(max(mp.max(), 0))


def _cr_iiw(ctx: _Context, routes: list[Route]) -> tuple[list[Route], int]:
    """Alg. 3: N_w = 1, 2, ... waypoints inserted into the leg of the vehicle's first conflict."""
    iters = 0
    for n_way in range(1, ctx.tuning.max_waypoints + 1):

        def prepare(i: int, r: Route, status: _Status, n_way: int = n_way) -> tuple[Layout, Array | None]:
            t_first = float(np.min(status.t_conflict[i])) if status.C[i].any() else 0.0
            seg = _mission_segment(r, t_first if np.isfinite(t_first) else 0.0)
            lay = _layout(ctx, [i], delay=True, insert=(seg, n_way))
            return lay, _iiw_seed(ctx, lay, r, seg, n_way)

        routes, it, status = _resolve(ctx, routes, "cr-iiw", prepare)
        iters += it
        if status.feasible:
            break
    return routes, iters


def _iiw_seed(ctx: _Context, lay: Layout, route: Route, seg: int, n_way: int) -> Array:
    """Start particle for CR-IIW: the mission route with the waypoints on the segment's chord."""
    mission_route = ctx.mission.vehicles[lay.vehicles[0]].route
    a, b = mission_route[seg], mission_route[seg + 1]
    frac = np.arange(1, n_way + 1) / (n_way + 1)
    way = a[None] + frac[:, None] * (b - a)[None]
    m_mission = len(mission_route) - 1
    ts = route.t_start
    share = (ctx.T - ts) * np.ones(m_mission) / m_mission
    dur = np.concatenate([share[:seg], np.full(n_way + 1, share[seg] / (n_way + 1)), share[seg + 1 :]])
    k = np.full((lay.n_seg, 3), ctx.k_hi)
    return _encode(lay, np.array([ts]), dur[None], way[None], k[None])[0]


# --------------------------------------------------------------------------- public API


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
    from gcs_tau.planning.verify import plan_metrics, verify_plan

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
    ctx = _context(mission, strat, tuning, progress)
    wall: dict[str, float] = {}
    iterations_used: dict[str, int] = {}
    t0 = time.perf_counter()
    routes, info = _global_stage(ctx)
    wall["global"] = time.perf_counter() - t0
    iterations_used["global"] = info["iterations"]
    stage = "global"
    status = _status(ctx, routes)
    if not status.feasible and strat != "oaat" and "cr-dst" in stages:
        t0 = time.perf_counter()
        routes, it = _cr_dst(ctx, routes)
        wall["cr-dst"] = time.perf_counter() - t0
        iterations_used["cr-dst"] = it
        stage = "cr-dst"
        status = _status(ctx, routes)
    if not status.feasible and "cr-iiw" in stages:
        t0 = time.perf_counter()
        routes, it = _cr_iiw(ctx, routes)
        wall["cr-iiw"] = time.perf_counter() - t0
        iterations_used["cr-iiw"] = it
        stage = "cr-iiw"
        status = _status(ctx, routes)
    trajectories = {
        v.id: build_trajectory(ctx.law, r.points, r.times, r.k) for v, r in zip(mission.vehicles, routes)
    }
    metrics: dict[str, Any] = {
        "global_cost_history": info["history"],
        "iterations": iterations_used,
        "vehicle_stage": {v.id: r.stage for v, r in zip(mission.vehicles, routes)},
        "conflicts_left": status.n_conflicts,
        "planning_grid": {"samples": int(ctx.t.size), "dt": float(ctx.t[1] - ctx.t[0]), "threshold": ctx.threshold},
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
