"""What one vehicle still waits for before it can fly, its pre-flight checks (pure: they read what
the GCS knows of it) and their table."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.autopilots import AUTOPILOTS, REFUSAL_PREFIXES
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.state import VehicleState

Array = NDArray[np.float64]

KNOWN_HEARTBEAT_AUTOPILOTS = (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4)
"""HEARTBEAT ``autopilot`` values that name the autopilot (3 ArduPilot, 12 PX4)."""
PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK
"""SYS_STATUS sensor bit both autopilots use for "the pre-arm checks pass" (health) when they report it (present)."""
READINESS_ITEMS = ("heartbeat", "GPS fix", "EKF origin", "home", "position estimate", "battery", "armable", "disarmed")
"""What :func:`waiting_for` reports a vehicle still waits for, in the order a vehicle usually gets them."""
TERMINATED = "flight termination"
"""What :func:`waiting_for` reports for a vehicle in flight termination (alone: nothing else
matters until it leaves it). PX4 1.15 SIH, terminated 3 m up, fell, disarmed and left
TERMINATION by itself 5 s later (measured); a vehicle that does not needs a reboot."""


CHECK_REMEDIES = {
    "link": "check its radio or cable and its connect: in the fleet file, or a longer --link-timeout",
    "autopilot": "pass --autopilot {vehicle}=ardupilot|px4",
    "position estimate": "wait outdoors for a 3D GPS fix and the EKF origin (a longer --wait-ready)",
    "battery": "charge or swap its battery, or a lower --min-battery",
    "armable": "fix what the vehicle reports (its pre-arm messages are in the log)",
    "not armed": "disarm it (make sure nobody else is flying it)",
    "at start": "put it at its plan start, or a larger --start-tolerance",
    "start above": "put it on the ground below its start, or plan a higher start",
}
"""What to do about each failed pre-flight check (one place: :func:`failure_text` adds it)."""


@dataclass(frozen=True)
class CheckResult:
    """One pre-flight check of one vehicle."""

    vehicle: str
    check: str
    ok: bool
    detail: str


def up_component(p: Array, frame: str) -> float:
    """Height (m, up) of a mission-frame point."""
    return float(p[2]) if frame == "enu" else -float(p[2])


def has_check_data(state: VehicleState) -> bool:
    """True when the vehicle has sent everything the checks read (position, EKF origin,
    home, GPS fix, battery)."""
    return (state.position is not None and state.origin is not None and state.home is not None
            and state.gps_fix_type is not None and state.battery_remaining is not None)


def prearm_ok(state: VehicleState) -> bool | None:
    """Whether the vehicle's own pre-arm checks pass (SYS_STATUS ``PREARM_CHECK`` health), None
    when it does not report them (:meth:`gcs_tau.mavlink.autopilots.AutopilotType.prearm_reported`;
    an unknown autopilot reports them by the present bit)."""
    ap = AUTOPILOTS.get(state.autopilot) if state.autopilot is not None else None
    reported = ap.prearm_reported(state) if ap is not None else bool(state.sensors_present & PREARM_BIT)
    if not reported:
        return None
    return bool(state.sensors_health & PREARM_BIT)


def in_termination(state: VehicleState) -> bool:
    """True when the vehicle says it is in flight termination (HEARTBEAT ``system_status``
    ``MAV_STATE_FLIGHT_TERMINATION``, or as its autopilot shows it: PX4's TERMINATION mode)."""
    if state.autopilot is not None:
        return AUTOPILOTS[state.autopilot].in_termination(state)
    return state.system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION


def refusal_text(state: VehicleState) -> str | None:
    """The vehicle's latest STATUSTEXT saying why it cannot arm (``PreArm: ...``), or None."""
    for text in reversed(state.statustexts):
        if text.startswith(REFUSAL_PREFIXES):
            return text
    return None


def prearm_reason(state: VehicleState) -> str | None:
    """Why the vehicle's pre-arm checks fail as far as it says: its latest refusal STATUSTEXT
    (:func:`refusal_text`) and the sensors its SYS_STATUS reports unhealthy
    (:attr:`VehicleState.unhealthy_sensors`), joined by "; "; None when it says neither. PX4 1.15
    sends its refusals as STATUSTEXT only when they change, and a GCS that connects later sees none
    (measured: a PX4 SIH whose simulated barometer stopped sent "BARO #0 failed: TIMEOUT!" once;
    its SYS_STATUS reports the barometer unhealthy at 1 Hz)."""
    why = refusal_text(state)
    parts = [why] if why else []
    bad = state.unhealthy_sensors
    if bad:
        parts.append(f"SYS_STATUS reports {', '.join(bad)} unhealthy")
    return "; ".join(parts) or None


def waiting_for(state: VehicleState, *, position_age: float, local_age: float, link_timeout: float,
                min_battery: float) -> list[str]:
    """What the vehicle still waits for before it can fly (names from :data:`READINESS_ITEMS`); [] = ready.

    ``position_age`` / ``local_age``: vehicle seconds since its last GLOBAL_POSITION_INT /
    LOCAL_POSITION_NED (inf before one). A position estimate is both streaming within
    ``link_timeout``: ArduCopter sends GLOBAL_POSITION_INT from its attitude-only estimate
    long before LOCAL_POSITION_NED (once EKF3 uses GPS), PX4 SIH sends LOCAL_POSITION_NED at
    once and GLOBAL_POSITION_INT once it has a global fix. ``armable``: the vehicle reports
    its pre-arm checks passing (or does not report them). ``battery`` only when
    ``min_battery`` > 0 (the battery check needs a level). ``disarmed``: a vehicle still armed on
    the ground (MAV_LANDED_STATE_ON_GROUND; a landing has just ended: PX4 disarms ~2 s after
    touching down, ``COM_DISARM_LAND``), or armed before its first EXTENDED_SYS_STATE said where,
    is waited for until it disarms; one armed in the air is not (the pre-flight checks refuse
    it). A vehicle in flight termination
    (:func:`in_termination`) waits for :data:`TERMINATED` alone.
    """
    if state.heartbeats > 0 and in_termination(state):
        return [TERMINATED]
    out = []
    if state.heartbeats == 0:
        out.append("heartbeat")
    if state.gps_fix_type is None or state.gps_fix_type < 3:
        out.append("GPS fix")
    if state.origin is None:
        out.append("EKF origin")
    if state.home is None:
        out.append("home")
    if not (position_age <= link_timeout and local_age <= link_timeout):
        out.append("position estimate")
    if min_battery > 0 and state.battery_remaining is None:
        out.append("battery")
    if prearm_ok(state) is False:
        out.append("armable")
    if state.armed and state.landed_state in (None, mavlink.MAV_LANDED_STATE_ON_GROUND):
        out.append("disarmed")
    return out


def preflight_checks(
    vehicle: str,
    state: VehicleState,
    *,
    start: Array,
    frame: str,
    position: Array | None,
    rx_age: float,
    opts: FlyOptions,
    forced_autopilot: str | None = None,
) -> list[CheckResult]:
    """Every pre-flight check of one vehicle (pure: reads ``state`` only).

    ``start`` (3,) the plan start and ``position`` (3,) the vehicle's position, both in
    the mission frame (None when unknown). ``rx_age`` vehicle seconds since the last
    message. Checks: link alive, autopilot known (and agreeing with ``--autopilot``),
    position estimate good (3D GPS fix, EKF origin set, position streaming, GPS healthy
    when reported), battery >= ``opts.min_battery``, the vehicle's own pre-arm checks
    passing (when it reports them), not armed, horizontally within
    ``opts.start_tolerance`` of the start, and the start at least 1 m above the vehicle.
    """
    out: list[CheckResult] = []

    def add(check: str, ok: bool, detail: str) -> None:
        out.append(CheckResult(vehicle, check, bool(ok), detail))

    add("link", rx_age <= opts.link_timeout, (f"last message {rx_age:.1f} s ago" if math.isfinite(rx_age) else "no message received")
        + f" (limit {opts.link_timeout:g} s: --link-timeout)")
    ap = state.autopilot
    if ap is None:
        add("autopilot", False, f"HEARTBEAT autopilot={state.heartbeat_autopilot} is neither ArduPilot nor PX4")
    elif forced_autopilot is not None and forced_autopilot != ap and state.heartbeat_autopilot in KNOWN_HEARTBEAT_AUTOPILOTS:
        add("autopilot", False, f"HEARTBEAT says {ap} but --autopilot says {forced_autopilot}")
    else:
        add("autopilot", True, ap)
    problems = []
    if state.gps_fix_type is None:
        problems.append("no GPS_RAW_INT")
    elif state.gps_fix_type < 3:
        problems.append(f"GPS fix type {state.gps_fix_type} (< 3D)")
    if state.origin is None:
        problems.append("EKF origin not set (no GPS_GLOBAL_ORIGIN)")
    if state.position is None:
        problems.append("no GLOBAL_POSITION_INT")
    if "GPS" in state.unhealthy_sensors:
        problems.append("SYS_STATUS reports GPS unhealthy")
    add("position estimate", not problems, "; ".join(problems) or f"3D fix, {state.gps_satellites if state.gps_satellites is not None else '?'} satellites, EKF origin set")
    if opts.min_battery <= 0:
        add("battery", True, "check disabled (--min-battery 0)")
    elif state.battery_remaining is None or state.battery_remaining < 0:
        add("battery", False, "battery level unknown (SYS_STATUS/BATTERY_STATUS report -1); pass --min-battery 0 to fly without it")
    else:
        add("battery", state.battery_remaining >= opts.min_battery, f"{state.battery_remaining}% (minimum {opts.min_battery:g}%: --min-battery)")
    ok = prearm_ok(state)
    if in_termination(state):
        add("armable", False, f"in flight termination (mode {state.mode}): it flies only once it leaves it (or is rebooted)")
    elif ok is None:
        add("armable", True, "pre-arm checks not reported")
    else:
        why = prearm_reason(state)
        add("armable", ok, "pre-arm checks pass" if ok else "pre-arm checks fail" + (f": {why}" if why else " (no reason sent)"))
    add("not armed", not state.armed, "armed already (by someone else?)" if state.armed else "disarmed")
    if position is None:
        add("at start", False, "position unknown")
    else:
        d = float(np.hypot(*(np.asarray(position)[:2] - np.asarray(start)[:2])))
        add("at start", d <= opts.start_tolerance, f"{d:.2f} m horizontally from its plan start (tolerance {opts.start_tolerance:g} m: --start-tolerance)")
        climb = up_component(np.asarray(start), frame) - up_component(np.asarray(position), frame)
        add("start above", climb >= 1.0, f"climb of {climb:.2f} m to the start" + ("" if climb >= 1.0 else " (the start must be at least 1 m above the vehicle)"))
    return out


def failure_text(c: CheckResult) -> str:
    """One failed check in a refusal: ``uav2: battery: 20% (minimum 30%: --min-battery); to fly: ...``."""
    remedy = CHECK_REMEDIES.get(c.check)
    return f"{c.vehicle}: {c.check}: {c.detail}" + (f"; to fly: {remedy.format(vehicle=c.vehicle)}" if remedy else "")


def checks_table(checks: Sequence[CheckResult], vehicles: Sequence[str]) -> str:
    """The checks as a text table: one row per vehicle, one column per check (ok/FAIL/-)."""
    names: list[str] = []
    for c in checks:
        if c.check not in names:
            names.append(c.check)
    width = max(len(v) for v in vehicles) + 2
    lines = ["pre-flight checks:", " " * width + "  ".join(f"{n:<17}" for n in names)]
    for vid in vehicles:
        row = {c.check: c for c in checks if c.vehicle == vid}
        lines.append(f"{vid:<{width}}" + "  ".join(f"{('ok' if row[n].ok else 'FAIL') if n in row else '-':<17}" for n in names))
    return "\n".join(lines)
