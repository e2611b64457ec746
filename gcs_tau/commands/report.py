"""``gcs-tau report LOGDIR [--plot [OUT]]``: the summary of a flight as a table.

Reads ``LOGDIR/summary.json``; when the flight never finished writing it (the GCS was
killed), the figures are recomputed from the tracks and the plan in the folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

NAME = "report"
HELP = "print the summary of a flight log (per-vehicle arrival and tracking errors, separation, abort reason); --plot draws it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logdir", metavar="LOGDIR", help="a flight log folder written by gcs-tau fly/replay")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="OUT",
                   help="also draw the flight (planned vs flown, tracking error, separation) to OUT (default LOGDIR/flight.png)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")


class _Fields(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)


Num = Annotated[float, Field(allow_inf_nan=False)]


class _Abort(_Fields):
    action: str | None = None
    command: str | None = None
    confirmed: bool | None = None


class _Vehicle(_Fields):
    autopilot: str | None = None
    arrival_time_error: Num | None = None
    position_error_at_arrival: Num | None = None
    peak_tracking_error: Num | None = None
    rms_tracking_error: Num | None = None
    setpoints_sent: int = 0
    abort_action: _Abort | None = None


class _Separation(_Fields):
    value: Num
    t: Num
    pair: Annotated[list[str], Field(min_length=2, max_length=2)]
    unobserved_s: Num | None = None


class _Check(_Fields):
    vehicle: str
    check: str
    detail: str


class _Timing(_Fields):
    count: int = 0
    rate_hz: Num | None = None
    speedup: Num | None = None
    late_p50_ms: Num | None = None
    late_p99_ms: Num | None = None
    late_max_ms: Num | None = None
    jitter_p99_ms: Num | None = None
    gap_max_ms: Num | None = None
    skipped_ticks: int = 0


class _Summary(_Fields):
    """What ``report`` reads of ``summary.json`` (layout: :mod:`gcs_tau.flight.log`); other keys pass."""

    mission: str | None = None
    status: str = "?"
    reason: str | None = None
    failed_checks: list[_Check] | None = None
    vehicles: dict[str, _Vehicle] | None = None
    min_separation: _Separation | None = None
    safe_distance: Num | None = None
    plan_min_separation: Num | None = None
    arrival_spread: Num | None = None
    arrival_time: Num | None = None
    setpoint_timing: _Timing | None = None


def _f(x: Any, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}f}{unit}"


def format_summary(s: dict[str, Any]) -> str:
    """The flight summary as a text table (the one ``fly`` prints at the end); ``s`` as
    :func:`check_summary` accepts it."""
    from gcs_tau.core.errors import quoted

    lines = [f"flight of {quoted(s.get('mission'))}: {str(s.get('status') or '?').upper()}"]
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
            abort = "-" if not ab else ((ab.get("action") or "?") + (": " + ab["command"] if ab.get("command") else "") +
                                         ("" if ab.get("action") == "none" else (", confirmed" if ab.get("confirmed") else ", NOT confirmed")))
            lines.append(f"{vid:<10} {v.get('autopilot') or '-'!s:<9} {_f(v.get('arrival_time_error'), ' s'):>11} "
                         f"{_f(v.get('position_error_at_arrival'), ' m'):>10} {_f(v.get('peak_tracking_error'), ' m'):>9} "
                         f"{_f(v.get('rms_tracking_error'), ' m'):>9} {v.get('setpoints_sent', 0):>9}  {abort}")
    sep = s.get("min_separation")
    if sep:
        lines.append(f"flown minimum separation: {sep['value']:.2f} m at t = {sep['t']:.2f} s ({sep['pair'][0]}-{sep['pair'][1]}), "
                     f"safe_distance {s.get('safe_distance')} m" + (f", plan {s['plan_min_separation']:.2f} m" if s.get("plan_min_separation") else "")
                     + (f"; {sep['unobserved_s']:.1f} s not seen (telemetry gaps)" if sep.get("unobserved_s") else ""))
    if s.get("arrival_spread") is not None:
        lines.append(f"arrival spread: {s['arrival_spread']:.3f} s (arrival time {s.get('arrival_time')} s)")
    t = s.get("setpoint_timing") or {}
    opts = s.get("options")
    opts = opts if isinstance(opts, dict) else {}
    if t.get("count"):
        rate, speedup = t.get("rate_hz", opts.get("rate")), t.get("speedup", opts.get("speedup"))  # rate_hz, speedup: older logs
        lines.append(f"setpoints: {t['count']} at {rate} Hz (speedup {speedup}), lateness p50 {_f(t.get('late_p50_ms'), ' ms')}, "
                     f"p99 {_f(t.get('late_p99_ms'), ' ms')}, max {_f(t.get('late_max_ms'), ' ms')}; period jitter p99 "
                     f"{_f(t.get('jitter_p99_ms'), ' ms')}; longest gap {_f(t.get('gap_max_ms'), ' ms')}; skipped ticks {t.get('skipped_ticks', 0)}")
    lines += _link_lines(s.get("links"))
    lines += _radio_lines(s.get("sim"))
    return "\n".join(lines)


def _radio_lines(sim: object) -> list[str]:
    """One line per simulated radio of ``summary.json``'s ``sim.radio`` (``fly --sim --sim-radio``)."""
    from gcs_tau.sim.radio import figures_line

    radios = sim.get("radio") if isinstance(sim, dict) else None
    if not isinstance(radios, dict):
        return []
    out = []
    for url, fig in radios.items():
        try:
            out.append(f"simulated radio {url} ({fig['baud']} baud): {figures_line(fig)}")
        except (KeyError, TypeError, ValueError):
            out.append(f"simulated radio {url}: (figures unreadable)")
    return out


