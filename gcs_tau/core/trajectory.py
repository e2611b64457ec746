"""4D trajectories: position, velocity and acceleration fixed in time (Eq. 11).

A :class:`Segment` moves a vehicle from rest at ``start`` to rest at ``goal`` during
``[t0, t0 + duration]`` (mission clock, s); each axis closes its own gap with its own
coupling coefficient (``k = (kx, ky, kz)``) under one tau law. A :class:`Trajectory`
is one vehicle's contiguous segments; the vehicle holds at its start before the first
segment (a delayed start) and at its goal after the last one.

Positions are in the mission frame (m), velocities m/s, accelerations m/s^2; every
``state`` call returns ``(p, v, a)``, each of shape ``(n, 3)`` for ``n`` times.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_tau.core import tau

Array = NDArray[np.float64]
Vec3 = tuple[float, float, float]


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


@dataclass(frozen=True)
class Trajectory:
    """One vehicle's ordered, time-contiguous segments (mission frame, mission clock)."""

    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        object.__setattr__(self, "segments", segs)
        if not segs:
            raise ValueError("a trajectory needs at least one segment")
        for i, (a, b) in enumerate(itertools.pairwise(segs)):
            if not np.isclose(a.t1, b.t0, rtol=0.0, atol=1e-9):
                raise ValueError(f"segment {i + 1} starts at t={b.t0:g} s but segment {i} ends at t={a.t1:g} s")
            if not np.allclose(a.goal, b.start, rtol=0.0, atol=1e-9):
                raise ValueError(f"segment {i + 1} starts at {b.start} but segment {i} ends at {a.goal}")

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

    def state(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Position, velocity, acceleration at mission times ``t`` (s); each ``(n, 3)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if len(self.segments) == 1:
            return self.segments[0].state(t)
        idx = np.clip(np.searchsorted(self._bounds, t, side="right") - 1, 0, len(self.segments) - 1)
        p = np.empty((t.size, 3))
        v = np.empty((t.size, 3))
        a = np.empty((t.size, 3))
        for i in np.unique(idx):
            sel = idx == i
            p[sel], v[sel], a[sel] = self.segments[i].state(t[sel])
        return p, v, a

    def length(self) -> float:
        """Arc length (m), exact to quadrature accuracy."""
        return float(sum(s.length() for s in self.segments))

    def peak_velocity(self) -> Array:
        """Exact per-axis peak |velocity| over the whole trajectory (m/s), shape (3,)."""
        return np.max([s.peak_velocity() for s in self.segments], axis=0)

    def peak_acceleration(self) -> Array:
        """Exact per-axis peak |acceleration| over the whole trajectory (m/s^2), shape (3,)."""
        return np.max([s.peak_acceleration() for s in self.segments], axis=0)


def stack_states(trajectories: Sequence[Trajectory], t: ArrayLike) -> tuple[Array, Array, Array]:
    """States of many trajectories at common times: each ``(n_vehicles, n_times, 3)``."""
    out = [tr.state(t) for tr in trajectories]
    p, v, a = (np.stack([o[j] for o in out]) for j in range(3))
    return p, v, a
