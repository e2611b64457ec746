"""PAZ conflict detection (Eq. 13): broad phase, sampled narrow phase, the chord bound.

Work in *scaled* coordinates ``q = p * (2/D, 2/D, 2/L)`` (see
:attr:`gcs_tau.core.mission.Paz.inverse_semi_axes`): the PAZ of Eq. 13 becomes the unit
sphere, so vehicles ``i`` and ``j`` conflict at time ``t`` iff ``|q_i(t) - q_j(t)| < 1``
(spherical PAZ when D = L). The same machinery with the scale ``1/d`` checks a
Euclidean distance ``d`` (the physical safe distance).

Between two samples ``h`` apart, a C^2 relative motion ``r(t)`` deviates from the chord
joining its sampled ends by at most ``A h^2 / 8``, where ``A`` bounds ``|r''|`` (linear
interpolation error). So the chord's closest approach minus ``A h^2 / 8`` is a proven
lower bound of the true distance on that interval. The planner uses this with ``A``
from the acceleration limits (sound for every plan that respects ``amax``); the
verifier (:func:`gcs_tau.planning.proof.prove_clearance`) uses the trajectories' exact peak
accelerations and halves every interval it cannot prove until it is proven or a sample is inside.

Broad phase: samples are grouped in windows of ``window`` intervals; the chords of a
window lie in the axis-aligned box of its samples, so a pair whose boxes are more than
``reach`` apart on some axis in a window cannot conflict there and is never looked at
sample by sample. Work grows with the number of close (pair, window) combinations,
not with pairs x samples.

Shapes: ``P`` particles (candidate plans), ``N`` vehicles, ``S`` samples, pairs
``(a, b)`` index arrays with ``a < b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

DEFAULT_WINDOW = 8
"""Intervals per broad-phase window."""


def all_pairs(n: int) -> tuple[IntArray, IntArray]:
    """Index arrays ``(a, b)`` of every unordered pair ``a < b`` of ``n`` vehicles (row order)."""
    a, b = np.triu_indices(n, 1)
    return a.astype(np.intp), b.astype(np.intp)


def chord_min(r0: Array, r1: Array) -> tuple[Array, Array]:
    """Closest approach to the origin of the segments ``r0 -> r1`` (``(..., 3)`` each).

    Returns ``(distance, tau)``, each ``(...,)``, with ``tau`` in [0, 1] the fraction of
    the segment where the minimum is reached.
    """
    d = r1 - r0
    dd = np.einsum("...i,...i->...", d, d)
    rd = np.einsum("...i,...i->...", r0, d)
    safe = np.where(dd > 0.0, dd, 1.0)
    tau = np.where(dd > 0.0, np.clip(-rd / safe, 0.0, 1.0), 0.0)
    c = r0 + tau[..., None] * d
    return np.sqrt(np.einsum("...i,...i->...", c, c)), tau


def _window_index(n_samples: int, window: int) -> IntArray:
    """``(n_windows, window + 1)`` sample indices; the last window is padded with the last sample."""
    n_int = max(n_samples - 1, 1)
    n_win = -(-n_int // window)
    idx = np.arange(n_win)[:, None] * window + np.arange(window + 1)[None, :]
    return np.minimum(idx, n_samples - 1)


@dataclass(frozen=True)
class Closest:
    """Closest sampled approach per (particle, pair) in scaled units.

    ``distance`` ``(P, n_pairs)``: min chord distance over the candidate windows
    (``inf`` where the broad phase rejected every window); ``interval`` ``(P, n_pairs)``:
    index of the interval (between samples ``interval`` and ``interval + 1``) where it
    is reached, -1 where rejected.
    """

    distance: Array
    interval: IntArray


BOX_CHUNK = 1 << 17
"""Boxes (particle x vehicle x window) swept at once by :func:`closest_approach`: its
temporaries grow with the candidates of one chunk of particles, not of the whole swarm."""


def closest_approach(
    q: Array,
    pairs: tuple[IntArray, IntArray],
    reach: float,
    *,
    window: int = DEFAULT_WINDOW,
    boxes: tuple[Array, Array] | None = None,
) -> Closest:
    """Closest chord approach of every pair in every particle, with the windowed broad phase.

    ``q``: scaled positions ``(P, N, S, 3)`` on a common time grid. ``reach``: windows
    whose boxes are more than ``reach`` apart on an axis are skipped (their distance
    is then certainly > ``reach``; pass the largest distance you care about).
    ``boxes``: ``q``'s window boxes from :func:`window_boxes`, when already known.
    """
    return closest_pairs(q, pairs, reach, window=window, boxes=boxes).dense(q.shape[0], pairs[0].size)


def closest_pairs(
    q: Array,
    pairs: tuple[IntArray, IntArray],
    reach: float,
    *,
    window: int = DEFAULT_WINDOW,
    boxes: tuple[Array, Array] | None = None,
) -> SparseClosest:
    """:func:`closest_approach` for the (particle, pair) combinations within ``reach`` only
    (memory ~ close pairs, not particles x pairs). Particles are swept a chunk at a time
    (:data:`BOX_CHUNK` boxes)."""
    P, N, S, _ = q.shape
    a, b = pairs
    if a.size == 0 or S < 2:
        return SparseClosest.empty()
    widx = _window_index(S, window)  # (W, window+1)
    lo, hi = window_boxes(q, window) if boxes is None else boxes  # (P, N, W, 3)
    W = lo.shape[2]
    sweep = _Sweep.of(lo, hi, reach, a, b)
    step = max(1, BOX_CHUNK // max(N * W, 1))
    rows = _rows(q)
    parts = []
    for p0 in range(0, P, step):
        pi, ki, wi = sweep.candidates(lo, hi, p0, min(P, p0 + step))
        sidx = widx[wi]  # (c, window+1)
        rel = _samples(rows, (pi * N + a[ki]) * S, sidx) - _samples(rows, (pi * N + b[ki]) * S, sidx)  # (c, window+1, 3)
        parts.append(_reduce_sparse(S, window, pi, ki, wi, rel))
    return SparseClosest.concatenate(parts)


def _rows(q: Array) -> NDArray[np.void]:
    """``q`` ``(..., 3)`` as one flat array of 3-vectors (one 24-byte item each: a gather of
    whole points is one ``take``)."""
    return np.ascontiguousarray(q).reshape(-1).view(np.dtype((np.void, 3 * q.itemsize)))


def _samples(rows: NDArray[np.void], first: IntArray, sidx: IntArray) -> Array:
    """Points ``(c, K, 3)`` of :func:`_rows` at flat rows ``first[:, None] + sidx`` (``first`` ``(c,)``,
    ``sidx`` ``(c, K)``)."""
    return np.take(rows, first[:, None] + sidx).view(np.float64).reshape(*sidx.shape, 3)


@dataclass(frozen=True)
class _Sweep:
    """The sort-and-sweep of :func:`closest_approach`: (particle, pair, window) whose boxes
    ``lo, hi`` ``(P, N, W, 3)`` are within ``reach``.

    Per (particle, window) along the axis where the box centres spread most (fixed for
    the whole swarm): after sorting by the lower edge, box ``i`` can only touch the boxes
    that follow it up to ``hi_i + reach``; those candidates are then tested on the other
    two axes. Work ~ P W N log N + x-overlapping pairs. Holds the sweep axis, the other
    two, the key offset between (particle, window) groups, ``reach``, the pair index of
    every vehicle pair and the number of pairs."""

    axis: int
    others: tuple[int, int]
    span: float
    reach: float
    pair_id: IntArray
    n_pairs: int

    @classmethod
    def of(cls, lo: Array, hi: Array, reach: float, a: IntArray, b: IntArray) -> _Sweep:
        N = lo.shape[1]
        # lo <= hi box by box: the extremes of the boxes are lo's least and hi's greatest
        cmin, cmax = _extreme(lo, np.minimum), _extreme(hi, np.maximum)
        centres = lo + hi  # twice the centres: the same spread order
        axis = int(np.argmax(0.5 * _extreme(centres, np.maximum) - 0.5 * _extreme(centres, np.minimum)))
        o1, o2 = (ax for ax in range(3) if ax != axis)
        span = float(max(np.abs(cmin[axis]), np.abs(cmax[axis]))) + reach + 1.0
        pair_id = np.full((N, N), -1, dtype=np.intp)
        pair_id[a, b] = np.arange(a.size)
        return cls(axis, (o1, o2), span, reach, pair_id, int(a.size))

    def candidates(self, lo: Array, hi: Array, p0: int, p1: int) -> tuple[IntArray, IntArray, IntArray]:
        """(particle, pair, window) of particles ``p0 <= p < p1`` whose boxes are within reach
        (the class doc), sorted by (particle, pair, window)."""
        _, N, W, _ = lo.shape
        reach, axis = self.reach, self.axis
        # boxes flattened group-major: element e = ((p * W) + w) * N + vehicle, p from p0
        lo_g = np.moveaxis(lo[p0:p1], 1, 2).reshape(-1, 3)
        hi_g = np.moveaxis(hi[p0:p1], 1, 2).reshape(-1, 3)
        L, H = lo_g[:, axis], hi_g[:, axis]
        lo1, lo2 = np.ascontiguousarray(lo_g[:, self.others[0]]), np.ascontiguousarray(lo_g[:, self.others[1]])
        hi1, hi2 = np.ascontiguousarray(hi_g[:, self.others[0]]), np.ascontiguousarray(hi_g[:, self.others[1]])
        off = np.repeat(np.arange(p0 * W, p1 * W) * (4.0 * self.span), N)  # the groups' keys never mix
        order = np.argsort(L + off, kind="stable")
        keys = (L + off)[order]
        ends = np.searchsorted(keys, (H + reach + off)[order], side="left")
        first = np.arange(order.size) + 1
        count = np.maximum(ends - first, 0)
        total = int(count.sum())
        empty = np.zeros(0, dtype=np.intp)
        if total == 0:
            return empty, empty, empty
        src = np.repeat(np.arange(order.size), count)
        step = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        e1 = order[src]
        e2 = order[first[src] + step]
        # the other two axes, one at a time (1-D gathers are cheap; each test shrinks the set)
        ok = (lo1[e1] - hi1[e2] < reach) & (lo1[e2] - hi1[e1] < reach)
        e1, e2 = e1[ok], e2[ok]
        ok = (lo2[e1] - hi2[e2] < reach) & (lo2[e2] - hi2[e1] < reach)
        e1, e2 = e1[ok], e2[ok]
        g = e1 // N
        v1, v2 = e1 % N, e2 % N
        p, w = g // W + p0, g % W
        k = self.pair_id[np.minimum(v1, v2), np.maximum(v1, v2)]
        # (particle, pair, window) are unique: one sort of their combined key orders them as a lexsort would
        srt = np.argsort((p * (self.n_pairs + 1) + k) * W + w)
        return p[srt], k[srt], w[srt]


def _extreme(x: Array, op: np.ufunc) -> Array:
    """``op`` (``np.minimum`` or ``np.maximum``) of ``x`` ``(..., W, 3)`` over everything but the
    last axis, ``(3,)``: first over the leading axes (inner loops of ``W * 3``), then over the
    windows (exact: the same values as one reduction over ``x.reshape(-1, 3)``)."""
    W = x.shape[-2]
    return op.reduce(op.reduce(np.ascontiguousarray(x).reshape(-1, W * 3), axis=0).reshape(W, 3), axis=0)


def closest_to_fixed(
    qm: Array,
    qf: Array,
    reach: float,
    *,
    window: int = DEFAULT_WINDOW,
    fixed_boxes: tuple[Array, Array] | None = None,
    moving_boxes: tuple[Array, Array] | None = None,
) -> Closest:
    """Closest chord approach of one moving vehicle (``qm`` ``(P, S, 3)``, one per particle)
    to ``F`` fixed vehicles (``qf`` ``(F, S, 3)``): ``Closest`` of shape ``(P, F)``.

    ``fixed_boxes``, ``moving_boxes``: the window boxes of ``qf`` and ``qm`` from
    :func:`window_boxes`, when already known (the fixed vehicles' are reused across calls).
    Broad phase: the fixed windows within ``reach`` of the union of the particles' boxes
    (one test per fixed window, not per particle: a window beyond reach of the union is
    beyond reach of every particle), then each particle's box against those, one axis at
    a time; the (particle, vehicle, window) candidates are exactly those of testing every
    particle against every fixed window.
    """
    P, S, _ = qm.shape
    F = qf.shape[0]
    if F == 0 or S < 2:
        return _empty(P, F)
    widx = _window_index(S, window)
    lo_m, hi_m = moving_boxes if moving_boxes is not None else window_boxes(qm, window)
    lo_f, hi_f = fixed_boxes if fixed_boxes is not None else window_boxes(qf, window)
    lo_u, hi_u = lo_m.min(axis=0), hi_m.max(axis=0)  # (W, 3)
    near = np.all((lo_u[None] - hi_f < reach) & (lo_f - hi_u[None] < reach), axis=-1)  # (F, W)
    fc, wc = np.nonzero(near)
    lo_c, hi_c = lo_f[fc, wc], hi_f[fc, wc]  # (c, 3): the fixed windows left
    spread = np.ptp(np.concatenate([lo_c, hi_c]), axis=0) if fc.size else np.zeros(3)
    first, *rest = (int(a) for a in np.argsort(-spread, kind="stable"))
    ok = (lo_m[:, wc, first] - hi_c[None, :, first] < reach) & (lo_c[None, :, first] - hi_m[:, wc, first] < reach)
    pi, ci = np.nonzero(ok)
    for ax in rest:
        w = wc[ci]
        keep = (lo_m[pi, w, ax] - hi_c[ci, ax] < reach) & (lo_c[ci, ax] - hi_m[pi, w, ax] < reach)
        pi, ci = pi[keep], ci[keep]
    ki, wi = fc[ci], wc[ci]
    sidx = widx[wi]
    rel = qm[pi[:, None], sidx] - qf[ki[:, None], sidx]
    return _reduce(P, F, S, window, pi, ki, wi, rel)


def window_boxes(q: Array, window: int = DEFAULT_WINDOW) -> tuple[Array, Array]:
    """Per-window axis-aligned boxes of sampled positions ``q`` ``(..., S, 3)``: lo, hi ``(..., W, 3)``.

    Window ``w`` holds samples ``w window`` to ``(w + 1) window`` (its end sample too); the
    last one ends at sample ``S - 1``.
    """
    S = q.shape[-2]
    full = (S - 1) // window  # windows whose samples are all inside
    axes = np.moveaxis(q, -1, -2).copy()  # (..., 3, S): each axis's samples contiguous (long inner loops below)
    lo = axes[..., 0 : full * window : window].copy()
    hi = lo.copy()
    for j in range(1, window + 1):  # the j-th sample of every full window at once
        x = axes[..., j : full * window + 1 : window]
        np.minimum(lo, x, out=lo)
        np.maximum(hi, x, out=hi)
    lo, hi = np.ascontiguousarray(np.moveaxis(lo, -1, -2)), np.ascontiguousarray(np.moveaxis(hi, -1, -2))
    if full * window < S - 1 or full == 0:
        rest = q[..., full * window :, :]
        lo = np.concatenate([lo, rest.min(axis=-2, keepdims=True)], axis=-2)
        hi = np.concatenate([hi, rest.max(axis=-2, keepdims=True)], axis=-2)
    return lo, hi


def _empty(P: int, n: int) -> Closest:
    return Closest(np.full((P, n), np.inf), np.full((P, n), -1, dtype=np.intp))


def _reduce(
    P: int, n: int, S: int, window: int, pi: IntArray, ki: IntArray, wi: IntArray, rel: Array
) -> Closest:
    """Chord minima of candidate windows ``rel`` ``(c, window+1, 3)``, reduced per (particle, pair)."""
    return _reduce_sparse(S, window, pi, ki, wi, rel).dense(P, n)


def _reduce_sparse(S: int, window: int, pi: IntArray, ki: IntArray, wi: IntArray, rel: Array) -> SparseClosest:
    """:func:`_reduce` as a :class:`SparseClosest` (the candidates come sorted by (particle, pair, window))."""
    if pi.size == 0:
        return SparseClosest.empty()
    d, _ = chord_min(rel[:, :-1], rel[:, 1:])  # (c, window)
    j = np.argmin(d, axis=1)
    dmin = d[np.arange(d.shape[0]), j]
    interval = np.minimum(wi * window + j, S - 2)
    new = np.concatenate([[True], (pi[1:] != pi[:-1]) | (ki[1:] != ki[:-1])])
    starts = np.flatnonzero(new)
    best = np.minimum.reduceat(dmin, starts)
    group = np.repeat(np.arange(starts.size), np.diff(np.append(starts, pi.size)))
    hits = np.flatnonzero(dmin == best[group])
    _, first = np.unique(group[hits], return_index=True)
    return SparseClosest(pi[starts], ki[starts], best, interval[hits[first]])


@dataclass(frozen=True)
class SparseClosest:
    """:class:`Closest` of the (particle, pair) combinations the broad phase kept, sorted by
    (particle, pair): ``particle``, ``pair``, ``distance``, ``interval``, each ``(c,)``;
    every other combination is farther than the reach."""

    particle: IntArray
    pair: IntArray
    distance: Array
    interval: IntArray

    @classmethod
    def empty(cls) -> SparseClosest:
        none = np.zeros(0, dtype=np.intp)
        return cls(none, none, np.zeros(0), none)

    @classmethod
    def concatenate(cls, parts: Sequence[SparseClosest]) -> SparseClosest:
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(x, f) for x in parts]) for f in ("particle", "pair", "distance", "interval")))

    def dense(self, P: int, n: int) -> Closest:
        """The :class:`Closest` ``(P, n)`` (``inf`` and -1 where the broad phase rejected)."""
        out = _empty(P, n)
        key = self.particle * n + self.pair
        out.distance.reshape(-1)[key] = self.distance
        out.interval.reshape(-1)[key] = self.interval
        return out


def conflict_matrix(conflicting: NDArray[np.bool_], pairs: tuple[IntArray, IntArray], n: int) -> NDArray[np.bool_]:
    """Symmetric ``(..., n, n)`` collision matrix C of the paper from per-pair flags ``(..., n_pairs)``."""
    a, b = pairs
    C = np.zeros((*conflicting.shape[:-1], n, n), dtype=bool)
    C[..., a, b] = conflicting
    C[..., b, a] = conflicting
    return C


def interpolation_margin(accel_bound: Any, dt: float) -> Any:
    """Max deviation of a C^2 curve from its chord over an interval ``dt`` (``A dt^2 / 8``);
    ``accel_bound`` a number or an array (element-wise)."""
    return accel_bound * dt * dt / 8.0
