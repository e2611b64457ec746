"""``gcs-tau report LOGDIR [--plot [OUT]]``: the summary of a flight as a table.

Reads ``LOGDIR/summary.json``; when the flight never finished writing it (the GCS was
killed), the figures are recomputed from the tracks and the plan in the folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "report"
HELP = "print the summary of a flight log (per-vehicle arrival and tracking errors, separation, abort reason); --plot draws it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logdir", metavar="LOGDIR", help="a flight log folder written by gcs-tau fly/replay")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="OUT",
                   help="also draw the flight (planned vs flown, tracking error, separation) to OUT (default LOGDIR/flight.png)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")


def _f(x: Any, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}f}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The flight summary as a text table (the one ``fly`` prints at the end)."""
    lines = [f"flight of {s.get('mission')!r}: {s.get('status', '?').upper()}"]
    if s.get("reason"):
        lines.append(f"reason: {s['reason']}")
    for c in s.get("failed_checks") or []:
        lines.append(f"  check failed: {c['vehicle']}: {c['check']}: {c['detail']}")
    vehicles = s.get("vehicles") or {}
    if vehicles:
        head = f"{'vehicle':<10} {'autopilot':<9} {'arrival err':>11} {'pos err @T':>10} {'max track':>9} {'rms track':>9} {'setpoints':>9}  abort action"
        lines += [head, "-" * len(head)]
        for vid, v in vehicles.items():
            ab = v.get("abort_action")
            abort = "-" if not ab else (ab.get("action", "?") + (": " + ab["command"] if ab.get("command") else "") +
                                         ("" if ab.get("action") == "none" else (", confirmed" if ab.get("confirmed") else ", NOT confirmed")))
            lines.append(f"{vid:<10} {v.get('autopilot') or '-'!s:<9} {_f(v.get('arrival_time_error'), ' s'):>11} "
                         f"{_f(v.get('position_error_at_arrival'), ' m'):>10} {_f(v.get('max_tracking_error'), ' m'):>9} "
                         f"{_f(v.get('rms_tracking_error'), ' m'):>9} {v.get('setpoints_sent', 0):>9}  {abort}")
    sep = s.get("min_separation")
    if sep:
        lines.append(f"flown minimum separation: {sep['value']:.2f} m at t = {sep['t']:.2f} s ({sep['pair'][0]}-{sep['pair'][1]}), "
                     f"safe_distance {s.get('safe_distance')} m" + (f", plan {s['plan_min_separation']:.2f} m" if s.get("plan_min_separation") else ""))
    if s.get("arrival_spread") is not None:
        lines.append(f"arrival spread: {s['arrival_spread']:.3f} s (arrival time {s.get('arrival_time')} s)")
    t = s.get("setpoint_timing") or {}
    if t.get("count"):
        lines.append(f"setpoints: {t['count']} at {t.get('rate_hz')} Hz (speedup {t.get('speedup')}), lateness p50 {_f(t.get('late_p50_ms'), ' ms')}, "
                     f"p99 {_f(t.get('late_p99_ms'), ' ms')}, max {_f(t.get('late_max_ms'), ' ms')}; period jitter p99 "
                     f"{_f(t.get('jitter_p99_ms'), ' ms')}; skipped ticks {t.get('skipped_ticks', 0)}")
    return "\n".join(lines)


def load_or_rebuild(logdir: Path) -> dict[str, Any]:
    """summary.json; if the flight never finished (status running), figures recomputed from the tracks."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.log import SUMMARY, read_summary, read_track
    from gcs_tau.flight.summary import compute_summary

    if not (logdir / SUMMARY).exists():
        raise InputError(f"{logdir}: not a flight log folder (no {SUMMARY})")
    try:
        s = read_summary(logdir)
    except (OSError, ValueError) as err:
        raise InputError(f"{logdir / SUMMARY}: unreadable: {err}") from None
    if s.get("status") != "running":
        return s
    from gcs_tau.planning import planfile

    s["status"] = "incomplete"
    s["reason"] = "the flight never finished its log (gcs-tau was killed?); figures recomputed from the tracks"
    if (logdir / "plan.json").exists():
        plan = planfile.load_plan(logdir / "plan.json")
        tracks = {v: read_track(logdir / "track" / f"{v}.csv") for v in plan.trajectories if (logdir / "track" / f"{v}.csv").exists()}
        trajs = plan.trajectories
        flown = compute_summary(tracks, trajs, float(plan.mission.arrival_time),
                                max(float(max(tr.t_end for tr in trajs.values())), float(plan.mission.arrival_time)))
        for v, fig in flown["vehicles"].items():
            s.setdefault("vehicles", {}).setdefault(v, {}).update(fig)
        s["min_separation"] = flown["min_separation"]
        s["arrival_spread"] = flown["arrival_spread"]
    return s


def run(args: argparse.Namespace) -> int:
    import json

    logdir = Path(args.logdir)
    s = load_or_rebuild(logdir)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    if args.plot is not None:
        out = Path(args.plot) if args.plot else logdir / "flight.png"
        from gcs_tau.plot.flight import plot_flight

        path = plot_flight(logdir, out)
        print(f"plot: {path}")
    return 0
