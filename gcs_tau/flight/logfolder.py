"""A flight log folder read back whole (:func:`load_flight`): the flown plan, tracks, and attitude
and thrust from the tlogs, on the mission clock (layout: :mod:`gcs_tau.flight.log`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.flight.log import PLAN, SUMMARY, Track, read_events, read_summary, read_track

if TYPE_CHECKING:
    from gcs_tau.planning.planfile import Plan

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Telemetry:
    """Attitude and thrust of one vehicle from its ``.tlog``, on the mission clock.

    ``t_att`` (n,) s, ``roll``/``pitch``/``yaw`` (n,) rad and ``rates`` (n, 3) rad/s, roll, pitch and yaw
    speed (ATTITUDE: body frame, FRD); ``t_thr`` (m,) s, ``thrust`` (m,) percent (VFR_HUD.throttle, as
    ArduPilot and PX4 report it; ATTITUDE_TARGET.thrust x 100 when no VFR_HUD is logged);
    ``thrust_source`` names the message used ("" if none); ``t_demand`` (k,) s and ``thrust_demand`` (k,) percent:
    ATTITUDE_TARGET.thrust x 100 whenever logged (ArduCopter: the collective throttle demand before its tilt
    boost, not rounded to a percent as VFR_HUD's is).
    """

    t_att: Array
    roll: Array
    pitch: Array
    t_thr: Array
    thrust: Array
    thrust_source: str
    yaw: Array = field(default_factory=lambda: np.zeros(0))
    rates: Array = field(default_factory=lambda: np.zeros((0, 3)))
    t_demand: Array = field(default_factory=lambda: np.zeros(0))
    thrust_demand: Array = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class FlightData:
    """A flight log folder read back (:func:`load_flight`): the flown plan, tracks, telemetry and summary."""

    plan: Plan
    tracks: dict[str, Track]
    telemetry: dict[str, Telemetry]
    summary: dict[str, Any]
    clock_known: bool
    """True when the tlog times could be put on the mission clock (the flight reached its epoch)."""


def mission_clock(events: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> tuple[float, float] | None:
    """``(epoch_unix, speedup)`` of a flight: mission time = ``(unix - epoch_unix) * speedup``.

    From the ``epoch`` event and the flight options (``speedup`` 1 for real vehicles);
    None when the flight never reached its synchronised start.
    """
    from gcs_tau.core.errors import InputError, quoted

    def number(value: Any, where: str, default: float) -> float:
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{where}: expected a finite number, got {quoted(value)}")
        return float(value)

    options = summary.get("options")
    speedup = number(options.get("speedup") if isinstance(options, dict) else None, "summary.json: options.speedup", 1.0)
    for ev in events:
        if ev.get("event") == "start" and isinstance(ev.get("options"), dict):
            speedup = number(ev["options"].get("speedup"), "events.jsonl: start: options.speedup", speedup)
    if not speedup > 0:
        raise InputError(f"options.speedup: expected a positive number, got {speedup:g}")
    for ev in events:
        if ev.get("event") == "epoch" and ev.get("epoch_unix") is not None:
            return number(ev["epoch_unix"], "events.jsonl: epoch: epoch_unix", 0.0), speedup
    return None


def read_tlog(path: str | Path, clock: tuple[float, float] | None) -> Telemetry:
    """Roll, pitch, yaw and their rates (ATTITUDE) and thrust (VFR_HUD, else ATTITUDE_TARGET) from a ``.tlog``.

    Times: mission clock when ``clock`` is given, else seconds since the first record.
    """
    from gcs_tau.mavlink.dialect import mavutil

    att_t, roll, pitch, yaw, rates, thr_t, thr, tgt_t, tgt = [], [], [], [], [], [], [], [], []
    conn = mavutil.mavlink_connection(str(path))
    try:
        while True:
            msg = conn.recv_match(type=["ATTITUDE", "VFR_HUD", "ATTITUDE_TARGET"], blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            ts = float(getattr(msg, "_timestamp", 0.0))
            if kind == "ATTITUDE":
                att_t.append(ts)
                roll.append(msg.roll)
                pitch.append(msg.pitch)
                yaw.append(msg.yaw)
                rates.append((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
            elif kind == "VFR_HUD":
                thr_t.append(ts)
                thr.append(float(msg.throttle))
            else:
                tgt_t.append(ts)
                tgt.append(100.0 * float(msg.thrust))
    finally:
        conn.close()
    source = "VFR_HUD.throttle" if thr else ("ATTITUDE_TARGET.thrust" if tgt else "")
    t0 = min([x[0] for x in (att_t, thr_t, tgt_t) if x] or [0.0])

    def clocked(ts: list[float]) -> Array:
        a = np.asarray(ts, dtype=float)
        return (a - clock[0]) * clock[1] if clock else a - t0

    shown_t, shown = (thr_t, thr) if thr else (tgt_t, tgt)
    return Telemetry(clocked(att_t), np.asarray(roll, float), np.asarray(pitch, float), clocked(shown_t),
                     np.asarray(shown, float), source, np.asarray(yaw, float), np.asarray(rates, float).reshape(-1, 3),
                     clocked(tgt_t), np.asarray(tgt, float))


def load_flight(logdir: str | Path) -> FlightData:
    """Read a flight log folder (layout: the module docstring); ``InputError`` if it is not one."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.planning.planfile import load_plan

    root = Path(logdir)
    if not root.is_dir():
        raise InputError(f"{logdir}: not a folder")
    if not (root / PLAN).exists():
        raise InputError(f"{logdir}: not a flight log folder (no {PLAN}; see gcs-tau fly --log)")
    plan = load_plan(root / PLAN)
    summary: dict[str, Any] = {}
    if (root / SUMMARY).exists():
        try:
            summary = read_summary(root)
        except (OSError, ValueError) as err:
            raise InputError(f"{root / SUMMARY}: unreadable flight summary: {err}") from None
    clock = mission_clock(read_events(root), summary)
    tracks, telemetry = {}, {}
    for vid in plan.trajectories:
        tp = root / "track" / f"{vid}.csv"
        if tp.exists():
            tracks[vid] = read_track(tp)
        tl = root / f"{vid}.tlog"
        if tl.exists():
            telemetry[vid] = read_tlog(tl, clock)
    return FlightData(plan, tracks, telemetry, summary, clock is not None)
