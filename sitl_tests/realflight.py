"""One flight of a real fleet, for the ``test_real_*`` tests and the benchmark (not a test module):
flown again when a stack failed by itself (:func:`fly_real`, :func:`stack_starved`,
:func:`recover`), and its real figures (:func:`flight_figures`, :func:`describe`).

A busy machine can fail a PX4 SIH by itself: its simulated sensors time out, or its simulated
vehicle or estimate jumps. That is not the ground station's doing, so such a flight is flown
once more after the vehicle that failed is power-cycled, and the second flight decides.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from realfleet import SIH_SENSORS, RealFleet, RealVehicle

from gcs_tau.flight.figures import hold_error
from gcs_tau.flight.log import read_events, read_summary, read_track
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.planning.planfile import load_plan

# --------------------------------------------------------------------------- a stack starved by the machine

STARVED_SIGNS = ("No valid data from", "failed: TIMEOUT")
"""What PX4 SIH says when its own simulated sensors time out ("Preflight Fail: No valid data from
Baro 0", "BARO #0 failed: TIMEOUT!"): the SIH module, which simulates them inside the autopilot's
process, was not scheduled in time. It then declares a failsafe and lands or terminates."""
AGAIN = "log-again"
"""The log folder of a flight flown again after a stack starved (:func:`fly_real`)."""


ESTIMATE_JUMP = 10.0
"""m/s^2: a PX4 SIH velocity estimate changing faster than this between two samples (and by 0.8 m/s
or more) was reset, not flown: the quadrotor tilts at most 35 deg (< 7 m/s^2) and the plans ask
2 m/s^2. Seen beside two CPU hogs: 1.73 -> 0.42 m/s in 0.09 s, then a 2.2 m "tracking error"
against an estimate the vehicle no longer flew by, and no STATUSTEXT."""


def _sends(tlog: Path, mtype: str) -> bool:
    """Whether the vehicle of ``tlog`` sent any ``mtype`` message."""
    conn = mavutil.mavlink_connection(str(tlog))
    try:
        return conn.recv_match(type=mtype, blocking=False) is not None
    finally:
        conn.close()


def stack_starved(log: Path) -> str | None:
    """Why a stack of the flight in ``log`` failed by itself, or None: the first of
    :data:`STARVED_SIGNS` a vehicle said (``"px1: ..."``, from its tlog: only the stack's own words
    count), a PX4 refused for pre-arm checks failing with no reason but the simulated sensors
    (:data:`SIH_SENSORS`) its SYS_STATUS reports unhealthy, or with no reason at all while it sent
    no BATTERY_STATUS (SIH's battery simulation stopped: seen beside two CPU hogs, its pre-arm
    checks had passed a minute before), or a PX4 velocity estimate that jumped
    (:data:`ESTIMATE_JUMP`, from its track)."""
    for tlog in sorted(log.glob("*.tlog")):
        conn = mavutil.mavlink_connection(str(tlog))
        try:
            while (m := conn.recv_match(type="STATUSTEXT", blocking=False)) is not None:
                text = str(m.text).strip()
                if any(sign in text for sign in STARVED_SIGNS):
                    return f"{tlog.stem}: {text}"
        finally:
            conn.close()
    summary = read_summary(log)
    for check in summary.get("failed_checks") or []:
        tlog = log / f"{check['vehicle']}.tlog"
        detail = str(check["detail"])
        if check["check"] != "armable" or summary["vehicles"].get(check["vehicle"], {}).get("autopilot") != "px4":
            continue
        head = "pre-arm checks fail: SYS_STATUS reports "
        said = detail.removeprefix(head).removesuffix(" unhealthy")
        if detail.startswith(head) and set(said.split(", ")) <= set(SIH_SENSORS):  # no refusal text, only simulated sensors
            return f"{check['vehicle']}: pre-arm checks failing, SYS_STATUS reports {said} unhealthy (PX4 SIH's simulated sensors stopped)"
        if "no reason sent" in detail and tlog.exists() and not _sends(tlog, "BATTERY_STATUS"):
            return (f"{check['vehicle']}: pre-arm checks failing with no reason and no BATTERY_STATUS sent "
                    "(PX4 SIH's simulated battery stopped publishing)")
    for vid, v in summary["vehicles"].items():
        path = log / "track" / f"{vid}.csv"
        if v.get("autopilot") != "px4" or not path.exists():
            continue
        tr = read_track(path)
        dt, dv = np.diff(tr.t), np.linalg.norm(np.diff(tr.vel, axis=0), axis=1)
        jump = (dt > 0) & (dv >= 0.8) & (dv > ESTIMATE_JUMP * np.where(dt > 0, dt, 1.0))
        if jump.any():
            k = int(np.argmax(jump))
            return f"{vid}: velocity estimate jumped by {dv[k]:.2f} m/s in {dt[k]:.2f} s at t = {tr.t[k]:.1f} s (PX4 SIH's simulated vehicle or its estimate)"
    return None


def recover(fleet: RealFleet, vehicles: Sequence[RealVehicle], starved: str) -> list[str]:
    """After a flight in which a stack failed by itself (``starved``, ``"px3: why"`` from
    :func:`stack_starved`): ``vehicles`` landed and settled (:meth:`RealFleet.settle`), and the
    vehicle that failed power-cycled where it lies unless settling did. A quiet benchmark run saw
    why: a PX4 SIH whose simulated vehicle stopped dead at 2.3 m/s mid-flight (its velocity
    estimate jumped, its attitude froze) landed, reported healthy sensors and passing pre-arm
    checks, and then never climbed above 1.3 m again. The fleet is then spread out
    (:meth:`RealFleet.spread_out`): a flight that failed mid-way can leave two vehicles inside each
    other's PAZ, from where the flight again cannot be planned. Returns the power-cycles done
    (``"px3: why"``)."""
    before = len(fleet.restarted)
    fleet.settle(vehicles)
    vid, _, why = starved.partition(": ")
    failed = [v for v in vehicles if v.id == vid and not any(r.startswith(f"{vid}:") for r in fleet.restarted[before:])]
    for v in failed:
        fleet.restart(v, f"its stack failed by itself in the flight before ({why})")
    if failed:
        fleet.settle(failed)
    fleet.spread_out()
    return fleet.restarted[before:]


def fly_real(fleet: RealFleet, vehicles: Sequence[RealVehicle], folder: Path, fly: Any) -> tuple[int, Path]:
    """``fly(mission_folder, log)`` (a ``gcs-tau fly`` of ``vehicles``, returning its exit code) with
    the log in ``folder/log``; flown once more, from where the vehicles then stand, when it failed
    because a stack failed by itself (:func:`stack_starved`: its simulated sensors timed out, or its
    estimate was reset): a machine too busy for PX4 SIH, not the ground station. The vehicle that
    failed is power-cycled first (:func:`recover`). The second flight decides; its log is
    ``folder/AGAIN/log`` and its figures say why (:func:`flight_figures`). Returns ``(exit code, log)``."""
    log = folder / "log"
    code = fly(folder, log)
    starved = stack_starved(log) if code != 0 else None
    if starved is None:
        return code, log
    again = folder / AGAIN
    again.mkdir()
    (again / "starved.txt").write_text(starved + "\n")
    restarted = recover(fleet, vehicles, starved)
    if restarted:
        (again / "starved.txt").write_text(f"{starved}; restarted {'; '.join(restarted)}\n")
    return fly(again, again / "log"), again / "log"


# --------------------------------------------------------------------------- figures of a flown log


def flight_figures(log: Path) -> dict[str, Any]:
    """The real figures of one flight from its log: per vehicle RMS/max tracking error (m), the error
    holding its start before the synchronised start (m), its arrival time error (the summary's: its
    time lag, s), error at arrival (m) and time to ready (s); the arrival spread (s); flown vs planned
    minimum separation (m)."""
    s = read_summary(log)
    ready = {e["vehicle"]: e["after_s"] for e in read_events(log) if e["event"] == "ready"}
    plan = load_plan(log / "plan.json")
    per = {}
    for vid, v in s["vehicles"].items():
        tr = read_track(log / "track" / f"{vid}.csv") if (log / "track" / f"{vid}.csv").exists() else None  # none when refused
        per[vid] = {"autopilot": v.get("autopilot"), "rms": v.get("rms_tracking_error"), "max": v.get("peak_tracking_error"),
                    "hold": hold_error(tr, plan.trajectories[vid], -float(s["options"]["start_delay"])) if tr is not None else None,
                    "arrival_error": v.get("arrival_time_error"), "end_error": v.get("position_error_at_arrival"), "ready_s": ready.get(vid)}
    starved = log.parent / "starved.txt"
    return {"status": s["status"], "reason": s["reason"], "vehicles": per, "arrival_spread": s["arrival_spread"],
            "flown_again": starved.read_text().strip() if log.parent.name == AGAIN and starved.exists() else None,
            "flown_separation": (s["min_separation"] or {}).get("value"), "planned_separation": s["plan_min_separation"],
            "tracking_limit": s["tracking_limit"], "safe_distance": s["safe_distance"]}


def describe(name: str, f: dict[str, Any]) -> str:
    """One block of text of a flight's figures, for the session's summary."""
    def num(x: Any, unit: str, fmt: str = ".2f") -> str:
        return "-" if x is None else f"{x:{fmt}} {unit}"

    lines = [f"{name}: {f['status']}" + (f" ({f['reason']})" if f.get("reason") else "")
             + f"; arrival spread {num(f['arrival_spread'], 's')}; separation flown "
             + f"{num(f['flown_separation'], 'm')} vs planned {num(f['planned_separation'], 'm')} "
             + f"(safe {f['safe_distance']:g} m, tolerance {f['tracking_limit']:g} m)"
             + (f"; flown again after the stack starved ({f['flown_again']})" if f.get("flown_again") else "")]
    for vid, v in f["vehicles"].items():
        lines.append(f"    {vid:<5} {v['autopilot'] or '?':<9} RMS {num(v['rms'], 'm')}  max {num(v['max'], 'm')}  "
                     f"hold {num(v['hold'], 'm')}  arrival {num(v['arrival_error'], 's', '+.2f')}  "
                     f"end {num(v['end_error'], 'm')}  ready {num(v['ready_s'], 's', '.1f')}")
    return "\n".join(lines)
