"""Readiness: wait until every connected vehicle can fly (GPS fix, EKF origin and home, a position
estimate, its own pre-arm checks), showing per vehicle what it still waits for on one live status line.

A fleet started together with ``gcs-tau fly`` needs this: ArduCopter 4.6 SITL sets its EKF
origin ~20 s after the first connection and uses GPS (LOCAL_POSITION_NED, arming allowed) at
~42 s; PX4 1.15 SIH has a global position and passes its arming checks after ~25-40 s.
``--wait-ready SECONDS`` (``FlyOptions.wait_ready``, vehicle seconds) bounds the wait; what is
still missing then fails the pre-flight checks, which say exactly what. ``--wait-ready 0``
only waits (up to 10 s) for the data the checks read, as before readiness existed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from gcs_tau.flight.checks import has_check_data, prearm_reason, waiting_for
from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import ConnectedVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS, REFUSAL_PREFIXES
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.link import VehicleLink

DATA_WAIT = 10.0
"""Vehicle s to wait for the data the checks read with ``--wait-ready 0``."""
REQUEST_PERIOD = 1.0
"""Vehicle s between two requests of a missing HOME_POSITION / GPS_GLOBAL_ORIGIN."""
MODE_RETRY = 3.0
"""Vehicle s between two requests of its arming mode to a vehicle still in a mode it cannot arm in (PX4: AUTO.LOITER)."""
READY_STABLE = 3.0
"""Vehicle s a vehicle that became ready during the wait, or sent a new refusal text, must stay ready
before the checks (one ready at the first look and quiet is not held back). Why: docs/simulator.md,
"Flight-side constants"."""


def _age(now: float, rx: float | None) -> float:
    return math.inf if rx is None else now - rx


def vehicle_waits(s: Session, link: VehicleLink, now: float | None = None) -> list[str]:
    """What the vehicle on ``link`` still waits for (:func:`gcs_tau.flight.checks.waiting_for`, ages
    in vehicle s); a PX4 vehicle in a mode it cannot arm in is not ``armable`` either."""
    now = time.monotonic() if now is None else now
    st = link.state
    speed = s.opts.speedup
    out = waiting_for(st, position_age=_age(now, st.position.rx if st.position else None) * speed,
                      local_age=_age(now, st.local.rx if st.local else None) * speed,
                      link_timeout=s.streams.report_timeout(s.opts.link_timeout), min_battery=s.opts.min_battery)
    if _needs_arming_mode(link) and "armable" not in out:
        out.append("armable")
    return out


def status_line(s: Session, waits: Mapping[str, list[str]], waited: float, limit: float) -> str:
    """``[ready] 12/120 s  uav1: EKF origin, armable  uav2: ready``: what each vehicle waits for."""
    parts = [f"[ready] {waited:.0f}/{limit:g} s"]
    for vid, items in waits.items():
        if not items:
            parts.append(f"{vid}: ready")
            continue
        text = ", ".join(items)
        if "armable" in items:
            why = prearm_reason(s.links[vid].state)
            if why:
                text += f" ({why})"
        parts.append(f"{vid}: {text}")
    return "  ".join(parts)


def wait_ready(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    """Wait until every vehicle is ready or ``wait_ready`` vehicle seconds passed (on the
    vehicles' clock, :meth:`Session.wait`), re-requesting home and EKF origin while missing and
    putting a disarmed PX4 vehicle that sits in a mode it cannot arm in (OFFBOARD after a
    landing, LAND, RTL) into AUTO.LOITER (not while it is in flight termination,
    :data:`gcs_tau.flight.checks.TERMINATED`). Logs one ``ready`` event per vehicle (with the wall
    seconds since its link opened) and a ``not ready`` event with what is missing when the time
    is up; never raises for a vehicle that is not ready (the pre-flight checks that follow say
    what is missing)."""
    s.phase = "ready"
    limit = s.opts.wait_ready
    if limit <= 0:
        _await_check_data(s, vehicles)
    else:
        _await_ready(s, vehicles, limit)
    _log_vehicle_data(s, vehicles)


def _await_ready(s: Session, vehicles: Mapping[str, ConnectedVehicle], limit: float) -> None:
    next_req = 0.0
    mode_sent: dict[str, float] = {}
    ready_at: set[str] = set()
    became: dict[str, float] = {}
    """vehicle s at which a vehicle became ready during the wait (absent: ready at the first look)"""
    waits: dict[str, list[str]] = {}
    clock = s.vehicle_clock()
    first = True
    refused: set[str] = set()
    """vehicles that sent a refusal text since the last look (PX4: "Preflight Fail: horizontal
    velocity unstable"): not settled yet"""

    def on_text(link: VehicleLink, msg: Any) -> None:
        if msg.get_type() == "STATUSTEXT" and str(msg.text).startswith(REFUSAL_PREFIXES):
            refused.add(link.name)

    for v in vehicles.values():
        v.link.handlers.append(on_text)

    def every_vehicle_ready() -> bool:
        nonlocal first
        now, vnow = time.monotonic(), clock()
        waits.update({vid: vehicle_waits(s, v.link, now) for vid, v in vehicles.items()})
        for vid in refused & set(vehicles):
            became[vid] = vnow
        refused.clear()
        for vid, items in waits.items():
            if not items and vid not in ready_at:
                ready_at.add(vid)
                if not first:
                    became[vid] = vnow
                s.event("ready", vid, after_s=round(now - vehicles[vid].opened, 3))
            elif items and vid in ready_at:
                ready_at.discard(vid)  # it lost something again (a GPS glitch): wait for it anew
        first = False
        return not any(waits.values()) and all(vnow - t >= READY_STABLE for t in became.values())

    def step(waited: float) -> None:
        nonlocal next_req
        for vid, v in vehicles.items():
            if _needs_arming_mode(v.link) and waited - mode_sent.get(vid, -math.inf) >= MODE_RETRY:
                ap = AUTOPILOTS[v.link.require_autopilot()]
                to = ap.arming_fallback
                if to is None:
                    continue
                if vid not in mode_sent:
                    s.event("mode for arming", vid, say=f"  {vid}: {ap.label} disarmed in {v.link.state.mode}, where it "
                            f"cannot arm: switching it to {to}", mode=v.link.state.mode, to=to)
                mode_sent[vid] = waited
                v.link.set_mode(to, **s.command_options())
        if waited >= next_req:
            next_req = waited + REQUEST_PERIOD
            for v in vehicles.values():
                _request_missing(v.link)
        s.console.status(status_line(s, waits, waited, limit))

    t0 = clock()
    step(0.0)
    try:
        ok = s.wait(every_vehicle_ready, limit, on_step=step)
    finally:
        for v in vehicles.values():
            v.link.handlers.remove(on_text)
    s.console.done()
    if ok:
        s.event("all ready", say=f"every vehicle ready after {clock() - t0:.1f} s")
    else:
        missing = {vid: items for vid, items in waits.items() if items}
        s.event("not ready", say=f"not ready after {limit:g} s: " + "; ".join(f"{v}: {', '.join(i)}" for v, i in missing.items()),
                missing=missing)


def _needs_arming_mode(link: VehicleLink) -> bool:
    """A disarmed vehicle in a mode its autopilot refuses to arm in (its heartbeat known)."""
    st = link.state
    return st.autopilot is not None and AUTOPILOTS[st.autopilot].cannot_arm_in(st)


def _request_missing(link: VehicleLink) -> None:
    st = link.state
    if st.home is None:
        link.request_message(message_id("HOME_POSITION"), attempts=1)
    if st.origin is None:
        link.request_message(message_id("GPS_GLOBAL_ORIGIN"), attempts=1)


def _await_check_data(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    """``--wait-ready 0``: wait (up to :data:`DATA_WAIT` vehicle s) only for the data the checks read."""
    next_req = REQUEST_PERIOD

    def request(waited: float) -> None:
        nonlocal next_req
        if waited >= next_req:
            next_req = waited + REQUEST_PERIOD
            for v in vehicles.values():
                _request_missing(v.link)

    s.wait(lambda: all(has_check_data(v.link.state) for v in vehicles.values()), DATA_WAIT, on_step=request)


def _log_vehicle_data(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    for vid, v in vehicles.items():
        st = v.link.state
        s.event("vehicle data", vid, home=asdict(st.home) if st.home else None, ekf_origin=asdict(st.origin) if st.origin else None,
                gps_fix=st.gps_fix_type, battery=st.battery_remaining)

