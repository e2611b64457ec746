"""The mission: what the fleet must do, as plain frozen dataclasses, and its geometric pre-checks.

:class:`Mission` and its parts are read and validated from YAML by
:mod:`gcs_tau.core.missionfile`; nothing here depends on the file format. Coordinates are
metres in the mission frame (``enu`` by default, or ``ned``), relative to ``origin``.

:func:`geometry_problems` is every geometric pre-check (duplicate ids, starts or goals
inside each other's PAZ, points outside the geofence, a ``safe_distance`` plus twice the
``tracking_tolerance`` the PAZ does not cover); the timing pre-check (arrival time too short for the limits) depends on the tau
law and lives in :func:`gcs_tau.planning.timing.precheck_timing`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

Vec3 = tuple[float, float, float]

STRATEGIES: tuple[str, ...] = ("tau-h", "tau-g", "tau-j", "oaat")
"""Planner strategies: the three tau laws, and ``oaat`` (straight lines, delays, waypoints)."""


def law_of(strategy: str) -> str:
    """The tau law a strategy flies: its own for the tau strategies, tau-H timing for ``oaat``
    (whose segments are straight lines: equal k on every axis)."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
    return "tau-h" if strategy == "oaat" else strategy


DEFAULT_PARTICLES = 40
DEFAULT_ITERATIONS = 150

VIA_MODES: tuple[str, ...] = ("stop", "pass")
"""How a vehicle goes through its via points: ``stop`` (at rest at each, the paper's Eq. 11
chain) or ``pass`` (through each within ``via_tolerance``, without stopping)."""
DEFAULT_VIA_TOLERANCE = 1.0
"""m: how close a ``pass`` vehicle must come to each of its via points, by default."""
DEFAULT_ARRIVAL_SLACK = 1.1
"""``arrival_time: auto`` flies at this factor times the shortest verified arrival time, by default."""


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the mission frame: degrees, metres above mean sea level."""

    lat: float
    lon: float
    alt: float


@dataclass(frozen=True)
class Limits:
    """Per-axis limits of Eq. 14: ``vmax`` (m/s) and ``amax`` (m/s^2)."""

    vmax: float
    amax: float


@dataclass(frozen=True)
class Paz:
    """Protected airspace zone of Eq. 13: ellipsoid of ``diameter`` D and ``height`` L (m)."""

    diameter: float
    height: float

    @property
    def inverse_semi_axes(self) -> np.ndarray:
        """``(2/D, 2/D, 2/L)`` (1/m): scaling that maps the PAZ to the unit sphere, shape (3,)."""
        return np.array([2.0 / self.diameter, 2.0 / self.diameter, 2.0 / self.height])


@dataclass(frozen=True)
class Geofence:
    """Axis-aligned box (m, mission frame) every vehicle centre must stay in."""

    min: Vec3
    max: Vec3


@dataclass(frozen=True)
class PlannerSettings:
    """Planner defaults stored in the mission (the CLI can override each)."""

    strategy: str = "tau-h"
    particles: int = DEFAULT_PARTICLES
    iterations: int = DEFAULT_ITERATIONS
    seed: int = 0


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle's route: ``start``, optional ``via`` points (in order), ``goal`` (m).

    ``via_mode``: ``stop`` or ``pass`` (:data:`VIA_MODES`), the mission's unless overridden.
    """

    id: str
    start: Vec3
    via: tuple[Vec3, ...]
    goal: Vec3
    via_mode: str = "stop"

    @property
    def route(self) -> np.ndarray:
        """Start, via points, goal: ``(m+1, 3)`` (m)."""
        return np.array([self.start, *self.via, self.goal], dtype=float)


@dataclass(frozen=True)
class Mission:
    """A validated mission (see ``docs/mission-format.md``).

    ``arrival_time`` (s) is ``math.inf`` while ``arrival_slack`` is set: the file said
    ``arrival_time: auto`` and the planner chooses the time (the plan's mission holds the
    chosen one). ``via_mode`` is the vehicles' default (each :class:`VehicleSpec` holds its
    own, resolved); ``via_tolerance`` (m) applies to the ``pass`` vehicles.
    """

    name: str
    frame: str
    origin: Origin | None
    arrival_time: float
    limits: Limits
    paz: Paz
    safe_distance: float
    tracking_tolerance: float
    """m: the tracking error a flight aborts on; the plan keeps every pair at least
    ``safe_distance + 2 * tracking_tolerance`` apart (:attr:`separation_margin`), so vehicles
    each within it of their plans never come closer than ``safe_distance``."""
    geofence: Geofence | None
    planner: PlannerSettings
    vehicles: tuple[VehicleSpec, ...]
    via_mode: str = "stop"
    via_tolerance: float = DEFAULT_VIA_TOLERANCE
    arrival_slack: float | None = None

    @property
    def ids(self) -> tuple[str, ...]:
        """Vehicle ids in mission order."""
        return tuple(v.id for v in self.vehicles)

    @property
    def auto_arrival(self) -> bool:
        """``arrival_time: auto``: the planner chooses the arrival time."""
        return self.arrival_slack is not None

    @property
    def separation_margin(self) -> float:
        """m: the separation every pair of plans keeps, ``safe_distance + 2 * tracking_tolerance``."""
        return self.safe_distance + 2.0 * self.tracking_tolerance


