"""The flight summary: the figures of a flight from its tracks and the plan (pure), and its setpoint timing.

:func:`compute_summary` is the one place the per-vehicle figures are computed, from the
tracks and the plan, so ``gcs-tau report`` and ``gcs-tau fly`` always agree.
:func:`vehicle_summary` and :func:`flight_summary` assemble ``summary.json`` (layout in
:mod:`gcs_tau.flight.log`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau import __version__
from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.log import Track
from gcs_tau.flight.monitor import tracking_errors
from gcs_tau.flight.streaming import StreamTarget
from gcs_tau.flight.vehicle import AbortOutcome, PlannedVehicle
from gcs_tau.mavlink.link import VehicleLink

Array = NDArray[np.float64]

LAG_SPAN = 5.0
"""s: the largest time lag :func:`time_lag` finds (either way); a flight later than that reports this."""
TRACK_GAP_S = 1.0
"""s: two samples of a track further apart than this (and than 4 of its median sample intervals) leave a gap that
the flown separation does not interpolate across: where a vehicle was then is not known."""
SEPARATION_CHUNK = 2_000_000
"""Pair distances :func:`min_separation` holds at once (memory ~ 24 bytes each, whatever the fleet size)."""


# --------------------------------------------------------------------------- flown figures (pure)


def time_lag(track: Track, plan: Trajectory, t_end: float, span: float = LAG_SPAN, step: float = 0.01) -> float | None:
    """The time shift ``d`` (s, positive = late) minimising the RMS tracking error against ``plan(t - d)``
    over the mission ``[0, t_end]``: how late the vehicle flew its plan. ``d`` within ``+-span``, to
    ``step``: searched on a 10-``step`` grid, then by ``step`` around the best; None for < 10 samples.

    It uses the whole flight, weighted by where the plan moves, so a position estimate that
    wanders 0.3-0.5 m (PX4 SIH with its default EKF2 noise settings) leaves it within ~0.3 s,
    where the first time within 0.5 m of the goal jumps by seconds (a tau-guided plan creeps
    the last metre at 0.3 m/s and less)."""
    sel = (track.t >= 0.0) & (track.t <= t_end)
    if sel.sum() < 10:
        return None
    t, p = track.t[sel], track.pos[sel]

    def best(shifts: NDArray[np.floating]) -> float:
        rms = [np.mean(tracking_errors(t - d, p, plan) ** 2) for d in shifts]
        return float(shifts[int(np.argmin(rms))])

    coarse = best(np.arange(-span, span + step / 2, 10 * step))
    fine = best(coarse + np.arange(-10, 11) * step)
    return float(np.clip(round(fine / step) * step, -span, span))


def interp_positions(t: Array, pos: Array, at: Array) -> Array:
    """Linear interpolation of positions ``(n, 3)`` sampled at ``t`` (n,) to times ``at`` (m,) -> (m, 3)."""
    return np.stack([np.interp(at, t, pos[:, k]) for k in range(3)], axis=-1)


def min_separation(times: Array, positions: Mapping[str, Array]) -> dict[str, Any] | None:
    """Minimum pairwise distance over a common time grid.

    ``times`` (m,), ``positions[id]`` (m, 3) on that grid. Returns ``{"value", "t",
    "pair"}`` (m, s, [id, id]) of the first closest moment, or None with fewer than two vehicles
    or no time; computed :data:`SEPARATION_CHUNK` pair distances at a time.
    """
    ids = sorted(positions)
    if len(ids) < 2 or len(times) == 0:
        return None
    p = np.stack([positions[i] for i in ids], axis=1)  # (m, n, 3)
    iu = np.triu_indices(len(ids), 1)
    step = max(1, SEPARATION_CHUNK // len(iu[0]))
    best, at, pair = np.inf, 0, 0
    for lo in range(0, len(times), step):
        q = p[lo:lo + step]
        diff = q[:, iu[0]] - q[:, iu[1]]
        dd = np.einsum("ijk,ijk->ij", diff, diff)  # (chunk, pairs) squared distances
        k = np.unravel_index(int(np.argmin(dd)), dd.shape)
        if dd[k] < best:
            best, at, pair = float(dd[k]), lo + int(k[0]), int(k[1])
    return {"value": float(np.sqrt(best)), "t": float(times[at]), "pair": [ids[iu[0][pair]], ids[iu[1][pair]]]}


def observed(t: Array, at: Array, gap: float = TRACK_GAP_S) -> NDArray[np.bool_]:
    """Which times ``at`` (m,) a track sampled at ``t`` (n,) observes: within ``[t[0], t[-1]]`` and not inside an
    interval between two samples longer than ``gap`` s and 4 median sample intervals."""
    if len(t) < 2:
        return np.zeros(len(at), bool)
    limit = max(gap, 4.0 * float(np.median(np.diff(t))))
    i = np.clip(np.searchsorted(t, at, side="right"), 1, len(t) - 1)
    return np.asarray((at >= t[0]) & (at <= t[-1]) & ((t[i] - t[i - 1]) <= limit))


def vehicle_figures(track: Track, plan: Trajectory, arrival_time: float, t_end: float,
                    until: float | None = None) -> dict[str, Any]:
    """Per-vehicle figures of a flight flown along ``plan`` (mission frame, mission clock).

    Over the mission ``[0, t_end]``, cut at ``until`` (the mission time of an abort: what the
    vehicle did after it is not the plan being flown): ``peak_tracking_error`` and
    ``rms_tracking_error`` (m, :func:`gcs_tau.flight.monitor.tracking_errors`, the measure the
    live monitor aborts on); ``position_error_at_arrival`` (m, distance to the goal at
    ``arrival_time``, from the telemetry interpolated there); ``arrival_time_error`` (s, positive
    = late): the flight's :func:`time_lag`, how late the vehicle flew its plan, so a vehicle that
    keeps its timing but flies 0.3 m beside its plan arrives on time, 0.3 m off (the position
    error); ``arrival_time`` is ``arrival_time + arrival_time_error``. The arrival figures are
    None when the telemetry does not reach ``arrival_time`` or the flight was cut before it.
    """
    goal = np.asarray(plan.goal, float)
    end = t_end if until is None else min(t_end, until)
    out: dict[str, Any] = {"samples": len(track.t), "peak_tracking_error": None, "rms_tracking_error": None,
                           "position_error_at_arrival": None, "arrival_time_error": None, "arrival_time": None}
    sel = (track.t >= 0.0) & (track.t <= end)
    if sel.any():
        err = tracking_errors(track.t[sel], track.pos[sel], plan)
        out["peak_tracking_error"] = float(err.max())
        out["rms_tracking_error"] = float(np.sqrt(np.mean(err**2)))
    arrived = until is None or until >= arrival_time
    if arrived and len(track.t) >= 2 and track.t[0] <= arrival_time <= track.t[-1]:
        p = interp_positions(track.t, track.pos, np.array([arrival_time]))[0]
        out["position_error_at_arrival"] = float(np.linalg.norm(p - goal))
        lag = time_lag(track, plan, arrival_time)
        if lag is not None:
            out["arrival_time_error"] = lag
            out["arrival_time"] = arrival_time + lag
    return out


def compute_summary(tracks: Mapping[str, Track], plans: Mapping[str, Trajectory], arrival_time: float, t_end: float, *,
                    grid_rate: float = 50.0, until: float | None = None) -> dict[str, Any]:
    """Per-vehicle figures (:func:`vehicle_figures` of ``tracks[id]`` against ``plans[id]``, cut
    at ``until``, the mission time of an abort), the arrival spread (s, max - min arrival time
    error) and the flown minimum separation over the part of the flight covered by every
    track, after an abort too (``{"value", "t", "pair"}``, from the tracks linearly
    interpolated on a ``grid_rate`` Hz common grid; not across a track's gap (:func:`observed`), the time left out
    as ``unobserved_s``)."""
    per = {v: vehicle_figures(tracks[v], plans[v], arrival_time, t_end, until) for v in sorted(tracks)}
    errs = [f["arrival_time_error"] for f in per.values() if f["arrival_time_error"] is not None]
    spread = float(max(errs) - min(errs)) if len(errs) == len(per) and errs else None
    sep = None
    usable = {v: tr for v, tr in tracks.items() if len(tr.t) >= 2}
    if len(usable) >= 2:
        lo = max(float(tr.t[0]) for tr in usable.values())
        hi = min(float(tr.t[-1]) for tr in usable.values())
        if hi > lo:
            grid = np.arange(lo, hi, 1.0 / grid_rate)
            seen = np.logical_and.reduce([observed(tr.t, grid) for tr in usable.values()])
            sep = min_separation(grid[seen], {v: interp_positions(tr.t, tr.pos, grid[seen]) for v, tr in usable.items()})
            if sep is not None:
                sep["unobserved_s"] = round(float((~seen).sum()) / grid_rate, 2)
    return {"vehicles": per, "arrival_spread": spread, "min_separation": sep}


# --------------------------------------------------------------------------- setpoint timing (pure)


def timing_stats(deadlines: Array, sent: Array, period: float) -> dict[str, float]:
    """Setpoint timing of one stream (all wall seconds in, milliseconds out).

    ``deadlines`` (n,) when each setpoint was due, ``sent`` (n,) when it was sent,
    ``period`` the nominal wall period. Jitter is ``|sent[i+1] - sent[i] - period|``
    over consecutive ticks only (a skipped tick is no jitter); lateness is ``sent - deadline``."""
    d = np.asarray(deadlines, float)
    s = np.asarray(sent, float)
    out: dict[str, float] = {"count": len(s)}
    if len(s) == 0:
        return out
    late = (s - d) * 1e3
    out.update(late_p50_ms=float(np.percentile(late, 50)), late_p99_ms=float(np.percentile(late, 99)), late_max_ms=float(late.max()))
    if len(s) >= 2:
        consecutive = np.isclose(np.diff(d), period, rtol=1e-6, atol=1e-9)
        jit = np.abs(np.diff(s) - period)[consecutive] * 1e3
        if jit.size:
            out.update(jitter_p50_ms=float(np.percentile(jit, 50)), jitter_p99_ms=float(np.percentile(jit, 99)), jitter_max_ms=float(jit.max()))
    return out


def longest_gap_ms(sent: Sequence[Array]) -> float | None:
    """The longest time (ms) between two setpoints sent one after the other on one stream (a
    stalled ground station); ``sent`` one ``(n,)`` array of send times (wall s) per stream.
    None without two setpoints on any stream."""
    gaps = [float(np.diff(s).max()) for s in sent if len(s) >= 2]
    return max(gaps) * 1e3 if gaps else None


def streams_timing(streams: Sequence[StreamTarget], period: float) -> dict[str, float]:
    """:func:`timing_stats` of several streams together (``period`` wall s), and their
    ``gap_max_ms`` (:func:`longest_gap_ms`)."""
    if not streams:
        return timing_stats(np.zeros(0), np.zeros(0), period)
    sent = [t.send_times() for t in streams]
    out = timing_stats(np.concatenate([t.deadlines() for t in streams]), np.concatenate(sent), period)
    gap = longest_gap_ms(sent)
    if gap is not None:
        out["gap_max_ms"] = gap
    return out


# --------------------------------------------------------------------------- summary.json


def vehicle_summary(v: PlannedVehicle, *, link: VehicleLink | None, autopilot: str | None, stream: StreamTarget | None,
                    period: float, flown: Mapping[str, Any], abort: AbortOutcome | None, signing: bool,
                    traffic: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """One vehicle's entry of ``summary.json``: connection, sysid, autopilot, home and EKF
    origin, the link's one-way latency (ms, TIMESYNC), setpoints sent and their timing (``period`` wall s), its :func:`vehicle_figures`
    (``flown``), its abort action, with ``signing`` the link's signing counts, and its ``traffic``
    (bytes, packets, mean and peak B/s both ways, :meth:`gcs_tau.flight.session.Session.traffic_figures`)."""
    st = link.state if link is not None else None
    return {
        "connection": v.entry.connect,
        "sysid": st.sysid if st else None,
        "autopilot": autopilot,
        "home": asdict(st.home) if st and st.home else None,
        "ekf_origin": asdict(st.origin) if st and st.origin else None,
        "link_latency_ms": link.latency * 1e3 if link is not None else None,
        "setpoints_sent": len(stream.sent) if stream is not None else 0,
        "setpoint_timing": streams_timing([stream] if stream is not None else [], period),
        **flown,
        "abort_action": abort.record() if abort is not None else None,
        "signing": link.signing_counts if (link is not None and signing) else None,
        "traffic": dict(traffic) if traffic is not None else None,
    }


def flight_summary(status: str, reason: str | None, *, mission: str | None, options: Mapping[str, Any] | None,
                   started_unix: float, running: bool = False, **fields: Any) -> dict[str, Any]:
    """``summary.json`` of a flight (layout: :mod:`gcs_tau.flight.log`), flown or refused before
    any vehicle was connected: the common head, then ``fields`` (the flown figures, vehicles,
    timing, the caller's extra keys); every figure not given is null (vehicles: none)."""
    return {
        "format": "gcs-tau-flight", "version": 1, "gcs_tau": __version__,
        "status": status, "reason": reason,
        "abort_reason": reason if status in ("aborted", "crashed") else None, "abort_mission_time": None,
        "mission": mission, "options": dict(options) if options is not None else None,
        "started_unix": started_unix, "ended_unix": None if running else time.time(),
        "failed_checks": [], "arrival_spread": None, "min_separation": None, "vehicles": {},
        **fields,
    }