def _link_lines(links: object) -> list[str]:
    """One line per link of ``summary.json``'s ``links``: its vehicles, the mission's mean B/s up and
    down, the flight's peak, and what was predicted against its capacity."""
    if not isinstance(links, dict):
        return []
    out = []
    for url, link in links.items():
        if not isinstance(link, dict):
            continue
        m = link.get("mission") or {}
        up, down, pred = link.get("up") or {}, link.get("down") or {}, link.get("predicted") or {}
        cap = pred.get("capacity_Bps")
        out.append(f"link {url} ({', '.join(link.get('vehicles') or [])}): mission {_f(m.get('up_Bps'), '', 0)}/{_f(m.get('down_Bps'), '', 0)} B/s "
                   f"up/down, peak {_f(up.get('peak_Bps'), '', 0)}/{_f(down.get('peak_Bps'), '', 0)} B/s; predicted "
                   f"{_f(pred.get('total_Bps'), '', 0)} B/s" + (f" of {cap:g} B/s capacity" if cap else ""))
    return out


def check_summary(s: dict[str, Any], source: str) -> dict[str, Any]:
    """``s`` if every field :func:`format_summary` shows has the type the flight log gives it;
    ``InputError`` naming the field otherwise (a log folder is input: it may be edited or broken)."""
    from pydantic import ValidationError

    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.fleetfile import format_validation_error

    try:
        _Summary.model_validate(s)
    except ValidationError as err:
        raise InputError(format_validation_error(err, source)) from None
    return s


def load_or_rebuild(logdir: Path) -> dict[str, Any]:
    """summary.json; if the flight never finished (status running), figures recomputed from the tracks."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.log import SUMMARY, read_summary, read_track
    from gcs_tau.flight.summary import compute_summary

    if not (logdir / SUMMARY).exists():
        raise InputError(f"{logdir}: not a flight log folder (no {SUMMARY})")
    s = check_summary(read_summary(logdir), str(logdir / SUMMARY))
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


def start_figures(logdir: Path, s: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per vehicle, before the mission: ``climb_s`` (vehicle s from the takeoff command to its first setpoint
    at its start) and ``hold_rms_m`` (RMS distance from its start over the ``start_delay`` before t = 0),
    :mod:`gcs_tau.flight.figures`; {} when the log has no plan or tracks."""
    from gcs_tau.flight.figures import climb_times, hold_error
    from gcs_tau.flight.log import read_events, read_track
    from gcs_tau.planning import planfile

    if not (logdir / "plan.json").exists():
        return {}
    plan = planfile.load_plan(logdir / "plan.json")
    opts = s.get("options") if isinstance(s.get("options"), dict) else {}
    delay = opts.get("start_delay", 3.0) if opts else 3.0  # logs before start_delay was a flag: its default
    delay = float(delay) if isinstance(delay, (int, float)) and not isinstance(delay, bool) else 3.0
    speedup = opts.get("speedup", 1.0) if opts else 1.0
    speedup = float(speedup) if isinstance(speedup, (int, float)) and not isinstance(speedup, bool) and speedup > 0 else 1.0
    walls = climb_times(read_events(logdir)) if (logdir / "events.jsonl").exists() else {}
    climbs = {vid: wall * speedup for vid, wall in walls.items()}  # vehicle s
    out: dict[str, dict[str, float | None]] = {}
    for vid, traj in plan.trajectories.items():
        track = logdir / "track" / f"{vid}.csv"
        hold = hold_error(read_track(track), traj, -delay) if track.exists() else None
        if hold is not None or vid in climbs:
            out[vid] = {"climb_s": climbs.get(vid), "hold_rms_m": hold}
    return out


def format_start(figures: dict[str, dict[str, float | None]]) -> str:
    """``before the start: uav1 climb 8.2 s, hold 0.03 m RMS; ...``."""
    parts = [f"{vid} climb {_f(f['climb_s'], ' s', 1)}, hold {_f(f['hold_rms_m'], ' m RMS')}" for vid, f in figures.items()]
    return "before the start: " + "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    import json

    logdir = Path(args.logdir)
    s = load_or_rebuild(logdir)
    start = start_figures(logdir, s)
    if args.json:
        print(json.dumps({**s, "start": start} if start else s, indent=2))
    else:
        print(format_summary(s) + (f"\n{format_start(start)}" if start else ""))
    if args.plot is not None:
        from gcs_tau.core.fileio import check_output_file
        from gcs_tau.plot.flight import plot_flight
        from gcs_tau.plot.render import output_format

        out = Path(args.plot) if args.plot else logdir / "flight.png"
        output_format(out)
        check_output_file(out, "--plot")

        path = plot_flight(logdir, out)
        print(f"plot: {path}")
    return 0