def default_tracking_tolerance(paz: Paz, safe_distance: float) -> float:
    """The ``tracking_tolerance`` (m) of a mission that does not give one: what the PAZ leaves
    beyond ``safe_distance``, ``(min(D, L)/2 - safe_distance) / 2`` (the PAZ keeps plans at least
    ``min(D, L)/2`` apart)."""
    return (min(paz.diameter, paz.height) / 2.0 - safe_distance) / 2.0


def with_arrival_time(m: Mission, arrival_time: float) -> Mission:
    """A copy of ``m`` with a fixed ``arrival_time`` (s) in place of ``auto``."""
    if not (arrival_time > 0.0 and math.isfinite(arrival_time)):
        raise ValueError(f"arrival_time must be a finite time > 0 s, got {arrival_time!r}")
    return replace(m, arrival_time=float(arrival_time), arrival_slack=None)


def with_via_mode(m: Mission, via_mode: str) -> Mission:
    """A copy of ``m`` whose vehicles all fly ``via_mode`` (``stop`` or ``pass``)."""
    if via_mode not in VIA_MODES:
        raise ValueError(f"via_mode must be one of {', '.join(VIA_MODES)}, got {via_mode!r}")
    return replace(m, via_mode=via_mode, vehicles=tuple(replace(v, via_mode=via_mode) for v in m.vehicles))


def with_planner(m: Mission, **overrides: Any) -> Mission:
    """A copy of ``m`` with planner settings replaced (``None`` values are ignored)."""
    kept = {k: v for k, v in overrides.items() if v is not None}
    return replace(m, planner=replace(m.planner, **kept)) if kept else m


# --------------------------------------------------------------------------- pre-checks


def paz_metric(delta: np.ndarray, paz: Paz) -> np.ndarray:
    """Eq. 13 left-hand side for relative positions ``delta`` ``(..., 3)``: < 1 is a conflict."""
    q = np.asarray(delta, dtype=float) * paz.inverse_semi_axes
    return np.sum(q * q, axis=-1)


def _fmt(p: Sequence[float]) -> str:
    return "[" + ", ".join(f"{x:g}" for x in p) + "]"


def geometry_problems(m: Mission) -> list[str]:
    """Every geometric pre-check failure, each naming the fields: [] when the mission is sound."""
    problems: list[str] = []
    first: dict[str, int] = {}
    for i, v in enumerate(m.vehicles):
        if v.id in first:
            problems.append(f"vehicles[{i}].id: duplicate id {v.id!r} (already used by vehicles[{first[v.id]}].id)")
        else:
            first[v.id] = i
    cover = min(m.paz.diameter, m.paz.height) / 2.0
    if m.safe_distance > cover:
        problems.append(
            f"safe_distance: {m.safe_distance:g} m is larger than the PAZ half-size min(D, L)/2 = {cover:g} m; "
            "the PAZ (paz.diameter, paz.height) must contain the safe-distance sphere"
        )
    elif m.separation_margin > cover * (1.0 + 1e-12):
        problems.append(
            f"tracking_tolerance: {m.tracking_tolerance:g} m needs plans {m.separation_margin:g} m apart "
            f"(safe_distance + 2 * tracking_tolerance), more than the PAZ half-size min(D, L)/2 = {cover:g} m the planner keeps; "
            f"enlarge the PAZ (paz.diameter, paz.height >= {2 * m.separation_margin:g} m) or lower tracking_tolerance "
            f"to at most {default_tracking_tolerance(m.paz, m.safe_distance):g} m"
        )
    for which in ("start", "goal"):
        pts = np.array([getattr(v, which) for v in m.vehicles])
        if len(pts) > 1:
            rel = pts[:, None, :] - pts[None, :, :]
            metric = paz_metric(rel, m.paz)
            ii, jj = np.nonzero(np.triu(metric < 1.0, 1))
            for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
                dist = float(np.linalg.norm(rel[i, j]))
                problems.append(
                    f"vehicles[{i}].{which} and vehicles[{j}].{which}: {m.vehicles[i].id!r} and {m.vehicles[j].id!r} "
                    f"are {dist:.3g} m apart, inside each other's PAZ (D={m.paz.diameter:g} m, L={m.paz.height:g} m)"
                )
    if m.geofence is not None:
        lo, hi = np.array(m.geofence.min), np.array(m.geofence.max)
        for i, v in enumerate(m.vehicles):
            named = [("start", v.start)] + [(f"via[{j}]", p) for j, p in enumerate(v.via)] + [("goal", v.goal)]
            for name, p in named:
                arr = np.array(p)
                bad = [
                    f"{axis}={arr[a]:g} {'<' if arr[a] < lo[a] else '>'} {lo[a] if arr[a] < lo[a] else hi[a]:g}"
                    for a, axis in enumerate("xyz")
                    if not lo[a] <= arr[a] <= hi[a]
                ]
                if bad:
                    problems.append(
                        f"vehicles[{i}].{name}: {_fmt(p)} is outside the geofence "
                        f"{_fmt(m.geofence.min)}..{_fmt(m.geofence.max)} ({', '.join(bad)})"
                    )
    return problems
