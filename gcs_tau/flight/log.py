"""The flight log folder: what happened in a flight, on disk, even when it aborts or crashes.

Layout of ``LOGDIR/``::

    summary.json          the flight summary (written atomically at start as "running",
                          rewritten at the end: completed / aborted / refused / crashed)
    events.jsonl          one JSON object per line: {"t": unix s, "mission_time": s|null,
                          "vehicle": id|null, "event": name, ...details}
    plan.json             the plan that was flown (gcs-tau plan file)
    <id>.tlog             standard MAVLink telemetry log per vehicle, both directions
                          (8-byte big-endian unix microseconds + raw packet; read by
                          MAVProxy, QGroundControl and ``mavlogdump.py``)
    setpoints/<id>.csv    every setpoint sent: tick, t (mission time it is for, s),
                          sent (mission time it was sent, s), late_ms (wall ms after its
                          deadline), x,y,z vx,vy,vz ax,ay,az (mission frame), yaw (rad),
                          n,e,d (the LOCAL_NED position sent, vehicle EKF frame)
    track/<id>.csv        telemetry from GLOBAL_POSITION_INT in the mission frame: t
                          (mission time, s; negative before the synchronised start), x,y,z,
                          vx,vy,vz, mode, armed

The files that grow during the flight are appended line by line and flushed about
once a second; ``summary.json`` and ``plan.json`` are replaced atomically.
:func:`compute_summary` is the one place the per-vehicle figures are computed, from
the tracks and the plan, so ``gcs-tau report`` and ``gcs-tau fly`` always agree.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.fileio import atomic_write_text

Array = NDArray[np.float64]

SUMMARY = "summary.json"
EVENTS = "events.jsonl"
PLAN = "plan.json"
SETPOINT_COLUMNS = ("tick", "t", "sent", "late_ms", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "n", "e", "d")
TRACK_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "mode", "armed")
ARRIVAL_RADIUS = 0.5
"""m: a vehicle has arrived when it is this close to its goal (see :func:`compute_summary`)."""
FLUSH_PERIOD = 1.0
"""s (wall) between flushes of the growing files."""


def default_log_dir(base: str | Path = "flights", name: str = "flight") -> Path:
    """``flights/<name>-YYYYmmdd-HHMMSS`` (UTC), made unique with a suffix when it exists."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    root = Path(base) / f"{name}-{stamp}"
    p, i = root, 1
    while p.exists():
        i += 1
        p = Path(f"{root}-{i}")
    return p


class _CsvStream:
    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh: TextIO | None = open(path, "w", encoding="utf-8", newline="")
        self.fh.write(",".join(columns) + "\n")
        self.rows = 0
        self._fmt: str | None = None
        self._n = 0

    def write(self, values: Sequence[Any]) -> None:
        if self.fh is None:
            return
        if self._fmt is None or len(values) != self._n:
            self._n = len(values)
            self._fmt = ",".join("%s" if isinstance(v, str) else "%d" if isinstance(v, (bool, int, np.integer)) else "%.6f" for v in values) + "\n"
        try:
            self.fh.write(self._fmt % tuple(values))
        except TypeError:  # a column changed type: rebuild the format
            self._fmt = None
            self.write(values)
            return
        self.rows += 1

    def flush(self) -> None:
        if self.fh is not None:
            self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.flush()
            self.fh.close()
            self.fh = None


