"""4D trajectories: position, velocity and acceleration fixed in time (Eq. 11).

A :class:`Segment` moves a vehicle from rest at ``start`` to rest at ``goal`` during
``[t0, t0 + duration]`` (mission clock, s); each axis closes its own gap with its own
coupling coefficient (``k = (kx, ky, kz)``) under one tau law. A :class:`Trajectory`
is one vehicle's chain of segments (legs: each starts where the previous one ends); the
vehicle holds at its start before the first leg (a delayed start) and at its goal after
the last one. How the legs combine is the trajectory's ``via_mode``:

- ``stop`` (the paper's Eq. 11): the legs are contiguous in time, the vehicle is at rest
  at every joint;
- ``pass``: consecutive legs may overlap in time and the motion is their sum,
  ``p(t) = start + sum_j delta_j (1 - g_j(s_j(t)))`` (``s_j`` clipped to [0, 1]); the
  vehicle flies through the joints without stopping. Each leg is still a rest-to-rest tau
  closure, so velocity and acceleration are sums of closed-form terms; with no overlap
  this is the ``stop`` motion. At most two legs are active at any time (a leg starts
  after the one two before it has ended).

Positions are in the mission frame (m), velocities m/s, accelerations m/s^2; every
``state`` call returns ``(p, v, a)``, each of shape ``(n, 3)`` for ``n`` times.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_tau.core import tau

Array = NDArray[np.float64]
Vec3 = tuple[float, float, float]

VIA_MODES: tuple[str, ...] = ("stop", "pass")
"""How a trajectory's legs combine (see the module docstring)."""


