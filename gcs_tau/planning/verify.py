"""The pre-flight verdict on a plan, from its trajectories alone.

:func:`verify_plan` checks, without the planner:

- the plan's vehicles are the mission's (same ids, same order); every segment uses the
  strategy's law (``oaat``: straight segments, equal k on all axes);
- each trajectory starts at the vehicle's ``start`` at or after t = 0, passes its ``via``
  points in order (as segment joints), ends at its ``goal`` exactly at ``arrival_time``;
  a vehicle whose mission ``via_mode`` is ``stop`` must have a ``stop`` trajectory; a
  ``pass`` trajectory must come within ``via_tolerance`` of every via point
  (:meth:`Trajectory.passes`: the distance at a time it returns, so a witness);
- per-axis peak velocity and acceleration (exact, :meth:`Trajectory.peak_velocity`; for
  overlapping legs, of the summed motion) within ``limits``;
- geofence: every segment point is inside the box. This is exact in continuous time:
  on a segment every axis moves monotonically from start to goal (the coupled gap
  ``g = u^(1/k)`` decreases from 1 to 0 for every law), so a segment stays in the box
  spanned by its end points; where two legs overlap, the box of the sum is the sum of
  the two legs' ranges (:meth:`Trajectory.extent`, a sound bound);
- PAZ (Eq. 13) and the separation margin ``safe_distance + 2 * tracking_tolerance``
  (:attr:`gcs_tau.core.mission.Mission.separation_margin`: vehicles each within the tracking
  tolerance of their plans stay ``safe_distance`` apart) for every pair over the whole
  mission, proven between samples (:func:`gcs_tau.planning.proof.prove_clearance`).

Every problem is a sentence naming the vehicle(s), the field and the time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs_tau.core import tau
from gcs_tau.core.mission import STRATEGIES, law_of
from gcs_tau.planning.planfile import Plan
from gcs_tau.planning.proof import minimum_distance, prove_clearance, sample_positions

TOL_TIME = 1e-9
"""s: tolerance on arrival and start times (floating-point rounding)."""
TOL_POS = 1e-9
"""m: tolerance on route points."""
TOL_REL = 1e-9
"""Relative tolerance on the limits."""


@dataclass(frozen=True)
class Separation:
    """Smallest centre-to-centre distance ``value`` (m) at time ``t`` (s) between ``pair``."""

    value: float
    t: float
    pair: tuple[str, str]


@dataclass(frozen=True)
class Verdict:
    """``ok`` iff ``problems`` is empty; ``min_separation`` over the whole mission."""

    ok: bool
    problems: list[str] = field(default_factory=list)
    min_separation: Separation = Separation(float("inf"), 0.0, ("", ""))


def _fmt(p: Any) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in p) + "]"


PEAK_BATCH = 256
"""Coupling coefficients whose exact peak factors are computed together (bounds the temporaries)."""


def _warm_peak_factors(plan: Plan) -> None:
    """Exact peak factors of every segment's k, a batch at a time, into the per-(law, k) cache
    of :func:`gcs_tau.core.tau.peak_factors` that the per-vehicle checks read (each k's value
    does not depend on its batch). A k outside its law's range is left to those checks."""
    by_law: dict[str, list[float]] = {}
    for traj in plan.trajectories.values():
        for seg in traj.segments:
            by_law.setdefault(seg.law, []).extend(seg.k)
    for law, ks in by_law.items():
        k = np.unique(np.asarray(ks, dtype=float))
        try:
            for c in range(0, k.size, PEAK_BATCH):
                tau.peak_factors(law, k[c : c + PEAK_BATCH])
        except ValueError:
            return