class FlightLog:
    """Writer of one flight's log folder (see the module docstring for the layout).

    Use as a context manager, or call :meth:`close` in a ``finally``: it flushes every
    stream and closes the files; ``summary.json`` is written by :meth:`write_summary`.
    """

    def __init__(self, root: str | Path, vehicle_ids: Sequence[str]) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.vehicle_ids = list(vehicle_ids)
        self._events: TextIO | None = open(self.root / EVENTS, "a", encoding="utf-8")
        self._setpoints = {v: _CsvStream(self.root / "setpoints" / f"{v}.csv", SETPOINT_COLUMNS) for v in self.vehicle_ids}
        self._tracks = {v: _CsvStream(self.root / "track" / f"{v}.csv", TRACK_COLUMNS) for v in self.vehicle_ids}
        self._last_flush = time.monotonic()
        self.mission_time: float | None = None
        """Set by the flight so that events carry the mission time."""
        self.event_count = 0

    def tlog_path(self, vehicle: str) -> Path:
        """Where the ``.tlog`` of ``vehicle`` goes."""
        return self.root / f"{vehicle}.tlog"

    def event(self, event: str, vehicle: str | None = None, **detail: Any) -> None:
        """Append one event line (flushed at once: events are rare and matter most)."""
        if self._events is None:
            return
        rec = {"t": round(time.time(), 6), "mission_time": None if self.mission_time is None else round(self.mission_time, 4),
               "vehicle": vehicle, "event": event}
        rec.update(detail)
        self._events.write(json.dumps(rec, default=_json_default) + "\n")
        self._events.flush()
        self.event_count += 1

    def setpoint(self, vehicle: str, row: Sequence[Any]) -> None:
        """One sent setpoint, columns :data:`SETPOINT_COLUMNS`."""
        self._setpoints[vehicle].write(row)

    def track(self, vehicle: str, row: Sequence[Any]) -> None:
        """One telemetry sample, columns :data:`TRACK_COLUMNS`."""
        self._tracks[vehicle].write(row)

    def maybe_flush(self, now: float | None = None) -> None:
        """Flush the growing files if the last flush is older than :data:`FLUSH_PERIOD`."""
        now = time.monotonic() if now is None else now
        if now - self._last_flush >= FLUSH_PERIOD:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        for s in (*self._setpoints.values(), *self._tracks.values()):
            s.flush()
        if self._events is not None:
            self._events.flush()

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        """Replace ``summary.json`` atomically."""
        atomic_write_text(self.root / SUMMARY, json.dumps(summary, indent=2, default=_json_default) + "\n")

    def write_plan_text(self, text: str) -> None:
        """Store the flown plan file's text as ``plan.json`` (atomically)."""
        atomic_write_text(self.root / PLAN, text)

    def close(self) -> None:
        for s in (*self._setpoints.values(), *self._tracks.values()):
            s.close()
        if self._events is not None:
            self._events.flush()
            self._events.close()
            self._events = None

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Track:
    """One vehicle's flown track: ``t`` (n,) mission time s, ``pos`` (n, 3) mission frame m,
    ``vel`` (n, 3) m/s, ``mode`` (n,) mode names, ``armed`` (n,) bool."""

    t: Array
    pos: Array
    vel: Array
    mode: tuple[str, ...] = ()
    armed: NDArray[np.bool_] | None = None


def read_csv_columns(path: str | Path) -> dict[str, list[str]]:
    """Columns of a CSV file by header name (empty lists when the file has only a header)."""
    with open(path, encoding="utf-8", newline="") as fh:
        text = fh.read()
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]  # drop a torn last line
    return {h: [r[i] for r in body] for i, h in enumerate(header)}


def read_track(path: str | Path) -> Track:
    """Read ``track/<id>.csv`` into a :class:`Track`."""
    c = read_csv_columns(path)
    f = lambda k: np.asarray([float(x) for x in c.get(k, [])], dtype=float)  # noqa: E731
    n = len(c.get("t", []))
    pos = np.stack([f("x"), f("y"), f("z")], axis=-1) if n else np.zeros((0, 3))
    vel = np.stack([f("vx"), f("vy"), f("vz")], axis=-1) if n else np.zeros((0, 3))
    armed = np.asarray([x == "1" for x in c.get("armed", [])], dtype=bool)
    return Track(f("t") if n else np.zeros(0), pos, vel, tuple(c.get("mode", [])), armed)


