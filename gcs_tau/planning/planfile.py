"""The plan file: JSON holding the validated mission and every trajectory, exactly.

Layout (``docs/plan-format.md``)::

    {"format": "gcs-tau-plan", "version": 1 | 2,
     "mission": {...}, "mission_sha256": "...",
     "strategy": "tau-h", "seed": 1, "solved": true, "stage": "global|cr-dst|cr-iiw",
     "vehicles": [{"id": "uav1", ["via_mode": "stop|pass",]
                   "segments": [{"law", "t0", "duration", "start", "goal", "k"}]}],
     "metrics": {...},
     "plan_sha256": "..."}

Version 2 adds each vehicle's ``via_mode``: how its segments combine (``stop``: a
contiguous chain, at rest at every joint; ``pass``: overlapping legs summed,
:class:`~gcs_tau.core.trajectory.Trajectory`). A plan whose vehicles all stop is written as
version 1, byte for byte as before version 2 existed; both versions are read.

Floats are written with Python's shortest round-trip repr, so a loaded plan rebuilds
bit-identical trajectories. Integrity: ``mission_sha256`` is the SHA-256 of the
canonical JSON (sorted keys, no spaces) of ``mission``; ``plan_sha256`` the SHA-256 of
the canonical JSON of the whole document without the ``plan_sha256`` key. They detect
a file edited after planning (not a signature: whoever edits can recompute them).

Wall-clock times are not written unless asked (``include_timings``): the same mission
and seed then give the same file byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

from gcs_tau.core import tau
from gcs_tau.core.errors import InputError, quoted
from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.core.jsonfile import read_json_file
from gcs_tau.core.limits import MAX_MAGNITUDE, MAX_PLAN_BYTES, MAX_SEED
from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_from_dict, mission_to_dict
from gcs_tau.core.trajectory import VIA_MODES, Segment, Trajectory

FORMAT = "gcs-tau-plan"
VERSION = 2
"""The newest plan version (written when some vehicle passes through its via points)."""
VERSIONS: tuple[int, ...] = (1, 2)
"""The plan versions this gcs-tau reads."""
STAGES: tuple[str, ...] = ("global", "cr-dst", "cr-iiw")
"""The planner's stages, in order; a plan's ``stage`` is one of them."""
TIMING_KEYS = ("wall_time_s",)
"""Metrics keys that hold wall-clock figures (left out of the file by default)."""


@dataclass(frozen=True)
class Plan:
    """A planned mission: the trajectories (mission frame, mission clock) and their metrics.

    ``trajectories`` maps vehicle id -> :class:`Trajectory` in the mission's vehicle
    order; ``stage`` is the stage that solved the plan (or the last one tried);
    ``solved`` the verifier's verdict at planning time.
    """

    mission: Mission
    strategy: str
    seed: int
    solved: bool
    stage: str
    trajectories: dict[str, Trajectory]
    metrics: dict[str, Any] = field(default_factory=dict)


def canonical_json(data: Any) -> str:
    """Canonical JSON: sorted keys, no whitespace, ASCII, no NaN/inf."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def sha256_of(data: Any) -> str:
    """Hex SHA-256 of :func:`canonical_json` of ``data``."""
    return hashlib.sha256(canonical_json(data).encode("ascii")).hexdigest()


def _plain(x: Any) -> Any:
    """numpy scalars/arrays and tuples -> JSON-ready Python values (recursively)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "tolist"):
        return _plain(x.tolist())
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    raise TypeError(f"cannot store {type(x).__name__} in a plan file")


def segment_to_dict(s: Segment) -> dict[str, Any]:
    """One segment as stored in the plan file."""
    return {"law": s.law, "t0": s.t0, "duration": s.duration, "start": list(s.start), "goal": list(s.goal), "k": list(s.k)}


def plan_version(plan: Plan) -> int:
    """The version a plan is written as: 2 when some trajectory is ``pass``, else 1."""
    return VERSION if any(tr.via_mode != "stop" for tr in plan.trajectories.values()) else 1


def _vehicle_entry(vid: str, traj: Trajectory, version: int) -> dict[str, Any]:
    entry: dict[str, Any] = {"id": vid}
    if version >= 2:
        entry["via_mode"] = traj.via_mode
    entry["segments"] = [segment_to_dict(s) for s in traj.segments]
    return entry


def plan_to_dict(plan: Plan, *, include_timings: bool = False) -> dict[str, Any]:
    """The plan file document (with both hashes), version :func:`plan_version`."""
    mission = mission_to_dict(plan.mission)
    metrics = {k: v for k, v in plan.metrics.items() if include_timings or k not in TIMING_KEYS}
    version = plan_version(plan)
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": version,
        "mission": mission,
        "mission_sha256": sha256_of(mission),
        "strategy": plan.strategy,
        "seed": int(plan.seed),
        "solved": bool(plan.solved),
        "stage": plan.stage,
        "vehicles": [_vehicle_entry(vid, traj, version) for vid, traj in plan.trajectories.items()],
        "metrics": _plain(metrics),
    }
    doc["plan_sha256"] = sha256_of(doc)
    return doc


def plan_text(plan: Plan, *, include_timings: bool = False) -> str:
    """The plan file's exact text (JSON, 1 space indent per level, trailing newline)."""
    return json.dumps(plan_to_dict(plan, include_timings=include_timings), indent=1, allow_nan=False) + "\n"


