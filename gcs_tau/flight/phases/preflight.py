"""Pre-flight: every vehicle's checks, its frame, its plan prepared for delivery, the operator's confirmation."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Literal

import numpy as np

from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.checks import CheckResult, checks_table, failure_text, preflight_checks
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.telemetry import mission_position
from gcs_tau.flight.vehicle import ConnectedVehicle, ReadyVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS


def preflight(
    s: Session,
    vehicles: Mapping[str, ConnectedVehicle],
    *,
    stream_until: float,
    confirm: Callable[[str], bool] | None,
) -> dict[str, ReadyVehicle]:
    """Check every vehicle and prepare its plan's delivery (until ``stream_until`` mission s);
    ask ``confirm`` (None: do not ask) and check again after the answer.

    ``Refused`` (with the failed checks) when the mission has no origin, a check fails or
    the operator says no; nothing is armed then."""
    s.phase = "checks"
    o = s.mission.origin
    if o is None:
        raise Refused("the mission has no origin (lat, lon, alt): it can be planned but not flown; add origin: to the mission")
    frames: dict[str, sp.VehicleFrame] = {}
    for vid, v in vehicles.items():
        eo = v.link.state.origin
        if eo is not None:
            frames[vid] = sp.VehicleFrame.build(s.mission.frame, (o.lat, o.lon, o.alt), (eo.lat, eo.lon, eo.alt))
            s.telemetry[vid].vframe = frames[vid]
    checks = run_checks(s, vehicles)
    failed = [c for c in checks if not c.ok]
    for c in checks:
        s.event("check", c.vehicle, check=c.check, ok=c.ok, detail=c.detail)
    s.console.line(checks_table(checks, list(vehicles)))
    if failed:
        raise Refused("pre-flight checks failed, nothing armed: " + "; ".join(failure_text(c) for c in failed), failed)
    s.event("checks passed", say="pre-flight checks passed for every vehicle")
    ready = {vid: _ready(s, v, frames[vid], stream_until) for vid, v in vehicles.items()}
    if confirm is not None:
        text = (f"Arm and fly {len(vehicles)} vehicles ({', '.join(vehicles)}), arrival at t = {s.mission.arrival_time:g} s, "
                f"abort action {s.opts.abort_action}, end action {s.opts.end_action}?")
        if not confirm(text):
            raise Refused("not confirmed by the operator")
        s.event("confirmed")
        # the operator took time: read what arrived meanwhile and check again
        s.hub.wait_until(lambda: False, s.wall(1.0))
        again = [c for c in run_checks(s, vehicles) if not c.ok]
        if again:
            raise Refused("pre-flight checks failed after the confirmation, nothing armed: " + "; ".join(failure_text(c) for c in again))
    return ready


def run_checks(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> list[CheckResult]:
    """:func:`preflight_checks` of every vehicle, on what its link knows now."""
    out: list[CheckResult] = []
    for vid, v in vehicles.items():
        st = v.link.state
        pos = None if st.position is None else mission_position(s.mission, st.position.lat, st.position.lon, st.position.alt)
        out += preflight_checks(vid, st, start=v.plan.start, frame=s.mission.frame, position=pos,
                                rx_age=v.link.rx_age() * s.opts.speedup, opts=s.opts, forced_autopilot=v.plan.entry.autopilot)
    return out


def _ready(s: Session, v: ConnectedVehicle, vframe: sp.VehicleFrame, stream_until: float) -> ReadyVehicle:
    """The vehicle's autopilot and heading, its plan prepared for delivery (it passed the checks; the
    airframe drag its fleet entry gives fed forward, ``--drag-feed-forward``)."""
    ap = v.link.require_autopilot()
    yaw: float | Literal["track"]
    if s.opts.yaw == "hold":
        p = v.link.state.position
        hdg = p.hdg if p is not None else None
        yaw = float(sp.wrap_pi((hdg or 0.0) - vframe.yaw_offset))
    elif s.opts.yaw == "track":
        yaw = "track"
    else:
        yaw = math.radians(float(s.opts.yaw))
    s.delivery.prepare(v.id, v.link, v.plan.traj, vframe, autopilot=AUTOPILOTS[ap], yaw=yaw, until=stream_until,
                       drag=v.plan.entry.drag)
    if v.plan.entry.drag > 0:
        s.event("drag feed-forward", v.id, say=f"  {v.id}: linear drag {v.plan.entry.drag:g} /s fed forward in its setpoints",
                drag_per_s=v.plan.entry.drag)
    _, _, alt = vframe.to_global(v.plan.start[None, :])
    return ReadyVehicle(v.plan, ap, vframe, v.link, float(np.asarray(alt)[0]))