def read_events(logdir: str | Path) -> list[dict[str, Any]]:
    """Every event of ``events.jsonl`` (a torn last line is skipped)."""
    out = []
    p = Path(logdir) / EVENTS
    if not p.exists():
        return out
    for line in p.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def read_summary(logdir: str | Path) -> dict[str, Any]:
    """``summary.json`` of a log folder."""
    return json.loads((Path(logdir) / SUMMARY).read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- summary (pure)


def first_crossing(t: Array, dist: Array, radius: float) -> float | None:
    """First time (linear interpolation between samples) at which ``dist`` falls to ``radius``.

    ``t`` (n,) increasing, ``dist`` (n,). None if it never does. If already inside at
    the first sample, that sample's time.
    """
    inside = dist <= radius
    if not inside.any():
        return None
    i = int(np.argmax(inside))
    if i == 0:
        return float(t[0])
    d0, d1 = dist[i - 1], dist[i]
    w = (d0 - radius) / (d0 - d1) if d0 != d1 else 1.0
    return float(t[i - 1] + w * (t[i] - t[i - 1]))


def interp_positions(t: Array, pos: Array, at: Array) -> Array:
    """Linear interpolation of positions ``(n, 3)`` sampled at ``t`` (n,) to times ``at`` (m,) -> (m, 3)."""
    return np.stack([np.interp(at, t, pos[:, k]) for k in range(3)], axis=-1)


def min_separation(times: Array, positions: Mapping[str, Array]) -> dict[str, Any] | None:
    """Minimum pairwise distance over a common time grid.

    ``times`` (m,), ``positions[id]`` (m, 3) on that grid. Returns ``{"value", "t",
    "pair"}`` (m, s, [id, id]) or None with fewer than two vehicles.
    """
    ids = sorted(positions)
    if len(ids) < 2 or len(times) == 0:
        return None
    p = np.stack([positions[i] for i in ids], axis=1)  # (m, n, 3)
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)  # (m, n, n)
    iu = np.triu_indices(len(ids), 1)
    dd = d[:, iu[0], iu[1]]  # (m, pairs)
    k = np.unravel_index(int(np.argmin(dd)), dd.shape)
    return {"value": float(dd[k]), "t": float(times[k[0]]), "pair": [ids[iu[0][k[1]]], ids[iu[1][k[1]]]]}


def vehicle_figures(track: Track, plan_state: Any, goal: Array, arrival_time: float,
                    t_end: float, radius: float = ARRIVAL_RADIUS) -> dict[str, Any]:
    """Per-vehicle figures of a flight.

    ``plan_state(t)`` gives the plan positions ``(m, 3)`` at mission times ``t`` (m,).
    Over the mission ``[0, t_end]``: ``max_tracking_error`` and ``rms_tracking_error``
    (m, distance between telemetry and plan at the same mission time);
    ``position_error_at_arrival`` (m, distance to the goal at ``arrival_time``, from the
    telemetry interpolated there); ``arrival_time_error`` (s): the time the vehicle came
    within ``radius`` of its goal minus the time the plan does so (positive = late), so
    that vehicles arriving together have equal errors; ``arrival_time`` is
    ``arrival_time + arrival_time_error``. Values are None when the telemetry does not
    cover the moment in question (e.g. an aborted flight).
    """
    out: dict[str, Any] = {"samples": int(len(track.t)), "max_tracking_error": None, "rms_tracking_error": None,
                           "position_error_at_arrival": None, "arrival_time_error": None, "arrival_time": None}
    sel = (track.t >= 0.0) & (track.t <= t_end)
    if sel.any():
        t = track.t[sel]
        err = np.linalg.norm(track.pos[sel] - plan_state(t), axis=-1)
        out["max_tracking_error"] = float(err.max())
        out["rms_tracking_error"] = float(np.sqrt(np.mean(err**2)))
    if len(track.t) >= 2 and track.t[0] <= arrival_time <= track.t[-1]:
        p = interp_positions(track.t, track.pos, np.array([arrival_time]))[0]
        out["position_error_at_arrival"] = float(np.linalg.norm(p - goal))
    grid = np.linspace(0.0, arrival_time, max(2, int(arrival_time * 1000) + 1))
    t_plan = first_crossing(grid, np.linalg.norm(plan_state(grid) - goal, axis=-1), radius)
    after = track.t >= 0.0
    if after.sum() >= 1 and t_plan is not None:
        t_flown = first_crossing(track.t[after], np.linalg.norm(track.pos[after] - goal, axis=-1), radius)
        if t_flown is not None:
            out["arrival_time_error"] = t_flown - t_plan
            out["arrival_time"] = arrival_time + out["arrival_time_error"]
    return out