def verify_plan(plan: Plan, *, dt: float = 0.1) -> Verdict:
    """Verify ``plan`` (see the module doc); ``dt`` (s) is the proof's initial sample step."""
    m = plan.mission
    _warm_peak_factors(plan)
    problems: list[str] = []
    ids = list(plan.trajectories)
    if tuple(ids) != m.ids:
        problems.append(f"vehicles: the plan has {ids} but the mission has {list(m.ids)} (same ids, same order)")
    law = law_of(plan.strategy) if plan.strategy in STRATEGIES else None
    if law is None:
        problems.append(f"strategy: unknown strategy {plan.strategy!r}")
    specs = {v.id: v for v in m.vehicles}
    T = m.arrival_time
    for vid, traj in plan.trajectories.items():
        spec = specs.get(vid)
        if spec is None:
            continue
        if traj.via_mode != "stop" and spec.via_mode == "stop":
            problems.append(
                f"{vid}: flies through its via points (via_mode {traj.via_mode}) but the mission asks it to stop "
                "at them (via_mode stop)"
            )
        for j, seg in enumerate(traj.segments):
            if law is not None and seg.law != law:
                problems.append(f"{vid}: segment {j} uses {seg.law}, strategy {plan.strategy} flies {law}")
            if plan.strategy == "oaat" and not (seg.k[0] == seg.k[1] == seg.k[2]):
                problems.append(f"{vid}: segment {j} is not straight (k={_fmt(seg.k)}), oaat flies straight lines")
        if not np.allclose(traj.start, spec.start, rtol=0.0, atol=TOL_POS):
            problems.append(f"{vid}: starts at {_fmt(traj.start)}, the mission's start is {_fmt(spec.start)}")
        if not np.allclose(traj.goal, spec.goal, rtol=0.0, atol=TOL_POS):
            problems.append(f"{vid}: ends at {_fmt(traj.goal)}, the mission's goal is {_fmt(spec.goal)}")
        if traj.t_start < -TOL_TIME:
            problems.append(f"{vid}: starts moving at t={traj.t_start:g} s, before the mission clock's 0")
        if abs(traj.t_end - T) > TOL_TIME:
            problems.append(f"{vid}: reaches its goal at t={traj.t_end:.9g} s, not at arrival_time {T:g} s")
        joints = traj.waypoints[1:-1]
        passes = traj.passes() if traj.via_mode != "stop" else []
        pos = 0
        for vi, p in enumerate(spec.via):
            hit = [q for q in range(pos, len(joints)) if np.allclose(joints[q], p, rtol=0.0, atol=TOL_POS)]
            if not hit:
                problems.append(f"{vid}: does not pass via[{vi}] {_fmt(p)} (in order, as a segment joint)")
                break
            pos = hit[0] + 1
            if passes and passes[hit[0]].distance > m.via_tolerance * (1.0 + TOL_REL):
                ps = passes[hit[0]]
                problems.append(
                    f"{vid}: passes via[{vi}] {_fmt(p)} at {ps.distance:.4g} m (closest, t={ps.t:.4f} s), "
                    f"farther than via_tolerance {m.via_tolerance:g} m"
                )
        pv, pa = traj.peak_velocity(), traj.peak_acceleration()
        for a, axis in enumerate("xyz"):
            if pv[a] > m.limits.vmax * (1.0 + TOL_REL):
                problems.append(f"{vid}: peak |v{axis}| {pv[a]:.4g} m/s exceeds limits.vmax {m.limits.vmax:g} m/s")
            if pa[a] > m.limits.amax * (1.0 + TOL_REL):
                problems.append(f"{vid}: peak |a{axis}| {pa[a]:.4g} m/s^2 exceeds limits.amax {m.limits.amax:g} m/s^2")
        if m.geofence is not None:
            lo, hi = np.array(m.geofence.min), np.array(m.geofence.max)
            outside = False
            for q, p in enumerate(traj.waypoints):
                if np.any(p < lo - TOL_POS) or np.any(p > hi + TOL_POS):
                    outside = True
                    t_at = traj.segments[min(q, len(traj.segments) - 1)].t0 if q < len(traj.segments) else traj.t_end
                    problems.append(
                        f"{vid}: point {_fmt(p)} (t={t_at:.4g} s) is outside the geofence "
                        f"{_fmt(lo)}..{_fmt(hi)}"
                    )
            if traj.overlapping and not outside:
                for t_lo, t_hi, box_lo, box_hi in traj.extent():
                    if np.any(box_lo < lo - TOL_POS) or np.any(box_hi > hi + TOL_POS):
                        problems.append(
                            f"{vid}: between t={t_lo:.4g} s and t={t_hi:.4g} s its path cannot be proven inside "
                            f"the geofence {_fmt(lo)}..{_fmt(hi)} (bound {_fmt(box_lo)}..{_fmt(box_hi)})"
                        )
    trajs = list(plan.trajectories.values())
    t_end = max([T] + [tr.t_end for tr in trajs])
    names = list(plan.trajectories)
    margin = m.separation_margin
    sampled = sample_positions(trajs, t_end, dt=dt) if len(trajs) > 1 else None  # one grid for all three
    for label, inv in (
        ("PAZ", m.paz.inverse_semi_axes),
        ("separation margin", np.full(3, 1.0 / margin)),
    ):
        proof = prove_clearance(trajs, inv, t_end, dt=dt, positions=sampled)
        for pc in proof.problems:
            first, second = names[pc.i], names[pc.j]
            if label == "PAZ":
                what = f"inside each other's PAZ (Eq. 13 value {pc.distance**2:.4g} < 1)"
            else:
                what = (f"closer than safe_distance + 2 * tracking_tolerance = {margin:g} m "
                        f"({pc.distance * margin:.4g} m)")
            if pc.status == "conflict":
                problems.append(f"{first} and {second}: {what} at t={pc.t:.4f} s")
            else:
                problems.append(f"{first} and {second}: {label} clearance cannot be proven near t={pc.t:.4f} s")
    value, t_min, (i, j) = minimum_distance(trajs, t_end, dt=dt, positions=sampled)
    sep = Separation(float(value), float(t_min), (names[i], names[j]) if len(names) > 1 else ("", ""))
    return Verdict(not problems, problems, sep)


def via_passes(plan: Plan) -> dict[str, list[dict[str, Any]]]:
    """For every ``pass`` trajectory with joints, where it passed each: ``{id: [{"joint", "t",
    "point", "distance"}]}`` (``joint`` indexes the trajectory's waypoints; s, m)."""
    return {
        vid: [{"joint": ps.joint, "t": ps.t, "point": ps.point.tolist(), "distance": ps.distance} for ps in tr.passes()]
        for vid, tr in plan.trajectories.items()
        if tr.via_mode != "stop" and len(tr.segments) > 1
    }


def plan_metrics(plan: Plan, verdict: Verdict) -> dict[str, Any]:
    """Figures derived from the trajectories, for the plan file's ``metrics`` (``via_passes``
    only when some vehicle passes through its via points)."""
    sep = verdict.min_separation
    passes = via_passes(plan)
    return {
        "min_separation": {
            "value": sep.value if np.isfinite(sep.value) else None,
            "t": sep.t,
            "pair": list(sep.pair),
        },
        "length": {vid: tr.length() for vid, tr in plan.trajectories.items()},
        "delay": {vid: tr.t_start for vid, tr in plan.trajectories.items()},
        "peak_velocity": {vid: tr.peak_velocity().tolist() for vid, tr in plan.trajectories.items()},
        "peak_acceleration": {vid: tr.peak_acceleration().tolist() for vid, tr in plan.trajectories.items()},
        "problems": list(verdict.problems),
    } | ({"via_passes": passes} if passes else {})
