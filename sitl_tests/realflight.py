"""One flight of a real fleet, for the ``test_real_*`` tests (not a test module): flown again when
a stack failed by itself (:func:`fly_real`; :func:`gcs_tau.sitl.fleet.stack_starved` and
:func:`gcs_tau.sitl.fleet.recover`), and its real figures (:func:`flight_figures`, :func:`describe`).

A busy machine can fail a PX4 SIH by itself: its simulated sensors time out, or its simulated
vehicle or estimate jumps. That is not the ground station's doing, so such a flight is flown
once more after the vehicle that failed is power-cycled, and the second flight decides.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs_tau.flight.figures import hold_error
from gcs_tau.flight.log import read_events, read_summary, read_track
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sitl.fleet import RealFleet, RealVehicle, recover, stack_starved

AGAIN = "log-again"
"""The log folder of a flight flown again after a stack starved (:func:`fly_real`)."""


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
