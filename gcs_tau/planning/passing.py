"""Flying through via points while planning: overlapping legs in a batch of candidate plans.

A ``pass`` vehicle's legs may overlap in time (:class:`gcs_tau.core.trajectory.Trajectory`):
leg ``j`` runs from ``tau_j - w_j`` to ``tau_{j+1} + w_{j+1}``, where ``tau`` are the route's
nominal joint times (as for ``stop``) and ``w`` the half-overlap at each point (s, 0 at
the start, the goal and every point the vehicle stops at). :class:`PassBatch` is a
:class:`~gcs_tau.planning.cost.RouteBatch` that knows those overlaps; positions are the
same sum of legs, so conflicts are found as for any batch. What changes:

- **Limits.** Where legs overlap, velocity and acceleration are sums over the legs, so a
  leg's own peak no longer bounds them. :meth:`PassBatch.peaks` gives, for every leg next
  to an overlap, the largest |summed rate| sampled where the leg moves alone and across
  each of its overlaps (:data:`SAMPLES_PER_LEG` points each, uniform plus clusters at both
  ends), inflated by :data:`PASS_PEAK_SAFETY`; other legs keep the conservative table peaks. This is an
  estimate for the search; the verifier computes the exact peaks of the sum.
- **Tolerance.** :meth:`PassBatch.miss_penalty` is ``sum d / via_tolerance`` over the
  joints whose pass distance ``d`` is over ``via_tolerance (1 - TOLERANCE_MARGIN)``; ``d``
  is the smallest distance to the joint at :data:`WITNESSES` times spread over the
  overlap and as many around the closest one, each exact, so the true closest approach is
  never farther. The planner counts
  it with the velocity penalty ``f_v`` of Eq. 16 (same weight: a plan that misses a via
  point is as unusable as one over the limits), so it also decides feasibility.

Shapes as :class:`~gcs_tau.planning.cost.RouteBatch`: ``P`` particles, ``N`` vehicles, ``M``
legs; ``overlap`` ``(P, N, M+1)`` s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core import tau
from gcs_tau.planning.cost import PeakTable, RouteBatch

Array = NDArray[np.float64]

SAMPLES_PER_LEG = 65
"""Uniform samples of each leg's normalised time, and of each overlap, for the summed peaks
(plus 8 near each end); the largest sample is refined by the parabola through it and its
two neighbours."""
PASS_PEAK_SAFETY = 1e-2
"""Relative inflation of the sampled summed peaks (covers the sampling; see ``tests/test_passing.py``)."""
WITNESSES = 9
"""Times spread evenly over each overlap at which the pass distance is evaluated (and as many
again around the closest of them)."""
TOLERANCE_MARGIN = 1e-3
"""The planner keeps pass distances this fraction inside ``via_tolerance`` (floating-point room for the verifier)."""

_S = np.unique(np.concatenate([np.linspace(0.0, 1.0, SAMPLES_PER_LEG), np.logspace(-8, -2.5, 8), 1.0 - np.logspace(-8, -2.5, 8)]))


def sampled_peak(vals: Array, x: Array) -> Array:
    """Largest of ``vals`` ``(..., K, C)`` (>= 0) along its samples at ``x`` ``(K,)``, refined by
    the vertex of the parabola through the largest sample and its neighbours (when those are
    not 0, i.e. not masked out, and the parabola opens downwards): ``(..., C)``."""
    K = x.size
    i = np.argmax(vals, axis=-2)[..., None, :]  # (..., 1, C)
    lo, hi = np.maximum(i - 1, 0), np.minimum(i + 1, K - 1)
    y0, y1, y2 = (np.take_along_axis(vals, j, axis=-2)[..., 0, :] for j in (lo, i, hi))
    x0, x1, x2 = x[lo[..., 0, :]], x[i[..., 0, :]], x[hi[..., 0, :]]
    d0, d2 = x0 - x1, x2 - x1
    ok = (d0 < 0.0) & (d2 > 0.0) & (y0 > 0.0) & (y2 > 0.0)
    d0, d2 = np.where(ok, d0, -1.0), np.where(ok, d2, 1.0)
    s0, s2 = (y0 - y1) / d0, (y2 - y1) / d2
    c = (s0 - s2) / (d0 - d2)
    b = s0 - c * d0
    vertex = np.where(c < 0.0, y1 - b * b / (4.0 * np.where(c < 0.0, c, -1.0)), y1)
    return np.where(ok, np.maximum(y1, vertex), y1)


def pass_batch(law: str, points: Array, times: Array, k: Array, overlap: Array) -> PassBatch:
    """The batch of routes through ``points`` ``(P, N, M+1, 3)`` at nominal joint ``times``
    ``(P, N, M+1)`` with half-overlaps ``overlap`` ``(P, N, M+1)`` and ``k`` ``(P, N, M, 3)``."""
    t0 = times[..., :-1] - overlap[..., :-1]
    duration = np.diff(times, axis=-1) + overlap[..., :-1] + overlap[..., 1:]
    return PassBatch(law, points, t0, duration, k, overlap)


@dataclass(frozen=True)
class PassBatch(RouteBatch):
    """A :class:`RouteBatch` whose legs may overlap by ``2 overlap`` at each point (see the module doc)."""

    overlap: Array

    def _rates(self, legs: slice, t: Array) -> tuple[Array, Array]:
        """Velocity and acceleration ``(P, N, L, K, 3)`` of the legs ``legs`` at times ``t``
        ``(P, N, L, K)`` (zero while a leg is not moving)."""
        t0, T = self.t0[:, :, legs, None], self.duration[:, :, legs, None]
        s = (t - t0) / T
        _, dg, ddg = tau.coupled_gap(self.law, s[..., None], self.k[:, :, legs, None, :], check=False)
        moving = ((s > 0.0) & (s < 1.0))[..., None]
        scale = -self.delta[:, :, legs, None, :] / T[..., None]
        dg *= scale
        ddg *= scale / T[..., None]
        dg *= moving
        ddg *= moving
        return dg, ddg

    def summed_peaks(self) -> tuple[Array, Array]:
        """Per leg and axis, the sampled peak |summed velocity| and |acceleration| over the
        leg's span, inflated by :data:`PASS_PEAK_SAFETY`: ``(P, N, M, 3)`` (m/s, m/s^2).

        Where a leg moves alone it is sampled at :data:`SAMPLES_PER_LEG` points of its own
        normalised time; each overlap is sampled at as many points across it, where both
        legs' rates are added.
        """
        M = self.k.shape[2]
        end = self.t0 + self.duration
        # alone: the leg's own rates, at its own samples outside its overlaps
        _, dg, ddg = tau.coupled_gap(self.law, _S[:, None], self.k[..., None, :], check=False)  # (P, N, M, K, 3)
        t = self.t0[..., None] + _S * self.duration[..., None]  # (P, N, M, K)
        before = np.concatenate([np.full((*self.t0.shape[:2], 1), -np.inf), end[..., :-1]], axis=-1)
        after = np.concatenate([self.t0[..., 1:], np.full((*self.t0.shape[:2], 1), np.inf)], axis=-1)
        alone = ((t >= before[..., None]) & (t <= after[..., None]))[..., None]
        d, T = np.abs(self.delta), self.duration[..., None]
        pv = sampled_peak(np.abs(dg) * alone, _S) * (d / T)
        pa = sampled_peak(np.abs(ddg) * alone, _S) * (d / (T * T))
        if M > 1:  # overlaps: the previous leg ending, the next one starting
            lo, hi = self.t0[..., 1:], end[..., :-1]
            tw = lo[..., None] + _S * np.maximum(hi - lo, 0.0)[..., None]  # (P, N, M-1, K)
            vp, ap = self._rates(slice(0, M - 1), tw)
            vn, an = self._rates(slice(1, M), tw)
            vp += vn
            ap += an
            wv, wa = sampled_peak(np.abs(vp), _S), sampled_peak(np.abs(ap), _S)  # (P, N, M-1, 3)
            pv[:, :, :-1] = np.maximum(pv[:, :, :-1], wv)
            pv[:, :, 1:] = np.maximum(pv[:, :, 1:], wv)
            pa[:, :, :-1] = np.maximum(pa[:, :, :-1], wa)
            pa[:, :, 1:] = np.maximum(pa[:, :, 1:], wa)
        scale = 1.0 + PASS_PEAK_SAFETY
        return pv * scale, pa * scale

    def peaks(self, table: PeakTable) -> tuple[Array, Array]:
        """Per-leg, per-axis peak |v| and |a| ``(P, N, M, 3)``: the table's for legs without an
        overlap at either end, :meth:`summed_peaks` for the others (only the vehicles, and the
        run of legs, that have some overlap are sampled: a leg outside that run meets its
        neighbours end to start, so nothing is added to it)."""
        pv, pa = super().peaks(table)
        touch = (self.overlap[..., :-1] > 0.0) | (self.overlap[..., 1:] > 0.0)  # (P, N, M)
        live = np.flatnonzero(touch.any(axis=(0, 2)))
        if live.size == 0:
            return pv, pa
        legs = np.flatnonzero(touch[:, live].any(axis=(0, 1)))
        a, b = int(legs[0]), int(legs[-1]) + 1
        sub = PassBatch(self.law, self.points[:, live, a : b + 1], self.t0[:, live, a:b], self.duration[:, live, a:b],
                        self.k[:, live, a:b], self.overlap[:, live, a : b + 1])
        sv, sa = sub.summed_peaks()
        sel = touch[:, live, a:b, None]
        pv[:, live, a:b] = np.where(sel, sv, pv[:, live, a:b])
        pa[:, live, a:b] = np.where(sel, sa, pa[:, live, a:b])
        return pv, pa

    def _offsets(self, t: Array) -> Array:
        """Distance (m) to every interior point at times ``t`` ``(P, N, M-1, W)``, the point's two legs moving."""
        s_prev = (t - self.t0[..., :-1, None]) / self.duration[..., :-1, None]
        s_next = (t - self.t0[..., 1:, None]) / self.duration[..., 1:, None]
        g_prev, _, _ = tau.coupled_gap(self.law, s_prev[..., None], self.k[:, :, :-1, None, :], check=False)
        g_next, _, _ = tau.coupled_gap(self.law, s_next[..., None], self.k[:, :, 1:, None, :], check=False)
        d = self.delta
        off = -d[:, :, :-1, None, :] * g_prev + d[:, :, 1:, None, :] * (1.0 - g_next)
        return np.sqrt(np.sum(off * off, axis=-1))

    def pass_distances(self) -> Array:
        """Smallest distance (m) to every interior point ``(P, N, M-1)`` over :data:`WITNESSES`
        times spread over its overlap, then as many around the closest of them (each exact, so
        an upper bound of the closest approach); 0 where the legs do not overlap (the vehicle
        is at the point)."""
        M = self.k.shape[2]
        if M < 2:
            return np.zeros((*self.k.shape[:2], 0))
        lo = self.t0[..., 1:]  # the next leg starts
        width = np.maximum(self.t0[..., :-1] + self.duration[..., :-1] - lo, 0.0)  # until the previous one ends
        f = np.linspace(0.0, 1.0, WITNESSES)
        coarse = self._offsets(lo[..., None] + f * width[..., None])
        best = f[np.argmin(coarse, axis=-1)]  # (P, N, M-1)
        step = 1.0 / (WITNESSES - 1)
        g = np.clip(best[..., None] + np.linspace(-step, step, WITNESSES), 0.0, 1.0)
        fine = self._offsets(lo[..., None] + g * width[..., None])
        dist = np.minimum(coarse.min(axis=-1), fine.min(axis=-1))
        return np.where(self.overlap[..., 1:-1] > 0.0, dist, 0.0)

    def miss_penalty(self, tolerance: float) -> Array:
        """``sum d / tolerance`` over the points passed farther than ``tolerance (1 - TOLERANCE_MARGIN)``: ``(P, N)``."""
        d = self.pass_distances()
        over = d > tolerance * (1.0 - TOLERANCE_MARGIN)
        return np.where(over, d / tolerance, 0.0).sum(axis=-1)
