"""The cases the flyability study flies (pure: missions only, no flight).

Two fleets, one kind of case each, every case planned by every method (a paired design):

- **sim** (:func:`sim_case`): a case of ``gcs-tau bench paper`` (:func:`gcs_tau.study.scenario.make_case`,
  family ``slots`` or ``common-middle``), given a geodetic origin (:data:`SIM_ORIGIN`) so that the
  simulated fleet can stand below its starts, as the study plans it (its shared arrival time), and
  the same case flown back (``back``), so one fleet flies a case there and back with each method.
- **real** (:func:`ring_case_mission`): the real test fleet stands on the ring of
  :mod:`gcs_tau.sitl.ring` (radius 8 m); case ``c`` sends each vehicle from where it stands to the
  antipode through a *slot* :attr:`RingCase.offset` m to the left of the ring's centre (as seen
  from its start) and :attr:`RingCase.rise` m above the start altitude: the ``slots`` geometry of
  the paper's scenario on three vehicles (slots ``offset * sqrt(3)`` m apart), which the vehicles
  stop at (``tau-g``, ``tau-h``) or fly through (``tau-h-pass``). The shared arrival time is
  :data:`RING_SLACK` x the slowest vehicle's fastest straight-leg time (the study's rule,
  :func:`gcs_tau.study.scenario.arrival_time`). Flown back from the antipodes the case is the same
  geometry turned by 180 degrees about the centre, so a fleet flies case after case without a
  repositioning flight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from gcs_tau.core.mission import Mission, Origin
from gcs_tau.study import scenario

SIM_ORIGIN = Origin(47.397742, 8.545594, 488.0)
"""Geodetic origin (deg, deg, m AMSL) given to the study's cases for the simulated fleet."""
RING_SLACK = 1.2
"""Arrival time of a ring case / the fastest straight-leg time of its slowest vehicle (tighter than the study's 1.5: the ring's legs are short)."""
RING_LIMITS = (4.0, 2.0)
"""vmax (m/s), amax (m/s^2) per axis of the ring cases (the real-stack tests' limits)."""
OFFSET_RANGE = (2.4, 3.2)
"""m: the slot's distance from the ring's centre (slots 4.2-5.5 m apart, PAZ 4 m for ArduCopter)."""
RISE_RANGE = (0.0, 1.5)
"""m: the slot's height above the start altitude."""


@dataclass(frozen=True)
class RingCase:
    """One real-fleet case: the slot's offset from the centre and its rise (m), the planner's seed."""

    index: int
    offset: float
    rise: float
    planner_seed: int


def ring_case(index: int, seed: int) -> RingCase:
    """Case ``index`` of campaign ``seed`` (deterministic; independent streams per case)."""
    rng = np.random.default_rng([int(seed), 7, int(index)])
    return RingCase(int(index), float(np.round(rng.uniform(*OFFSET_RANGE), 3)), float(np.round(rng.uniform(*RISE_RANGE), 3)),
                    int(rng.integers(1, 10**6)))


def ring_routes(grounds: Sequence[np.ndarray], case: RingCase, centre: np.ndarray, start_alt: float) -> np.ndarray:
    """(N, 3, 3) start, slot, goal of each vehicle standing at ``grounds`` (ENU m): its start
    ``start_alt`` above its ground point, its goal the antipode about ``centre`` (2,), as high."""
    out = []
    c = np.asarray(centre, float)[:2]
    for g in grounds:
        p = np.asarray(g, float)[:2]
        u = (c - p) / np.linalg.norm(c - p)
        slot = c + case.offset * np.array([-u[1], u[0]])
        out.append([[p[0], p[1], start_alt], [slot[0], slot[1], start_alt + case.rise], [2 * c[0] - p[0], 2 * c[1] - p[1], start_alt]])
    return np.asarray(out, float)


def ring_arrival_time(routes: np.ndarray) -> float:
    """:data:`RING_SLACK` x the slowest route's fastest straight-leg time (stop at the slot), rounded up (s)."""
    legs = np.diff(routes, axis=1)
    total = scenario.fastest_leg_time(legs, *RING_LIMITS).sum(axis=1)
    return float(math.ceil(RING_SLACK * float(total.max())))


def ring_case_mission(name: str, ids: Sequence[str], grounds: Sequence[np.ndarray], case: RingCase, method: str, *,
                      origin: tuple[float, float, float], centre: np.ndarray, start_alt: float, tolerance: float,
                      safe_distance: float = 1.0) -> str:
    """The mission YAML of ``case`` flown by ``method`` (a :data:`gcs_tau.study.scenario.METHODS` name)
    from where the vehicles ``ids`` stand (``grounds``); the PAZ sized for ``tolerance`` (m) as the
    real-stack missions are (:func:`gcs_tau.sitl.ring.crossing_mission`)."""
    strategy, via_mode = scenario.method_parts(method)
    routes = ring_routes(grounds, case, centre, start_alt)
    paz = 2.0 * (safe_distance + 2.0 * tolerance)
    lines = [f"name: {name}", "frame: enu", f"origin: {{lat: {origin[0]}, lon: {origin[1]}, alt: {origin[2]}}}",
             f"arrival_time: {ring_arrival_time(routes):g}", f"limits: {{vmax: {RING_LIMITS[0]}, amax: {RING_LIMITS[1]}}}",
             f"paz: {{diameter: {paz:g}, height: {paz:g}}}", f"safe_distance: {safe_distance}", f"tracking_tolerance: {tolerance}",
             "geofence: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 12.0]}",
             f"planner: {{strategy: {strategy}, particles: 40, iterations: 150, seed: {case.planner_seed}}}",
             f"via_mode: {via_mode}", "vehicles:"]
    f = lambda p: "[" + ", ".join(f"{x:.3f}" for x in p) + "]"
    for vid, (s, v, g) in zip(ids, routes, strict=True):
        lines.append(f"  - {{id: {vid}, start: {f(s)}, via: [{f(v)}], goal: {f(g)}}}")
    return "\n".join(lines) + "\n"


def reversed_mission(mission: Mission) -> Mission:
    """``mission`` flown back: every vehicle from its goal through its via points in reverse order to
    its start (the same arrival time: a straight-leg route takes as long either way)."""
    vehicles = tuple(replace(v, start=v.goal, goal=v.start, via=tuple(reversed(v.via))) for v in mission.vehicles)
    return replace(mission, name=f"{mission.name}-back", vehicles=vehicles)


def sim_case(n_uav: int, index: int, seed: int, layout: str = "slots", *, back: bool = False) -> scenario.Case:
    """Case ``index`` of ``gcs-tau bench paper --scenario LAYOUT --seed SEED`` with ``n_uav`` vehicles,
    its mission given :data:`SIM_ORIGIN` (the simulated fleet stands on the ground below the starts);
    ``back``: the same case flown back (:func:`reversed_mission`; starts and goals are drawn alike, so it
    is a case of the family as well, and the fleet that flew the case there stands at its starts)."""
    case = scenario.make_case(n_uav, index, seed, scenario.PaperScenario(layout=layout))
    mission: Mission = replace(case.mission, origin=SIM_ORIGIN)
    if back:
        mission = reversed_mission(mission)
    return replace(case, name=mission.name, mission=mission)