def save_plan(plan: Plan, path: str | os.PathLike[str], *, include_timings: bool = False) -> None:
    """Write the plan file atomically (:func:`plan_text`)."""
    atomic_write_text(path, plan_text(plan, include_timings=include_timings))


def read_plan_file(path: str | os.PathLike[str]) -> tuple[str, dict[str, Any]]:
    """The text of the plan file at ``path`` and its JSON document, unchecked.

    ``InputError`` (naming the file, and the line for bad JSON) if the file cannot be read,
    is not JSON within the input limits (:func:`gcs_tau.core.jsonfile.read_json_file`) or not
    a JSON object. Check the document with :func:`integrity_problems` and
    :func:`plan_from_dict`.
    """
    text, data = read_json_file(path, "plan", MAX_PLAN_BYTES)
    if not isinstance(data, dict):
        raise InputError(f"{path}: a plan file is a JSON object, got {type(data).__name__}")
    return text, data


def integrity_problems(data: dict[str, Any], source: str = "<plan>") -> list[str]:
    """What shows the plan document ``data`` (read from ``source``) was edited after planning:
    [] when both hashes match."""
    problems = []
    if "mission" in data and data.get("mission_sha256") != sha256_of(data["mission"]):
        problems.append(f"{source}: mission_sha256 does not match the mission: the mission was edited after planning")
    body = {k: v for k, v in data.items() if k != "plan_sha256"}
    if data.get("plan_sha256") != sha256_of(body):
        problems.append(f"{source}: plan_sha256 does not match the file: the plan was edited after planning")
    return problems


def mission_problems(plan: Plan, mission: Mission) -> list[str]:
    """Differences between a plan's embedded mission and ``mission`` (e.g. a YAML file): [] if equal.

    The ``planner`` block is not compared: it says how the plan was searched (the plan
    records the strategy and seed actually used, command-line overrides included), not
    what the fleet must do. Nor, when ``mission`` says ``arrival_time: auto``, are the
    arrival time and slack: the plan holds the time the planner chose.
    """
    a, b = mission_to_dict(plan.mission), mission_to_dict(mission)
    skip = {"planner"} | ({"arrival_time", "arrival_slack"} if mission.auto_arrival else set())
    fields = [k for k in dict.fromkeys([*a, *b]) if k not in skip and a.get(k) != b.get(k)]
    if not fields:
        return []
    return [f"the mission differs from the one the plan was made for (fields: {', '.join(fields)})"]


def _need(obj: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str, source: str,
          magnitude: float = MAX_MAGNITUDE) -> Any:
    """``obj[key]``, of ``kind`` and at most ``magnitude`` in magnitude when a number, or ``InputError`` naming it."""
    if key not in obj:
        raise InputError(f"{source}: {where}{'.' if where else ''}{key}: required field is missing")
    value = obj[key]
    ok = isinstance(value, kind) and not (isinstance(value, bool) and kind in (int, float, (int, float)))
    if ok and isinstance(value, (int, float)) and not isinstance(value, bool) and not abs(value) <= magnitude:
        raise InputError(f"{source}: {where}{'.' if where else ''}{key}: {quoted(value)} is beyond {magnitude:g} in magnitude")
    if not ok:
        raise InputError(f"{source}: {where}{'.' if where else ''}{key}: expected {_kind(kind)}, got {quoted(value)}")
    return value


def _kind(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", int: "an integer", float: "a number", bool: "true or false", list: "a list", dict: "an object"}
    if isinstance(kind, tuple):
        return "a number" if set(kind) == {int, float} else " or ".join(names.get(k, k.__name__) for k in kind)
    return names.get(kind, kind.__name__)


def _vec(value: Any, where: str, source: str) -> tuple[float, float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) <= MAX_MAGNITUDE for x in value)
    ):
        raise InputError(f"{source}: {where}: expected 3 finite numbers within {MAX_MAGNITUDE:g}, got {quoted(value)}")
    return (float(value[0]), float(value[1]), float(value[2]))


