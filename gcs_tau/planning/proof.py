"""The continuous-time proof and the minimum distance of finished trajectories (what the verifier runs).

:func:`prove_clearance` proves ``|(p_i(t) - p_j(t)) * inv_scale| >= 1`` for every pair at every
instant: the sampled chords of :mod:`gcs_tau.planning.conflict` minus the interpolation bound
from the trajectories' exact peak accelerations, each interval it cannot prove halved until it
is proven or a sample is inside. :func:`minimum_distance` finds the smallest centre distance.
Both start on the grid of :func:`sample_positions` (sample it once, pass it to both).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.planning.conflict import (
    DEFAULT_WINDOW,
    all_pairs,
    chord_min,
    closest_approach,
    interpolation_margin,
    window_boxes,
)

Array = NDArray[np.float64]

MAX_SAMPLES = 20000
"""Most samples of the initial grids of :func:`prove_clearance` and :func:`minimum_distance`:
a longer mission starts coarser (its intervals are refined where the motion needs it)."""


@dataclass(frozen=True)
class PairClearance:
    """Outcome for one pair: ``status`` is ``clear`` (proven), ``conflict`` or ``unproven``.

    ``distance``: smallest scaled distance found (a sample's, or the proven lower bound
    when unproven), ``t`` its time (s).
    """

    i: int
    j: int
    status: str
    distance: float
    t: float


@dataclass(frozen=True)
class Clearance:
    """Result of :func:`prove_clearance`: only the pairs that are not proven clear are listed."""

    problems: tuple[PairClearance, ...]
    pairs_checked: int
    intervals_refined: int

    @property
    def ok(self) -> bool:
        return not self.problems


def _steps(t_end: float, dt: float) -> int:
    """Intervals of an initial grid on ``[0, t_end]``: every ``dt`` s, at most :data:`MAX_SAMPLES` - 1."""
    return int(np.clip(np.ceil(t_end / dt), 1, MAX_SAMPLES - 1))


def _stack(trajs: Sequence[Trajectory], t: Array) -> Array:
    return np.stack([tr.state(t)[0] for tr in trajs])


def sample_positions(trajectories: Sequence[Trajectory], t_end: float, *, dt: float) -> Array:
    """Positions ``(N, S, 3)`` (m) on the initial grid of :func:`prove_clearance` and
    :func:`minimum_distance` for ``t_end`` and ``dt`` (pass them as ``positions=`` to sample once)."""
    return _stack(trajectories, np.linspace(0.0, t_end, _steps(t_end, dt) + 1))


def prove_clearance(
    trajectories: Sequence[Trajectory],
    inv_scale: Array,
    t_end: float,
    *,
    dt: float,
    window: int = DEFAULT_WINDOW,
    max_depth: int = 40,
    positions: Array | None = None,
) -> Clearance:
    """Prove ``|(p_i(t) - p_j(t)) * inv_scale| >= 1`` for all pairs and all ``t`` in [0, t_end].

    ``inv_scale`` (3,) 1/m: the PAZ's inverse semi-axes, or ``1/d`` for a distance ``d``.
    Samples every ``<= dt`` s (at most :data:`MAX_SAMPLES`: a long mission starts on a
    coarser grid, still sound, refined where the motion needs it); an interval is proven when its chord distance minus the
    interpolation bound (from the exact peak accelerations of both vehicles) is >= 1;
    otherwise it is halved (up to ``max_depth`` times). A sample with distance < 1 is
    a conflict. Trajectories hold still outside their segments, so ``[0, t_end]`` with
    ``t_end`` the arrival time covers the whole mission. ``positions``: the trajectories'
    :func:`sample_positions` for the same ``t_end`` and ``dt``, when already known.
    """
    n = len(trajectories)
    s = np.asarray(inv_scale, dtype=float)
    steps = _steps(t_end, dt)
    t = np.linspace(0.0, t_end, steps + 1)
    h = t[1] - t[0]
    acc = np.array([np.linalg.norm(tr.peak_acceleration() * s) for tr in trajectories])
    q = (_stack(trajectories, t) if positions is None else positions) * s  # (N, S, 3)
    a, b = all_pairs(n)
    problems: list[PairClearance] = []
    refined = 0
    if a.size == 0:
        return Clearance((), 0, 0)
    margin_max = float(interpolation_margin(2.0 * acc.max(), h))
    close = closest_approach(q[None], (a, b), 1.0 + margin_max, window=window)
    # candidate windows per pair (same broad phase, inflated by that pair's margin)
    lo, hi = window_boxes(q, window)
    for k in np.flatnonzero(np.isfinite(close.distance[0])):
        i, j = int(a[k]), int(b[k])
        A = acc[i] + acc[j]
        reach = 1.0 + interpolation_margin(A, h)
        wins = np.flatnonzero(np.all((lo[i] - hi[j] < reach) & (lo[j] - hi[i] < reach), axis=-1))
        ints = np.unique(np.minimum((wins[:, None] * window + np.arange(window)[None, :]).ravel(), steps - 1))
        t0, t1 = t[ints], t[ints + 1]
        r0 = q[i, ints] - q[j, ints]
        r1 = q[i, ints + 1] - q[j, ints + 1]
        result = _prove_intervals(trajectories[i], trajectories[j], s, A, t0, t1, r0, r1, max_depth)
        refined += result[1]
        if result[0] is not None:
            problems.append(PairClearance(i, j, *result[0]))
    return Clearance(tuple(problems), int(a.size), refined)


def _prove_intervals(
    ti: Trajectory,
    tj: Trajectory,
    s: Array,
    A: float,
    t0: Array,
    t1: Array,
    r0: Array,
    r1: Array,
    max_depth: int,
) -> tuple[tuple[str, float, float] | None, int]:
    """Adaptive proof on a set of intervals; returns ((status, distance, t) | None, refinements)."""
    refined = 0
    # a sample inside the PAZ is a conflict
    d0 = np.sqrt(np.sum(r0 * r0, axis=1))
    d1 = np.sqrt(np.sum(r1 * r1, axis=1))
    inside = np.concatenate([d0, d1]) < 1.0
    if np.any(inside):
        ts = np.concatenate([t0, t1])
        ds = np.concatenate([d0, d1])
        m = int(np.argmin(ds))
        return ("conflict", float(ds[m]), float(ts[m])), refined
    for _ in range(max_depth + 1):
        h = t1 - t0
        dc, tau = chord_min(r0, r1)
        lb = dc - A * h * h / 8.0
        todo = lb < 1.0
        if not np.any(todo):
            return None, refined
        t0, t1, r0, r1 = t0[todo], t1[todo], r0[todo], r1[todo]
        tm = 0.5 * (t0 + t1)
        rm = (ti.state(tm)[0] - tj.state(tm)[0]) * s
        refined += tm.size
        dm = np.sqrt(np.sum(rm * rm, axis=1))
        if np.any(dm < 1.0):
            m = int(np.argmin(dm))
            return ("conflict", float(dm[m]), float(tm[m])), refined
        if tm.size > 200000:  # pragma: no cover - pathological; report rather than explode
            break
        t0, t1 = np.concatenate([t0, tm]), np.concatenate([tm, t1])
        r0, r1 = np.concatenate([r0, rm]), np.concatenate([rm, r1])
    h = t1 - t0
    dc, tau = chord_min(r0, r1)
    lb = dc - A * h * h / 8.0
    m = int(np.argmin(lb))
    return ("unproven", float(lb[m]), float(t0[m] + tau[m] * h[m])), refined


def minimum_distance(
    trajectories: Sequence[Trajectory],
    t_end: float,
    *,
    dt: float,
    refine: int = 4,
    window: int = DEFAULT_WINDOW,
    positions: Array | None = None,
) -> tuple[float, float, tuple[int, int]]:
    """Smallest Euclidean centre distance over [0, t_end]: ``(value m, t s, (i, j))``.

    Sampled every ``<= dt`` (at most :data:`MAX_SAMPLES` samples); the broad phase (with a reach that grows until some pair is
    found) picks the closest pairs by their chord distance, then each of the closest ones
    is refined ``refine`` times by dense resampling around its closest interval
    (accurate to far below a millimetre), unless its chord bound (the trajectories' peak
    accelerations) proves it farther than the closest pair refined so far. ``positions``: as
    :func:`prove_clearance`'s.
    """
    n = len(trajectories)
    if n < 2:
        return float("inf"), 0.0, (0, 0)
    steps = _steps(t_end, dt)
    t = np.linspace(0.0, t_end, steps + 1)
    q = (_stack(trajectories, t) if positions is None else positions)[None]  # (1, N, S, 3) m
    a, b = all_pairs(n)
    extent = float(np.ptp(q.reshape(-1, 3), axis=0).max()) + 1.0
    reach = 4.0
    while True:
        close = closest_approach(q, (a, b), reach, window=window)
        if np.isfinite(close.distance).any() or reach > extent:
            break
        reach *= 4.0
    dist, where = close.distance[0], close.interval[0]
    best = (np.inf, 0.0, (0, 0))
    h = t[1] - t[0]
    acc: Array | None = None
    for k in np.argsort(dist, kind="stable")[: min(8, a.size)]:
        if not np.isfinite(dist[k]):
            break
        i, j = int(a[k]), int(b[k])
        if np.isfinite(best[0]):
            # the pair comes no closer than its chord distance (the windows beyond reach at least
            # reach) minus the chord bound: if that is beyond the best, refining cannot win
            if acc is None:
                acc = np.array([np.linalg.norm(tr.peak_acceleration()) for tr in trajectories]) * (1.0 + 1e-6)
            if min(float(dist[k]), reach) - interpolation_margin(acc[i] + acc[j], h) > best[0] + 1e-9:
                continue
        tc, half, val = t[where[k]] + 0.5 * h, h, np.inf
        for _ in range(refine):
            tt = np.linspace(max(tc - half, 0.0), min(tc + half, t_end), 65)
            dd = np.linalg.norm(trajectories[i].state(tt)[0] - trajectories[j].state(tt)[0], axis=1)
            m2 = int(np.argmin(dd))
            if dd[m2] <= val:
                val, tc = float(dd[m2]), float(tt[m2])
            half = 2.0 * (tt[1] - tt[0])
        if val < best[0]:
            best = (val, tc, (i, j))
    return best