def _vec3(name: str, value: ArrayLike) -> Vec3:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Segment:
    """One tau-guided motion from rest at ``start`` to rest at ``goal``.

    ``law``: ``tau-g``, ``tau-j`` or ``tau-h``; ``t0``: absolute start time (s, mission
    clock); ``duration``: T (s); ``start``/``goal``: points (m, mission frame); ``k``:
    coupling coefficients per axis, each inside the law's admissible range.
    """

    law: str
    t0: float
    duration: float
    start: Vec3
    goal: Vec3
    k: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _vec3("start", self.start))
        object.__setattr__(self, "goal", _vec3("goal", self.goal))
        object.__setattr__(self, "k", _vec3("k", self.k))
        object.__setattr__(self, "t0", float(self.t0))
        object.__setattr__(self, "duration", float(self.duration))
        if not np.isfinite(self.t0):
            raise ValueError(f"t0 must be finite, got {self.t0!r}")
        if not (self.duration > 0.0 and np.isfinite(self.duration)):
            raise ValueError(f"duration must be > 0 s, got {self.duration!r}")
        tau.check_k(self.law, self.k)

    @classmethod
    def straight(cls, law: str, t0: float, duration: float, start: ArrayLike, goal: ArrayLike, k: float) -> Segment:
        """A straight-line segment (OAAT baseline): the same time law, equal k, on every axis."""
        return cls(law, t0, duration, _vec3("start", start), _vec3("goal", goal), (k, k, k))

    @property
    def t1(self) -> float:
        """End time (s, mission clock)."""
        return self.t0 + self.duration

    @property
    def delta(self) -> Array:
        """``goal - start`` (m), shape (3,). This is the paper's ``x0`` per axis."""
        return np.subtract(self.goal, self.start)

    def state(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Position, velocity, acceleration at mission times ``t`` (s); each ``(n, 3)``.

        Times before ``t0`` give the start at rest, after ``t1`` the goal at rest.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = (t - self.t0) / self.duration
        s[t >= self.t1] = 1.0  # (t1 - t0) / T may round below 1
        g, dg, ddg = tau.coupled_gap(self.law, s[:, None], np.asarray(self.k)[None, :], check=False)
        d = self.delta[None, :]
        # in place: the arrays returned by coupled_gap are ours
        p = np.multiply(g, -d, out=g)
        p += np.asarray(self.goal)[None, :]
        v = np.multiply(dg, -d / self.duration, out=dg)
        a = np.multiply(ddg, -d / (self.duration * self.duration), out=ddg)
        before, after = t <= self.t0, s >= 1.0
        p[before] = self.start  # exactly the points, not goal - delta
        p[after] = self.goal
        v[before | after] = 0.0
        a[(t < self.t0) | after] = 0.0  # tau-G starts with a non-zero acceleration at s = 0
        return p, v, a

    def length(self) -> float:
        """Arc length (m): :func:`gcs_tau.core.tau.path_length` (relative error < 1e-8) for
        k >= 0.01, else adaptive quadrature (relative error < 1e-9)."""
        d = self.delta
        n = 1.0 / np.asarray(self.k)
        if np.count_nonzero(d) <= 1 or np.allclose(n, n[0]):
            return float(np.linalg.norm(d))
        if min(self.k) >= 0.01:
            return float(tau.path_length(d, np.asarray(self.k)))
        from scipy.integrate import quad  # ~0.5 s to import: only for the rare very small k

        # Path parameterised by the intrinsic gap g in [0, 1]: x_i = goal_i - d_i g^(n_i).
        def speed(g: float) -> float:
            return float(np.sqrt(np.sum((d * n * g ** (n - 1.0)) ** 2)))

        val, _err = quad(speed, 0.0, 1.0, epsabs=0.0, epsrel=1e-11, limit=500)
        return float(val)

    def peak_velocity(self) -> Array:
        """Exact per-axis peak |velocity| (m/s), shape (3,)."""
        pv, _ = tau.peak_factors(self.law, np.asarray(self.k))
        return np.abs(self.delta) * pv / self.duration

    def peak_acceleration(self) -> Array:
        """Exact per-axis peak |acceleration| (m/s^2), shape (3,)."""
        _, pa = tau.peak_factors(self.law, np.asarray(self.k))
        return np.abs(self.delta) * pa / self.duration**2


class Pass(NamedTuple):
    """Where a trajectory goes through one of its joints: the closest approach.

    ``joint``: index into :attr:`Trajectory.waypoints` (1 .. m-1); ``t`` (s, mission
    clock), ``point`` (m, shape (3,)) and ``distance`` (m) from the joint's point.
    """

    joint: int
    t: float
    point: Array
    distance: float


@dataclass(frozen=True)
class Trajectory:
    """One vehicle's chain of legs (mission frame, mission clock), combined by ``via_mode``.

    ``stop``: the legs are contiguous in time. ``pass``: each leg starts no earlier than
    the previous one and no later than its end, ends no earlier than it, and starts no
    earlier than the end of the leg two before it (so at most two legs move at once).
    """

    segments: tuple[Segment, ...]
    via_mode: str = "stop"

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        object.__setattr__(self, "segments", segs)
        if not segs:
            raise ValueError("a trajectory needs at least one segment")
        if self.via_mode not in VIA_MODES:
            raise ValueError(f"via_mode must be one of {', '.join(VIA_MODES)}, got {self.via_mode!r}")
        for i, (a, b) in enumerate(itertools.pairwise(segs)):
            if self.via_mode == "stop" and not np.isclose(a.t1, b.t0, rtol=0.0, atol=1e-9):
                raise ValueError(f"segment {i + 1} starts at t={b.t0:g} s but segment {i} ends at t={a.t1:g} s")
            if not np.allclose(a.goal, b.start, rtol=0.0, atol=1e-9):
                raise ValueError(f"segment {i + 1} starts at {b.start} but segment {i} ends at {a.goal}")
        if self.via_mode == "pass":
            _check_overlaps(segs)

    @classmethod
    def from_points(cls, law: str, points: ArrayLike, times: ArrayLike, k: ArrayLike) -> Trajectory:
        """Build from ``m+1`` points ``(m+1, 3)``, their absolute times ``(m+1,)`` and ``k`` ``(m, 3)``."""
        pts = np.asarray(points, dtype=float)
        ts = np.asarray(times, dtype=float)
        kk = np.asarray(k, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"points must have shape (m+1, 3) with m >= 1, got {pts.shape}")
        m = pts.shape[0] - 1
        if ts.shape != (m + 1,) or kk.shape != (m, 3):
            raise ValueError(f"times must be ({m + 1},) and k ({m}, 3); got {ts.shape} and {kk.shape}")
        segs = tuple(
            Segment(law, ts[i], ts[i + 1] - ts[i], tuple(pts[i]), tuple(pts[i + 1]), tuple(kk[i])) for i in range(m)
        )
        return cls(segs)

    @property
    def t_start(self) -> float:
        """When the vehicle starts moving (s); > 0 is a delayed start."""
        return self.segments[0].t0

    @property
    def t_end(self) -> float:
        """When the vehicle reaches its goal (s)."""
        return self.segments[-1].t1

    @property
    def start(self) -> Array:
        """First point (m, mission frame), shape (3,)."""
        return np.asarray(self.segments[0].start)

    @property
    def goal(self) -> Array:
        """Last point (m, mission frame), shape (3,)."""
        return np.asarray(self.segments[-1].goal)

    @cached_property
    def waypoints(self) -> Array:
        """Start, every joint, goal: ``(m+1, 3)`` (m)."""
        return np.array([self.segments[0].start] + [s.goal for s in self.segments])

    @cached_property
    def _bounds(self) -> Array:
        return np.array([s.t0 for s in self.segments] + [self.segments[-1].t1])

    @cached_property
    def _ends(self) -> Array:
        return np.array([s.t1 for s in self.segments])

    @property
    def overlapping(self) -> bool:
        """Some legs overlap in time (``pass`` with at least one overlap > 0)."""
        return self.via_mode == "pass" and any(b.t0 < a.t1 for a, b in itertools.pairwise(self.segments))

    def state(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Position, velocity, acceleration at mission times ``t`` (s); each ``(n, 3)``.

        ``pass``: at time ``t`` the *owner* is the first leg not yet finished; the legs
        before it are complete, those after the next one have not started, so
        ``p = p_owner(t) + (p_next(t) - start_next)``, ``v = v_owner + v_next``,
        ``a = a_owner + a_next``. A point where only one leg moves is computed exactly as
        that leg's own state (the joints and the goal are hit exactly).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if len(self.segments) == 1:
            return self.segments[0].state(t)
        if self.via_mode == "pass":
            return self._summed_state(t)
        idx = np.clip(np.searchsorted(self._bounds, t, side="right") - 1, 0, len(self.segments) - 1)
        p = np.empty((t.size, 3))
        v = np.empty((t.size, 3))
        a = np.empty((t.size, 3))
        for i in np.unique(idx):
            sel = idx == i
            p[sel], v[sel], a[sel] = self.segments[i].state(t[sel])
        return p, v, a

    def _summed_state(self, t: Array) -> tuple[Array, Array, Array]:
        m = len(self.segments)
        owner = np.minimum(np.searchsorted(self._ends, t, side="right"), m - 1)
        p = np.empty((t.size, 3))
        v = np.empty((t.size, 3))
        a = np.empty((t.size, 3))
        for i in np.unique(owner):
            sel = owner == i
            ts = t[sel]
            p[sel], v[sel], a[sel] = self.segments[i].state(ts)
            if i + 1 < m:
                nxt = self.segments[i + 1]
                pn, vn, an = nxt.state(ts)
                p[sel] += pn - np.asarray(nxt.start)
                v[sel] += vn
                a[sel] += an
        return p, v, a

    @cached_property
    def _pieces(self) -> list[tuple[float, float]]:
        """``pass``: the time intervals between consecutive leg starts and ends (each with a
        fixed set of moving legs), in order; empty intervals left out."""
        cuts = np.unique(np.concatenate([[s.t0 for s in self.segments], self._ends]))
        return [(float(a), float(b)) for a, b in itertools.pairwise(cuts) if b > a]

    def length(self) -> float:
        """Arc length (m), exact to quadrature accuracy.

        ``stop`` (or ``pass`` without overlap): the sum of the legs' exact lengths.
        Otherwise ``int |v| dt`` by composite Gauss-Legendre quadrature on every piece
        (relative error ~1e-10; the pieces where one leg moves alone are smooth).
        """
        if not self.overlapping:
            return float(sum(s.length() for s in self.segments))
        total = 0.0
        for lo, hi in self._pieces:
            t, w = _gauss_nodes(lo, hi)
            total += float(np.linalg.norm(self.state(t)[1], axis=1) @ w)
        return total

    @cached_property
    def _peaks(self) -> tuple[Array, Array]:
        if not self.overlapping:
            pv = np.max([s.peak_velocity() for s in self.segments], axis=0)
            pa = np.max([s.peak_acceleration() for s in self.segments], axis=0)
            return pv, pa
        best = _refined_max(self._rates, self._pieces)
        return best[:3], best[3:]

    def _rates(self, t: Array) -> Array:
        """``|v|`` and ``|a|`` per axis at times ``t`` ``(n,)``: ``(n, 6)``."""
        _, v, a = self.state(t)
        return np.abs(np.concatenate([v, a], axis=1))

    def peak_velocity(self) -> Array:
        """Exact per-axis peak |velocity| over the whole trajectory (m/s), shape (3,).

        ``stop``: the largest leg peak (each exact, :func:`gcs_tau.core.tau.peak_factors`).
        ``pass`` with overlaps: the maximum of the summed velocity on every piece, found as
        the leg peak factors are (a dense grid, then every local maximum refined to ~1e-12 s);
        the same accuracy, ~1e-10 relative.
        """
        return self._peaks[0].copy()

    def peak_acceleration(self) -> Array:
        """Exact per-axis peak |acceleration| over the whole trajectory (m/s^2), shape (3,) (as :meth:`peak_velocity`)."""
        return self._peaks[1].copy()

    def passes(self) -> list[Pass]:
        """The closest approach to every joint (``waypoints[1:-1]``), in order.

        ``stop``: the joint itself, at the time its legs meet (distance 0). ``pass``: the
        closest point to the joint while its two legs overlap (outside that window a single
        leg moves each axis monotonically towards or away from the joint, so the closest
        approach is inside it): a dense grid then a golden-section refinement; the
        distance is evaluated at the returned time, so it is an upper bound of the exact
        closest approach (and equal to it to ~1e-12 m).
        """
        out = []
        for j in range(1, len(self.segments)):
            joint = self.waypoints[j]
            lo, hi = self.segments[j].t0, self.segments[j - 1].t1
            if self.via_mode == "stop" or hi <= lo:
                t = hi if self.via_mode == "stop" else lo
                p = self.state(np.array([t]))[0][0]
                out.append(Pass(j, float(t), p, float(np.linalg.norm(p - joint))))
                continue

            def dist(tt: Array, joint: Array = joint) -> Array:
                return -np.linalg.norm(self.state(tt)[0] - joint, axis=1)[:, None]

            t_best = _refined_argmax(dist, lo, hi)
            p = self.state(np.array([t_best]))[0][0]
            out.append(Pass(j, float(t_best), p, float(np.linalg.norm(p - joint))))
        return out

    def extent(self) -> list[tuple[float, float, Array, Array]]:
        """A sound box around the path, piece by piece: ``(t_lo, t_hi, lo (3,), hi (3,))`` (s, m).

        On a leg every axis moves monotonically (the coupled gap ``u^(1/k)`` falls from 1 to
        0 for every law), so on an interval each moving leg's contribution lies between its
        values at the two ends, and the box of the sum is the sum of those ranges. Where two
        legs move, the piece is cut into :data:`EXTENT_SPLITS` intervals and the box is the
        union of theirs (the bound tightens towards the true range as the intervals shrink).
        ``stop``: one box per leg, spanned by its end points (exact).
        """
        if not self.overlapping:
            return [
                (s.t0, s.t1, np.minimum(s.start, s.goal), np.maximum(s.start, s.goal)) for s in self.segments
            ]
        out = []
        m = len(self.segments)
        for lo, hi in self._pieces:
            i = min(int(np.searchsorted(self._ends, 0.5 * (lo + hi), side="right")), m - 1)
            two = i + 1 < m and self.segments[i + 1].t0 <= lo
            tt = np.linspace(lo, hi, EXTENT_SPLITS + 1) if two else np.array([lo, hi])
            po = self.segments[i].state(tt)[0]
            box_lo, box_hi = np.minimum(po[:-1], po[1:]), np.maximum(po[:-1], po[1:])
            if two:
                nxt = self.segments[i + 1]
                dn = nxt.state(tt)[0] - np.asarray(nxt.start)
                box_lo, box_hi = box_lo + np.minimum(dn[:-1], dn[1:]), box_hi + np.maximum(dn[:-1], dn[1:])
            out.append((lo, hi, box_lo.min(axis=0), box_hi.max(axis=0)))
        return out


EXTENT_SPLITS = 64
"""Intervals a piece with two moving legs is cut into by :meth:`Trajectory.extent`."""


def _check_overlaps(segs: tuple[Segment, ...]) -> None:
    """The ``pass`` structure: legs in order, overlapping only their neighbours."""
    for i, (a, b) in enumerate(itertools.pairwise(segs)):
        if b.t0 < a.t0:
            raise ValueError(f"segment {i + 1} starts at t={b.t0:g} s, before segment {i} (t={a.t0:g} s)")
        if b.t0 > a.t1 + 1e-9:
            raise ValueError(f"segment {i + 1} starts at t={b.t0:g} s, after segment {i} has ended (t={a.t1:g} s)")
        if b.t1 < a.t1:
            raise ValueError(f"segment {i + 1} ends at t={b.t1:g} s, before segment {i} (t={a.t1:g} s)")
    for i in range(len(segs) - 2):
        if segs[i + 2].t0 < segs[i].t1:
            raise ValueError(
                f"segment {i + 2} starts at t={segs[i + 2].t0:g} s, before segment {i} ends (t={segs[i].t1:g} s): "
                "at most two legs may move at once"
            )


_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


def _gauss_nodes(lo: float, hi: float, panels: int = 64) -> tuple[Array, Array]:
    """Composite Gauss-Legendre nodes and weights on ``[lo, hi]``: ``panels`` x 16 points."""
    edges = np.linspace(lo, hi, panels + 1)
    a, b = edges[:-1, None], edges[1:, None]
    return (0.5 * (b - a) * _GL_X[None, :] + 0.5 * (a + b)).ravel(), (0.5 * (b - a) * _GL_W[None, :]).ravel()


_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def _candidates(
    f: Callable[[Array], Array], lo: float, hi: float, n: int
) -> tuple[Array, Array, NDArray[np.intp], Array, Array]:
    """Grid of ``n`` points on ``[lo, hi]`` plus 24 clustered at each end (where tau-G/J peaks
    sit for k -> 0.5): the times ``(n',)``, the values ``(n', c)``, and the column and
    bracket ``[a, b]`` of every grid local maximum within ``CANDIDATE_GAP`` of its column's
    largest grid value, relative to the column's spread (no other can be the maximum: between
    grid points a smooth function rises far less than that above its samples)."""
    span = hi - lo
    near = np.logspace(-12.0, -2.5, 24)
    t = np.unique(np.concatenate([np.linspace(lo, hi, n), lo + span * near, hi - span * near]))
    vals = f(t)
    left = np.concatenate([vals[:1], vals[:-1]])
    right = np.concatenate([vals[1:], vals[-1:]])
    top = vals.max(axis=0)
    spread = top - vals.min(axis=0)  # 0 for a constant column: nothing to refine
    i, c = np.nonzero((vals >= left) & (vals >= right) & (vals >= top - CANDIDATE_GAP * spread) & (spread > 0.0))
    return t, vals, c.astype(np.intp), t[np.maximum(i - 1, 0)], t[np.minimum(i + 1, t.size - 1)]


CANDIDATE_GAP = 1e-2
"""Fraction of a column's spread (max - min over the grid) below its largest grid value under
which a grid local maximum is not refined."""


def _golden(
    f: Callable[[Array], Array], c: NDArray[np.intp], a: Array, b: Array, iterations: int = 40
) -> tuple[Array, Array]:
    """Vectorised golden-section search for the maximum of column ``c[q]`` of ``f`` on
    ``[a[q], b[q]]`` (one new evaluation per bracket and iteration; the bracket shrinks by
    0.618 each time, to ~1e-8 of its width after 40): the best time and value found per
    bracket, evaluated there."""
    rows = np.arange(c.size)

    def col(x: Array) -> Array:
        return f(x)[rows, c]

    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    f1, f2 = col(x1), col(x2)
    for _ in range(iterations):
        up = f1 < f2  # the maximum is in [x1, b]: keep x2 as the new x1
        a, b = np.where(up, x1, a), np.where(up, b, x2)
        x1, x2 = np.where(up, x2, b - _GOLDEN * (b - a)), np.where(up, a + _GOLDEN * (b - a), x1)
        fn = col(np.where(up, x2, x1))
        f1, f2 = np.where(up, f2, fn), np.where(up, fn, f1)
    return np.where(f1 >= f2, x1, x2), np.maximum(f1, f2)


def _refined_max(f: Callable[[Array], Array], pieces: Sequence[tuple[float, float]], n: int = 2049) -> Array:
    """Column-wise maximum of ``f`` (times ``(n,)`` -> values ``(n, c)``) over the intervals
    ``pieces``: a dense grid on each, then every candidate grid local maximum refined by one
    vectorised golden-section search."""
    best: Array | None = None
    cols, lows, highs = [], [], []
    for lo, hi in pieces:
        _, vals, c, a, b = _candidates(f, lo, hi, n)
        top = vals.max(axis=0)
        best = top if best is None else np.maximum(best, top)
        cols.append(c)
        lows.append(a)
        highs.append(b)
    if best is None:
        raise ValueError("no interval to search")
    c_all = np.concatenate(cols)
    if c_all.size:
        _, top = _golden(f, c_all, np.concatenate(lows), np.concatenate(highs))
        np.maximum.at(best, c_all, top)
    return best


def _refined_argmax(f: Callable[[Array], Array], lo: float, hi: float, n: int = 257) -> float:
    """Time of the maximum of the single column of ``f`` on ``[lo, hi]`` (as :func:`_refined_max`)."""
    t, vals, c, a, b = _candidates(f, lo, hi, n)
    k = int(np.argmax(vals[:, 0]))
    best_t, best_v = float(t[k]), float(vals[k, 0])
    if c.size:
        tt, top = _golden(f, c, a, b)
        q = int(np.argmax(top))
        if top[q] > best_v:
            best_t = float(tt[q])
    return best_t


def stack_states(trajectories: Sequence[Trajectory], t: ArrayLike) -> tuple[Array, Array, Array]:
    """States of many trajectories at common times: each ``(n_vehicles, n_times, 3)``."""
    out = [tr.state(t) for tr in trajectories]
    p, v, a = (np.stack([o[j] for o in out]) for j in range(3))
    return p, v, a
