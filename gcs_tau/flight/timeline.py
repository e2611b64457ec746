"""The flight a replay would make, as text (``gcs-tau replay --dry-run``): pure, sends nothing."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gcs_tau.flight.checks import up_component
from gcs_tau.flight.options import SETTLE_TIME, FlightLimits, FlyOptions
from gcs_tau.flight.rate import choose_rate
from gcs_tau.planning.planfile import Plan


def _point(p: ArrayLike) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in np.asarray(p, float)) + ")"


def timeline(plan: Plan, opts: FlyOptions) -> list[str]:
    """The flight a replay would make, as text lines (pure; sends nothing); the setpoint rate ``--rate`` or,
    the autopilots not known yet, the one the plan needs on any (:func:`gcs_tau.flight.rate.choose_rate`).

    Per vehicle: takeoff (vertical climb to the start), pre-positioning (hold at the
    start until the synchronised start), a delayed start, the via points and inserted
    waypoints with their mission times, the arrival, the end action."""
    m = plan.mission
    rate = choose_rate(list(plan.trajectories.values()), float(m.tracking_tolerance), dict.fromkeys(plan.trajectories), opts.rate)
    lines = [f"mission {m.name!r}: {len(plan.trajectories)} vehicles, frame {m.frame}, arrival at t = {m.arrival_time:g} s, "
             f"setpoints at {rate.rate_hz:g} Hz, abort {opts.abort_action}, end {opts.end_action}"]
    if m.origin is not None:
        lines.append(f"origin lat {m.origin.lat:.7f} lon {m.origin.lon:.7f} alt {m.origin.alt:g} m AMSL")
    else:
        lines.append("origin: none (the mission cannot be flown without one)")
    specs = {v.id: v for v in m.vehicles}
    for vid, tr in plan.trajectories.items():
        lines.append(f"{vid}:")
        start = np.asarray(tr.start, float)
        lines.append(f"  takeoff      climb vertically to the start {_point(start)} (height {up_component(start, m.frame):.2f} m in the mission frame)")
        lines.append(f"  pre-position hold at the start within {FlightLimits.of(opts, float(m.tracking_tolerance)).hold:g} m until every vehicle holds, then t = 0 after {opts.start_delay:g} s")
        if tr.t_start > 1e-9:
            lines.append(f"  t = {0.0:6.2f}  delayed start: holds at the start until t = {tr.t_start:.2f} s")
        else:
            lines.append(f"  t = {0.0:6.2f}  leaves the start")
        via = [np.asarray(p, float) for p in (specs[vid].via if vid in specs else ())]
        for seg in tr.segments[:-1]:
            joint = np.asarray(seg.goal, float)
            kind = "via point" if any(np.allclose(joint, q, atol=1e-6) for q in via) else "waypoint (inserted by the planner)"
            lines.append(f"  t = {seg.t1:6.2f}  {kind} {_point(joint)}")
        lines.append(f"  t = {tr.t_end:6.2f}  arrival at the goal {_point(np.asarray(tr.goal, float))}")
        lines.append(f"  t = {max(tr.t_end, m.arrival_time) + SETTLE_TIME:6.2f}  end action: {opts.end_action}")
    return lines