def plan_from_dict(data: dict[str, Any], source: str = "<plan>") -> Plan:
    """Rebuild a :class:`Plan` from the file document; ``InputError`` names the bad field."""
    fmt = _need(data, "format", str, "", source)
    if fmt != FORMAT:
        raise InputError(f"{source}: format: expected {FORMAT!r}, got {quoted(fmt)} (not a gcs-tau plan file)")
    version = _need(data, "version", int, "", source)
    if version not in VERSIONS:
        raise InputError(
            f"{source}: version: this gcs-tau reads plan versions {', '.join(map(str, VERSIONS))}, the file has {version}"
        )
    mission = mission_from_dict(_need(data, "mission", dict, "", source), f"{source}: mission")
    if mission.auto_arrival:
        raise InputError(f"{source}: mission.arrival_time: a plan's mission holds the arrival time chosen, not 'auto'")
    strategy = _need(data, "strategy", str, "", source)
    seed = _need(data, "seed", int, "", source, magnitude=float("inf"))
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"{source}: seed: expected an integer 0 to {MAX_SEED}, got {seed}")
    solved = _need(data, "solved", bool, "", source)
    stage = _need(data, "stage", str, "", source)
    if stage not in STAGES:
        raise InputError(f"{source}: stage: expected {', '.join(STAGES[:-1])} or {STAGES[-1]}, got {quoted(stage)}")
    vehicles = _need(data, "vehicles", list, "", source)
    if not vehicles:
        raise InputError(f"{source}: vehicles: a plan needs at least one vehicle")
    metrics = data.get("metrics", {})
    if not isinstance(metrics, dict):
        raise InputError(f"{source}: metrics: expected an object, got {quoted(metrics)}")
    trajectories: dict[str, Trajectory] = {}
    for i, v in enumerate(vehicles):
        where = f"vehicles[{i}]"
        if not isinstance(v, dict):
            raise InputError(f"{source}: {where}: expected an object, got {quoted(v)}")
        unknown = sorted(set(v) - ({"id", "segments"} | ({"via_mode"} if version >= 2 else set())))
        if unknown:
            raise InputError(f"{source}: {where}: unknown key(s) {', '.join(k[:40] for k in unknown[:10])} (plan version {version})")
        vid = _need(v, "id", str, where, source)
        if vid in trajectories:
            raise InputError(f"{source}: {where}.id: duplicate vehicle id {quoted(vid)}")
        via_mode = _need(v, "via_mode", str, where, source) if version >= 2 else "stop"
        if via_mode not in VIA_MODES:
            raise InputError(f"{source}: {where}.via_mode: expected one of {', '.join(VIA_MODES)}, got {quoted(via_mode)}")
        segs_data = _need(v, "segments", list, where, source)
        if not segs_data:
            raise InputError(f"{source}: {where}.segments: a trajectory needs at least one segment")
        segs = []
        for j, s in enumerate(segs_data):
            sw = f"{where}.segments[{j}]"
            if not isinstance(s, dict):
                raise InputError(f"{source}: {sw}: expected an object, got {quoted(s)}")
            unknown = sorted(set(s) - {"law", "t0", "duration", "start", "goal", "k"})
            if unknown:
                raise InputError(f"{source}: {sw}: unknown key(s) {', '.join(k[:40] for k in unknown[:10])}")
            law = _need(s, "law", str, sw, source)
            if law not in tau.LAWS:
                raise InputError(f"{source}: {sw}.law: expected one of {', '.join(tau.LAWS)}, got {quoted(law)}")
            t0 = float(_need(s, "t0", (int, float), sw, source))
            duration = float(_need(s, "duration", (int, float), sw, source))
            try:
                segs.append(
                    Segment(
                        law,
                        t0,
                        duration,
                        _vec(s.get("start"), f"{sw}.start", source),
                        _vec(s.get("goal"), f"{sw}.goal", source),
                        _vec(s.get("k"), f"{sw}.k", source),
                    )
                )
            except ValueError as err:
                raise InputError(f"{source}: {sw}: {err}") from None
        try:
            trajectories[vid] = Trajectory(tuple(segs), via_mode)
        except ValueError as err:
            raise InputError(f"{source}: {where}.segments: {err}") from None
    return Plan(mission, strategy, int(seed), bool(solved), stage, trajectories, dict(metrics))


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read a plan file; ``InputError`` (file, line or field, what was expected) if malformed.

    Integrity (edited files) is not judged here: see :func:`integrity_problems`.
    """
    _, data = read_plan_file(path)
    return plan_from_dict(data, str(path))
