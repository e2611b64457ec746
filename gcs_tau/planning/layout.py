"""Decision variables: how a group of vehicles' routes is laid out in a PSO particle.

A :class:`Layout` maps the normalised variables of ``G`` vehicles sharing one route
structure to points, times, k and (``pass`` vehicles) leg overlaps (:meth:`Layout.decode`);
:func:`layout_for` builds one (bounds of every variable, waypoints inserted into a segment
for CR-IIW) and :func:`encode` is the inverse of decoding, used to seed a swarm with a
known solution.

Overlaps (``pass``, :mod:`gcs_tau.planning.passing`): at every mission via point ``j`` of
the route the half-overlap is ``w_j = rho_j cap_j``, ``rho_j`` in [0, 1] a decision
variable and ``cap_j = min(D_{j-1} share, D_j share)`` with ``D`` the nominal leg
durations and ``share`` 1/2 for a leg with an overlap at both ends, 1 otherwise. So each
leg lends at most its whole nominal time to its overlaps, leg ``j+1`` never starts before
leg ``j-1`` has ended (at most two legs move at once), and ``rho = 0`` is the ``stop``
route. Inserted CR-IIW waypoints are stopped at (no overlap there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.planning.problem import Problem, Route
from gcs_tau.planning.pso import Normalisation
from gcs_tau.planning.timing import pass_min_time

Array = NDArray[np.float64]

PASS_DURATION_FLOOR = 0.5
"""A ``pass`` vehicle's raw leg durations may go down to this fraction of the leg's fastest
rest-to-rest time (its overlaps lengthen the leg itself)."""


@dataclass(frozen=True)
class Layout:
    """Decision variables of a group of ``G`` vehicles sharing one structure.

    ``base`` ``(G, n_pts, 3)``: route points, NaN at the free waypoint slots ``free``.
    Variables per vehicle, in order: ``[t_s]`` if ``delay``, ``n_seg`` raw durations if
    ``n_seg > 1``, ``3 * len(free)`` waypoint coordinates, ``len(overlap_at)`` overlap
    fractions ``rho``, ``n_seg * axes_k`` k values. ``overlap_at``: the route points with an
    overlap (the mission via points of ``pass`` vehicles; empty for ``stop``).
    ``norm``: Eq. 18 per variable, arrays ``(G, D)``.
    """

    vehicles: tuple[int, ...]
    base: Array
    free: tuple[int, ...]
    delay: bool
    axes_k: int
    norm: Normalisation
    mission_point: tuple[int, ...]
    overlap_at: tuple[int, ...] = ()

    @property
    def n_seg(self) -> int:
        """Route segments (mission segments plus the inserted ones)."""
        return self.base.shape[1] - 1

    @property
    def size(self) -> int:
        """Variables per vehicle."""
        return (
            int(self.delay) + (self.n_seg if self.n_seg > 1 else 0) + 3 * len(self.free) + len(self.overlap_at)
            + self.n_seg * self.axes_k
        )

    def overlap_caps(self, times: Array) -> Array:
        """Largest half-overlap (s) at each of ``overlap_at`` for nominal joint ``times`` ``(..., n_pts)``: ``(..., n_ov)``."""
        D = np.diff(times, axis=-1)
        at = np.zeros(self.base.shape[1], dtype=bool)
        at[list(self.overlap_at)] = True
        share = np.where(at[:-1] & at[1:], 0.5, 1.0)  # per leg
        j = np.asarray(self.overlap_at, dtype=np.intp)
        return np.minimum(D[..., j - 1] * share[j - 1], D[..., j] * share[j])

    def decode(self, z: Array, T: float) -> tuple[Array, Array, Array, Array, Array | None]:
        """Normalised ``z`` ``(P, G, D)`` -> points ``(P,G,n_pts,3)``, times ``(P,G,n_pts)``,
        k ``(P,G,n_seg,3)``, f_T ``(P,G)`` and half-overlaps ``(P,G,n_pts)`` (s; None when
        ``overlap_at`` is empty)."""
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
        pts = np.broadcast_to(self.base, (P, *self.base.shape)).copy()
        if self.free:
            w = x[..., o : o + 3 * len(self.free)].reshape(P, G, len(self.free), 3)
            pts[:, :, list(self.free)] = w
            o += 3 * len(self.free)
        rho = x[..., o : o + len(self.overlap_at)]
        o += len(self.overlap_at)
        k = x[..., o : o + m * self.axes_k].reshape(P, G, m, self.axes_k)
        if self.axes_k == 1:
            k = np.repeat(k, 3, axis=-1)
        times = np.concatenate([ts[..., None], ts[..., None] + np.cumsum(dur, axis=-1)], axis=-1)
        times[..., -1] = T
        overlap = None
        if self.overlap_at:
            overlap = np.zeros(times.shape)
            overlap[..., list(self.overlap_at)] = np.clip(rho, 0.0, 1.0) * self.overlap_caps(times)
        return pts, times, k, f_T, overlap


def layout_for(
    prob: Problem,
    vehicles: list[int],
    *,
    delay: bool,
    insert: tuple[int, int] = (-1, 0),
) -> Layout:
    """Layout of ``vehicles`` (same route structure). ``insert = (segment, n)``: n waypoints
    inserted into mission segment ``segment``."""
    routes = np.stack([prob.mission.vehicles[i].route for i in vehicles])  # (G, n_pts, 3)
    modes = {prob.mission.vehicles[i].via_mode for i in vehicles}
    if len(modes) != 1:
        raise ValueError(f"a layout's vehicles share one via_mode, got {sorted(modes)}")
    passing = modes == {"pass"}
    seg, n_way = insert
    mission_point = list(range(routes.shape[1]))
    tmin = np.stack([prob.seg_tmin[i] for i in vehicles])  # (G, m)
    if passing:  # legs may be nominally shorter than a rest-to-rest leg: their overlaps lengthen them
        tmin = PASS_DURATION_FLOOR * tmin
    free: tuple[int, ...] = ()
    way_lo = way_hi = np.zeros((len(vehicles), 0, 3))
    if n_way > 0:
        a, b = routes[:, seg], routes[:, seg + 1]
        pad = 2.0 * max(prob.mission.paz.diameter, prob.mission.paz.height) + 0.25 * np.linalg.norm(b - a, axis=-1)
        lo = np.minimum(a, b) - pad[:, None]
        hi = np.maximum(a, b) + pad[:, None]
        if prob.mission.geofence is not None:
            lo = np.maximum(lo, prob.mission.geofence.min)
            hi = np.minimum(hi, prob.mission.geofence.max)
        way_lo = np.repeat(lo[:, None], n_way, axis=1)
        way_hi = np.repeat(hi[:, None], n_way, axis=1)
        nan = np.full((len(vehicles), n_way, 3), np.nan)
        routes = np.concatenate([routes[:, : seg + 1], nan, routes[:, seg + 1 :]], axis=1)
        free = tuple(range(seg + 1, seg + 1 + n_way))
        mission_point = mission_point[: seg + 1] + [-1] * n_way + mission_point[seg + 1 :]
        sub = np.full((len(vehicles), n_way + 1), 0.02 * prob.T)
        tmin = np.concatenate([tmin[:, :seg], sub, tmin[:, seg + 1 :]], axis=1)
    m = routes.shape[1] - 1
    axes_k = 1 if prob.strategy == "oaat" else 3
    lo_parts, hi_parts = [], []
    G = len(vehicles)
    if delay:
        if passing:
            lim, tol = prob.mission.limits, prob.mission.via_tolerance
            need = np.array([pass_min_time(prob.mission.vehicles[i].route, lim.vmax, lim.amax, tol) for i in vehicles])
        else:
            need = np.stack([prob.seg_tmin[i] for i in vehicles]).sum(axis=1)
        slack = np.maximum(prob.T - need, 0.0)
        lo_parts.append(np.zeros((G, 1)))
        hi_parts.append(slack[:, None])
    if m > 1:
        lo_parts.append(np.minimum(tmin, prob.T))
        hi_parts.append(np.full((G, m), prob.T))
    if n_way > 0:
        lo_parts.append(way_lo.reshape(G, -1))
        hi_parts.append(way_hi.reshape(G, -1))
    n_mission = len(prob.mission.vehicles[vehicles[0]].route)
    overlap_at = tuple(q for q, mp in enumerate(mission_point) if passing and 0 < mp < n_mission - 1)
    if overlap_at:
        lo_parts.append(np.zeros((G, len(overlap_at))))
        hi_parts.append(np.ones((G, len(overlap_at))))
    lo_parts.append(np.full((G, m * axes_k), prob.k_lo))
    hi_parts.append(np.full((G, m * axes_k), prob.k_hi))
    norm = Normalisation.between(np.concatenate(lo_parts, axis=1), np.concatenate(hi_parts, axis=1), prob.k_lo, prob.k_hi)
    return Layout(tuple(vehicles), routes, free, delay, axes_k, norm, tuple(mission_point), overlap_at)


def encode(layout: Layout, ts: Array, dur: Array, way: Array, k: Array, overlap: Array | None = None) -> Array:
    """Physical parameters (per vehicle, ``(G, ...)``) -> normalised ``(G, D)``.

    ``overlap`` ``(G, n_pts)``: half-overlaps (s) at the route points (None: 0, the ``stop`` route).
    """
    parts = []
    if layout.delay:
        parts.append(ts[:, None])
    if layout.n_seg > 1:
        parts.append(dur)
    if layout.free:
        parts.append(way.reshape(way.shape[0], -1))
    if layout.overlap_at:
        rho = np.zeros((dur.shape[0], len(layout.overlap_at)))
        if overlap is not None:
            times = np.concatenate([ts[:, None], ts[:, None] + np.cumsum(dur, axis=-1)], axis=-1)
            caps = layout.overlap_caps(times)
            w = overlap[:, list(layout.overlap_at)]
            rho = np.where(caps > 0.0, np.clip(w / np.where(caps > 0.0, caps, 1.0), 0.0, 1.0), 0.0)
        parts.append(rho)
    kk = k[..., :1] if layout.axes_k == 1 else k
    parts.append(kk.reshape(kk.shape[0], -1))
    return layout.norm.forward(np.concatenate(parts, axis=1))


def routes_from(layout: Layout, z: Array, prob: Problem, stage: str) -> list[Route]:
    """The :class:`Route` of every vehicle of ``layout`` from its normalised variables ``z`` ``(G, D)``."""
    pts, times, k, _, overlap = layout.decode(z[None], prob.T)
    return [
        Route(pts[0, g], times[0, g], k[0, g], layout.mission_point, stage, None if overlap is None else overlap[0, g])
        for g in range(len(layout.vehicles))
    ]
