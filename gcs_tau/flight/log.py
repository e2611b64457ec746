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

The files that grow during the flight are appended line by line and flushed several
times a second; ``summary.json`` and ``plan.json`` are replaced atomically. The figures
of ``summary.json`` are computed in :mod:`gcs_tau.flight.summary`. Reading back:
:func:`read_track`, :func:`read_events`, :func:`read_summary`; a whole folder:
:func:`gcs_tau.flight.logfolder.load_flight`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.fileio import atomic_write_text, check_name, read_text_file, safe_file_name
from gcs_tau.core.jsonfile import parse_json, read_json_file
from gcs_tau.core.limits import MAX_LOG_CSV_BYTES, MAX_SUMMARY_BYTES

Array = NDArray[np.float64]

SUMMARY = "summary.json"
EVENTS = "events.jsonl"
PLAN = "plan.json"
SETPOINT_COLUMNS = ("tick", "t", "sent", "late_ms", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "n", "e", "d")
TRACK_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "mode", "armed")


def default_log_dir(base: str | Path = "flights", name: str = "flight") -> Path:
    """``flights/<name>-YYYYmmdd-HHMMSS`` (UTC), made unique with a suffix when it exists.

    ``name`` (a mission name, which may hold any text) becomes one harmless path component
    (:func:`gcs_tau.core.fileio.safe_file_name`): a log folder never lands outside ``base``."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    root = Path(base) / f"{safe_file_name(name)}-{stamp}"
    p, i = root, 1
    while p.exists():
        i += 1
        p = Path(f"{root}-{i}")
    return p


def refuse_existing_log(root: str | Path) -> Path:
    """``root`` as a path, or ``InputError`` when it holds a flight log already (a log is never overwritten)."""
    from gcs_tau.core.errors import InputError

    path = Path(root)
    if (path / SUMMARY).exists():
        raise InputError(f"--log {path}: the folder already holds a flight log; choose a new folder")
    return path


class _CsvStream:
    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh: TextIO | None = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115 (closed by close())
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
        self.root = refuse_existing_log(root)
        self.vehicle_ids = [check_name(v, "vehicle id") for v in vehicle_ids]
        self.root.mkdir(parents=True, exist_ok=True)
        self._events: TextIO | None = open(self.root / EVENTS, "a", encoding="utf-8")  # noqa: SIM115 (closed by close())
        self._setpoints = {v: _CsvStream(self.root / "setpoints" / f"{v}.csv", SETPOINT_COLUMNS) for v in self.vehicle_ids}
        self._tracks = {v: _CsvStream(self.root / "track" / f"{v}.csv", TRACK_COLUMNS) for v in self.vehicle_ids}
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
        self._events.write(json.dumps(plain_json(rec), allow_nan=False) + "\n")
        self._events.flush()
        self.event_count += 1

    def setpoint(self, vehicle: str, row: Sequence[Any]) -> None:
        """One sent setpoint, columns :data:`SETPOINT_COLUMNS`."""
        self._setpoints[vehicle].write(row)

    def track(self, vehicle: str, row: Sequence[Any]) -> None:
        """One telemetry sample, columns :data:`TRACK_COLUMNS`."""
        self._tracks[vehicle].write(row)

    def flush(self) -> None:
        for s in (*self._setpoints.values(), *self._tracks.values()):
            s.flush()
        if self._events is not None:
            self._events.flush()

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        """Replace ``summary.json`` atomically."""
        write_summary(self.root, summary)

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


def write_summary(root: Path, summary: Mapping[str, Any]) -> None:
    """Replace ``root/summary.json`` atomically (also once the flight's log is closed: figures added after it)."""
    atomic_write_text(root / SUMMARY, json.dumps(plain_json(summary), indent=2, allow_nan=False) + "\n")


def plain_json(o: Any) -> Any:
    """``o`` as plain JSON data: numpy values and paths converted, and a non-finite number
    (an infinite separation with one vehicle, a NaN parameter) written as null, so that the
    log stays JSON that any reader, and gcs-tau's own strict one, accepts."""
    if isinstance(o, Mapping):
        return {str(k): plain_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple, np.ndarray)):
        return [plain_json(v) for v in o]
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, Path):
        return str(o)
    if o is None or isinstance(o, (str, int, float, bool)):
        return o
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
    """Columns of a CSV file by header name (empty lists when the file has only a header);
    ``InputError`` when it cannot be read or is not UTF-8 text."""
    from gcs_tau.core.errors import InputError

    text = read_text_file(path, "CSV", MAX_LOG_CSV_BYTES)
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as err:
        raise InputError(f"{path}: not a CSV file: {err}") from None
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]  # drop a torn last line
    return {h: [r[i] for r in body] for i, h in enumerate(header)}


def read_track(path: str | Path) -> Track:
    """Read ``track/<id>.csv`` into a :class:`Track`."""
    from gcs_tau.core.errors import InputError, quoted

    c = read_csv_columns(path)

    def f(k: str) -> Array:
        try:
            return np.asarray([float(x) for x in c.get(k, [])], dtype=float)
        except ValueError:
            bad = next(i for i, x in enumerate(c[k]) if not _is_float(x))
            raise InputError(f"{path}: line {bad + 2}: column {k}: expected a number, got {quoted(c[k][bad])}") from None

    n = len(c.get("t", []))
    pos = np.stack([f("x"), f("y"), f("z")], axis=-1) if n else np.zeros((0, 3))
    vel = np.stack([f("vx"), f("vy"), f("vz")], axis=-1) if n else np.zeros((0, 3))
    armed = np.asarray([x == "1" for x in c.get("armed", [])], dtype=bool)
    return Track(f("t") if n else np.zeros(0), pos, vel, tuple(c.get("mode", [])), armed)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_events(logdir: str | Path) -> list[dict[str, Any]]:
    """Every event of ``events.jsonl`` (a torn last line is skipped)."""
    out: list[dict[str, Any]] = []
    p = Path(logdir) / EVENTS
    if not p.exists():
        return out
    from gcs_tau.core.errors import InputError

    for line in read_text_file(p, "events", MAX_SUMMARY_BYTES).splitlines():
        try:
            rec = parse_json(line, str(p))
        except InputError:
            continue
        if isinstance(rec, dict):
            out.append(rec)
    return out


def read_summary(logdir: str | Path) -> dict[str, Any]:
    """``summary.json`` of a log folder, read within the input limits (``InputError`` if it is
    unreadable or not a JSON object; its fields are checked by whoever reads them)."""
    from gcs_tau.core.errors import InputError

    path = Path(logdir) / SUMMARY
    _, data = read_json_file(path, "flight summary", MAX_SUMMARY_BYTES)
    if not isinstance(data, dict):
        raise InputError(f"{path}: a flight summary is a JSON object, got {type(data).__name__}")
    return upgrade_summary(data)


def upgrade_summary(data: dict[str, Any]) -> dict[str, Any]:
    """A summary written by an older gcs-tau in today's names: a vehicle's measured
    ``max_tracking_error`` is ``peak_tracking_error`` (the limit is ``tracking_limit``)."""
    vehicles = data.get("vehicles")
    if isinstance(vehicles, dict):
        for v in vehicles.values():
            if isinstance(v, dict) and "max_tracking_error" in v and "peak_tracking_error" not in v:
                v["peak_tracking_error"] = v.pop("max_tracking_error")
    return data
