"""The cost of Eq. 16 for a batch of candidate plans, and the vectorised pieces it needs.

``f = sum_i L_i + w_c f_c + w_v f_v + w_a f_a + w_T f_T``  (Eq. 16), with

- ``L_i``: exact path length of vehicle i (m), :func:`gcs_tau.core.tau.path_length` per segment;
- ``f_c``: collisions: for every pair in conflict (closest sampled approach inside the
  PAZ, inflated by the interpolation margin), ``1 + depth`` with ``depth`` in [0, 1] how
  far inside (so PSO sees a slope, not only a count of the paper's ``C_ij``);
- ``f_v``, ``f_a``: sum over vehicles, segments and axes whose per-axis peak velocity
  (acceleration) is over the limit of Eq. 14 of ``1 + excess``, ``excess = peak/limit - 1``
  (a violation always costs at least the weight, and more the further it goes);
- ``f_T``: sum over vehicles of ``|sum_j T_ij - T_i| / T`` for the raw (un-normalised)
  segment durations a particle proposes (Eq. 15 / 19). The decoded plan rescales the
  durations so that every vehicle arrives exactly at ``arrival_time``; ``f_T`` keeps the
  swarm near that constraint surface so the redundant scale direction does not drift.

Weights are multiples of ``L0``, the sum of the straight-line route lengths of the whole
mission, so the cost is scale-free: defaults ``w_c = 10 L0`` (one conflict outweighs a
path ten times the straight one), ``w_v = w_a = 20 L0`` (a limit violation outweighs a
conflict: the collision-resolution stages can remove conflicts, and a plan over the
limits cannot be flown), ``w_T = L0``.

Peak rates in the cost use :class:`PeakTable`, a conservative (never below the exact
value by more than rounding) interpolation of the law's peak factors, so that a candidate
the cost finds within the limits is within them in the exact check of the verifier.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core import tau

Array = NDArray[np.float64]

_CHUNK = 1 << 21
"""Segment-samples per block in :meth:`RouteBatch.positions` (bounds its temporaries to ~100 MB)."""

PEAK_SAFETY = 2e-3
"""Relative inflation of the tabulated peak factors (covers sampling and interpolation)."""


@dataclass(frozen=True)
class CostWeights:
    """Multipliers of ``L0`` for the penalty terms of Eq. 16."""

    collision: float = 10.0
    velocity: float = 20.0
    acceleration: float = 20.0
    arrival: float = 1.0


@dataclass(frozen=True)
class PeakTable:
    """Upper bounds of ``max_s |dg/ds|`` and ``max_s |d2g/ds2|`` on a grid of k (one law)."""

    law: str
    k: Array
    pv: Array
    pa: Array

    def __call__(self, k: Array) -> tuple[Array, Array]:
        """Conservative ``(pv, pa)`` for any ``k`` inside the table range (broadcast shape)."""
        kk = np.clip(k, self.k[0], self.k[-1])
        step = (self.k[-1] - self.k[0]) / (self.k.size - 1)
        i = np.clip(((kk - self.k[0]) / step).astype(np.intp), 0, self.k.size - 2)
        pv = np.maximum(self.pv[i], self.pv[i + 1])
        pa = np.maximum(self.pa[i], self.pa[i + 1])
        return pv, pa


@lru_cache(maxsize=16)
def peak_table(law: str, k_low: float, k_high: float, n: int = 2049) -> PeakTable:
    """The :class:`PeakTable` of ``law`` on ``[k_low, k_high]`` (cached)."""
    k = np.linspace(k_low, k_high, n)
    pv, pa = tau.peak_factors_sampled(law, k)
    scale = 1.0 + PEAK_SAFETY
    return PeakTable(law, k, pv * scale, pa * scale)


@dataclass(frozen=True)
class RouteBatch:
    """Candidate routes of ``N`` vehicles in ``P`` particles, padded to ``M`` segments.

    ``points`` ``(P, N, M+1, 3)`` m; ``t0`` and ``duration`` ``(P, N, M)`` s (mission
    clock); ``k`` ``(P, N, M, 3)``. Padding segments have zero length (their points
    repeat the goal), so they contribute nothing.
    """

    law: str
    points: Array
    t0: Array
    duration: Array
    k: Array

    @property
    def delta(self) -> Array:
        """``goal - start`` of every segment, ``(P, N, M, 3)``."""
        return self.points[:, :, 1:] - self.points[:, :, :-1]

    def positions(self, t: Array, *, shared_timing: bool = True) -> Array:
        """Positions ``(P, N, S, 3)`` at mission times ``t`` ``(S,)``.

        ``p(t) = start + sum_j delta_j (1 - g(s_j(t)))`` with ``s_j = (t - t0_j) / T_j``: a
        segment not yet started (``s_j <= 0``) contributes 0, a finished one (``s_j >= 1``)
        its whole ``delta_j``, and only the samples inside a segment's window evaluate the
        tau law. Segment windows may overlap (every active segment adds its share).
        ``shared_timing``: when every particle and vehicle has the same segment times, evaluate
        the intrinsic gap once for all (False: always segment by segment, so that a vehicle's
        positions do not depend on which other routes share its batch).
        """
        P, N, M = self.t0.shape
        S = t.shape[0]
        shared = (
            shared_timing and np.all(self.t0 == self.t0[:1, :1]) and np.all(self.duration == self.duration[:1, :1])
        )
        out = np.empty((P, N, S, 3))
        step = max(1, _CHUNK // max(N * M * S, 1))  # particles per block: bounded temporaries
        for p0 in range(0, P, step):
            sel = slice(p0, p0 + step)
            out[sel] = self._shared_block(sel, t) if shared else self._positions_block(sel, t)
        return out

    def _shared_block(self, sel: slice, t: Array) -> Array:
        """:meth:`positions` of the particles ``sel`` when every particle and vehicle has the
        same segment times (e.g. the global stage without delays or via points): the
        intrinsic gap is evaluated once and broadcast."""
        s1 = np.clip((t[None, :] - self.t0[0, 0, :, None]) / self.duration[0, 0, :, None], 0.0, 1.0)  # (M,S)
        u = tau.intrinsic_gap(self.law, s1)
        with np.errstate(divide="ignore"):
            log_u = np.log(u)  # g = u^(1/k) = exp(log(u) / k): one log per sample, SIMD exp per axis
        g = np.exp(log_u[None, None, :, None, :] * (1.0 / self.k[sel, ..., None]))  # (p,N,M,3,S); tau.coupled_gap's g
        moved = np.einsum("pnmc,pnmcs->pnsc", self.delta[sel], 1.0 - g)
        return self.points[sel, :, 0, None, :] + moved

    def _positions_block(self, sel: slice, t: Array) -> Array:
        """:meth:`positions` of the particles ``sel``, segment by segment inside its window."""
        t0, dur = self.t0[sel], self.duration[sel]
        s = (t[None, None, None, :] - t0[..., None]) / dur[..., None]  # (P,N,M,S)
        done = s >= 1.0
        started = s > 0.0
        finished = done.sum(axis=2)  # (P,N,S): segments behind each sample
        in_order = not (np.any(done[:, :, 1:] & ~done[:, :, :-1]) or np.any(started[:, :, 1:] & ~started[:, :, :-1]))
        if in_order and np.all(started.sum(axis=2) <= finished + 1):
            return self._sequential_block(sel, s, finished)
        return self._overlapping_block(sel, t, s, done, started)

    def _sequential_block(self, sel: slice, s: Array, finished: NDArray[np.intp]) -> Array:
        """:meth:`_positions_block` when the segments start and finish in order and at most one
        is inside its window at every sample (every ``stop`` route): the finished segments'
        prefix sum of deltas plus the current segment's share, one axis at a time on whole
        ``(P, N, S)`` arrays (1-D gathers, long inner loops). The same operations per sample
        as :meth:`_overlapping_block` (whose bincount adds each share to 0.0 first: so does
        ``+ 0.0`` here), so the same bits."""
        k, delta = self.k[sel], self.delta[sel]
        P, N, M = k.shape[:3]
        S = s.shape[-1]
        cum = np.empty((3, P, N, M + 1))  # axis-major
        cum[:, :, :, 0] = np.moveaxis(self.points[sel, :, 0], -1, 0)
        delta_t = np.moveaxis(delta, -1, 0)
        for m in range(M):  # the same additions, in the same order, as segment by segment
            cum[:, :, :, m + 1] = cum[:, :, :, m] + delta_t[:, :, :, m]
        vehicle = np.arange(P * N).reshape(P, N, 1)
        row = vehicle * M + np.minimum(finished, M - 1)  # (P,N,S): flat (p, n, m) of the segment a sample may be in
        s_cur = np.take(s.reshape(-1), row * S + np.arange(S))
        live = (s_cur > 0.0) & (s_cur < 1.0)
        log_u = np.zeros(s_cur.shape)  # outside every window: g = 1, no share
        with np.errstate(divide="ignore"):
            log_u[live] = np.log(tau.intrinsic_gap(self.law, s_cur[live]))  # g = u^(1/k) = exp(log(u) / k)
        inv_k = np.ascontiguousarray(np.moveaxis(1.0 / k, -1, 0)).reshape(3, -1)
        g = np.take(inv_k, row, axis=1)  # (3,P,N,S); in place below: fewer temporaries, the same operations
        g *= log_u
        np.exp(g, out=g)
        np.subtract(1.0, g, out=g)  # 1 - g
        part = np.take(np.ascontiguousarray(delta_t).reshape(3, -1), row, axis=1)
        part *= g
        part += 0.0
        ends = np.take(cum.reshape(3, -1), vehicle * (M + 1) + finished, axis=1)
        out = np.empty((P, N, S, 3))
        for c in range(3):
            np.add(ends[c], part[c], out=out[..., c])
        return out

    def _overlapping_block(self, sel: slice, t: Array, s: Array, done: NDArray[np.bool_],
                           started: NDArray[np.bool_]) -> Array:
        """:meth:`_positions_block` for any timing (``pass`` legs overlap): every segment inside
        its window adds its share, gathered sample by sample."""
        t0, k, delta = self.t0[sel], self.k[sel], self.delta[sel]
        P, N, M = t0.shape
        S = t.shape[0]
        starts = self.points[sel, :, 0, None, :]
        if M > 1 and not np.any(done[:, :, 1:] & ~done[:, :, :-1]):
            # segments finish in order (every route but a padded pass route): the finished
            # ones add up to a prefix sum of their deltas, gathered by how many have finished
            cum = np.empty((P, N, M + 1, 3))
            cum[:, :, 0] = starts[:, :, 0]
            for m in range(M):  # the same additions, in the same order, as segment by segment
                cum[:, :, m + 1] = cum[:, :, m] + delta[:, :, m]
            row = np.arange(P * N).reshape(P, N, 1) * (M + 1) + done.sum(axis=2)  # (P,N,S): row of cum
            out = np.take(cum.reshape(-1, 3), row.ravel(), axis=0).reshape(P, N, S, 3)
        else:
            out = np.repeat(starts, S, axis=2)  # (P,N,S,3)
            for m in range(M):  # finished segments: their whole delta
                out += delta[:, :, m, None, :] * done[:, :, m, :, None]
        inside = started & ~done  # inside the window: the law is evaluated here only
        live = np.flatnonzero(inside)
        if live.size:
            seg, at = np.divmod(live, S)  # flat (p, n, m), sample
            u = tau.intrinsic_gap(self.law, s.ravel()[live])
            with np.errstate(divide="ignore"):
                log_u = np.log(u)
            g = np.exp(log_u[:, None] * np.take(1.0 / k.reshape(-1, 3), seg, axis=0))  # (c, 3): u^(1/k)
            part = np.take(delta.reshape(-1, 3), seg, axis=0) * (1.0 - g)
            dest = (seg // M) * S + at  # flat (p, n, sample)
            flat = out.reshape(-1, 3)
            for c in range(3):
                flat[:, c] += np.bincount(dest, weights=part[:, c], minlength=P * N * S)
        return out

    def lengths(self) -> Array:
        """Exact path length per vehicle ``(P, N)`` (m)."""
        return tau.path_length(self.delta, self.k).sum(axis=-1)

    def peaks(self, table: PeakTable) -> tuple[Array, Array]:
        """Conservative per-segment, per-axis peak |v| and |a| ``(P, N, M, 3)`` (m/s, m/s^2)."""
        pv, pa = table(self.k)
        d = np.abs(self.delta)
        T = self.duration[..., None]
        return d * pv / T, d * pa / (T * T)


def limit_penalty(peak: Array, limit: float) -> Array:
    """``sum (1 + excess)`` over the segment-axes whose peak is over ``limit``, with
    ``excess = peak/limit - 1``; summed over the last two axes (segments, axes): ``(P, N)``."""
    excess = peak / limit - 1.0
    return np.where(excess > 0.0, 1.0 + excess, 0.0).sum(axis=(-1, -2))


def collision_penalty(distance: Array, threshold: float | Array) -> tuple[Array, NDArray[np.bool_]]:
    """Per-pair ``1 + depth`` for pairs closer than ``threshold`` (scaled units; one value or
    one per pair, broadcast against ``distance``), and the flags.

    ``distance`` ``(..., n_pairs)`` closest approaches; returns ``(penalty (...,), conflict (..., n_pairs))``.
    """
    conflict = distance < threshold
    depth = np.where(conflict, 1.0 - np.minimum(distance, threshold) / threshold, 0.0)
    return np.where(conflict, 1.0 + depth, 0.0).sum(axis=-1), conflict


def collision_penalty_sparse(
    particle: NDArray[np.intp], distance: Array, threshold: Array, n_particles: int
) -> tuple[Array, NDArray[np.bool_]]:
    """:func:`collision_penalty` of the pairs the broad phase kept (the others are farther than
    any threshold): ``particle``, ``distance``, ``threshold`` ``(c,)`` -> per-particle penalty
    ``(n_particles,)`` and the flags ``(c,)``."""
    conflict = distance < threshold
    depth = 1.0 - np.minimum(distance[conflict], threshold[conflict]) / threshold[conflict]
    penalty = np.bincount(particle[conflict], weights=1.0 + depth, minlength=n_particles).astype(np.float64)
    return penalty, conflict


def total_cost(
    length: Array,
    f_c: Array,
    f_v: Array,
    f_a: Array,
    f_T: Array,
    L0: float,
    weights: CostWeights,
) -> Array:
    """Eq. 16: ``sum L + L0 (w_c f_c + w_v f_v + w_a f_a + w_T f_T)``; all inputs ``(P,)``."""
    return length + L0 * (
        weights.collision * f_c + weights.velocity * f_v + weights.acceleration * f_a + weights.arrival * f_T
    )