def compute_summary(tracks: Mapping[str, Track], plan_states: Mapping[str, Any], goals: Mapping[str, Array],
                    arrival_time: float, t_end: float, *, grid_rate: float = 50.0,
                    radius: float = ARRIVAL_RADIUS) -> dict[str, Any]:
    """Per-vehicle figures (:func:`vehicle_figures`), the arrival spread (s, max - min
    arrival time error) and the flown minimum separation over the part of the flight covered
    by every track (``{"value", "t", "pair"}``, from the tracks linearly
    interpolated on a ``grid_rate`` Hz common grid)."""
    per = {v: vehicle_figures(tracks[v], plan_states[v], goals[v], arrival_time, t_end, radius) for v in sorted(tracks)}
    errs = [f["arrival_time_error"] for f in per.values() if f["arrival_time_error"] is not None]
    spread = float(max(errs) - min(errs)) if len(errs) == len(per) and errs else None
    sep = None
    usable = {v: tr for v, tr in tracks.items() if len(tr.t) >= 2}
    if len(usable) >= 2:
        lo = max(float(tr.t[0]) for tr in usable.values())
        hi = min(float(tr.t[-1]) for tr in usable.values())
        if hi > lo:
            grid = np.arange(lo, hi, 1.0 / grid_rate)
            sep = min_separation(grid, {v: interp_positions(tr.t, tr.pos, grid) for v, tr in usable.items()})
    return {"vehicles": per, "arrival_spread": spread, "min_separation": sep}


# --------------------------------------------------------------------------- reading a whole folder (plan, tracks, tlogs)

from typing import TYPE_CHECKING  # noqa: E402 - appended in the restructure; belongs in the import block above

if TYPE_CHECKING:
    from gcs_tau.planning.planfile import Plan


@dataclass(frozen=True)
class Telemetry:
    """Attitude and thrust of one vehicle from its ``.tlog``, on the mission clock.

    ``t_att`` (n,) s, ``roll``/``pitch`` (n,) rad (ATTITUDE); ``t_thr`` (m,) s, ``thrust``
    (m,) percent (VFR_HUD.throttle, as ArduPilot and PX4 report it; ATTITUDE_TARGET.thrust
    x 100 when no VFR_HUD is logged); ``thrust_source`` names the message used ("" if none).
    """

    t_att: Array
    roll: Array
    pitch: Array
    t_thr: Array
    thrust: Array
    thrust_source: str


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
    speedup = float((summary.get("options") or {}).get("speedup") or 1.0)
    for ev in events:
        if ev.get("event") == "start" and isinstance(ev.get("options"), dict):
            speedup = float(ev["options"].get("speedup") or speedup)
    for ev in events:
        if ev.get("event") == "epoch" and ev.get("epoch_unix") is not None:
            return float(ev["epoch_unix"]), speedup
    return None


def read_tlog(path: str | Path, clock: tuple[float, float] | None) -> Telemetry:
    """Roll, pitch (ATTITUDE) and thrust (VFR_HUD, else ATTITUDE_TARGET) from a ``.tlog``.

    Times: mission clock when ``clock`` is given, else seconds since the first record.
    """
    from gcs_tau.mavlink.dialect import mavutil

    att_t, roll, pitch, thr_t, thr, tgt_t, tgt = [], [], [], [], [], [], []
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
            elif kind == "VFR_HUD":
                thr_t.append(ts)
                thr.append(float(msg.throttle))
            else:
                tgt_t.append(ts)
                tgt.append(100.0 * float(msg.thrust))
    finally:
        conn.close()
    source = "VFR_HUD.throttle" if thr else ("ATTITUDE_TARGET.thrust" if tgt else "")
    if not thr:
        thr_t, thr = tgt_t, tgt
    t0 = min([x[0] for x in (att_t, thr_t) if x] or [0.0])

    def clocked(ts: list[float]) -> Array:
        a = np.asarray(ts, dtype=float)
        return (a - clock[0]) * clock[1] if clock else a - t0

    return Telemetry(clocked(att_t), np.asarray(roll, float), np.asarray(pitch, float), clocked(thr_t),
                     np.asarray(thr, float), source)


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
