"""The mission file (``docs/mission-format.md``): YAML validated into a :class:`~gcs_tau.core.mission.Mission`.

:func:`load_mission` reads a YAML file (:func:`gcs_tau.core.yamlfile.parse_yaml`:
``safe_load`` with duplicate keys rejected); :func:`mission_from_dict` validates plain data
(YAML, or the mission embedded in a plan file) with pydantic v2 models that forbid unknown
keys, then runs the geometric pre-checks (:func:`gcs_tau.core.mission.geometry_problems`).
Every error names the field path (``vehicles[2].goal``), the YAML line when known, and what
was expected; errors raise :class:`gcs_tau.core.errors.InputError`.
:func:`mission_to_dict` is the inverse: every field explicit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PlainValidator, ValidationError, model_validator
from pydantic_core import ErrorDetails

from gcs_tau.core.errors import InputError, listed, quoted
from gcs_tau.core.limits import MAX_MAGNITUDE, MAX_MISSION_BYTES, MAX_SEED, MAX_VEHICLES, MAX_VIA_POINTS
from gcs_tau.core.mission import (
    DEFAULT_ARRIVAL_SLACK,
    DEFAULT_ITERATIONS,
    DEFAULT_PARTICLES,
    DEFAULT_VIA_TOLERANCE,
    Geofence,
    Limits,
    Mission,
    Origin,
    Paz,
    PlannerSettings,
    Vec3,
    VehicleSpec,
    default_tracking_tolerance,
    geometry_problems,
)
from gcs_tau.core.yamlfile import field_path, node_line, read_yaml_file

# --------------------------------------------------------------------------- pydantic models

Finite = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Point = Annotated[list[Finite], Field(min_length=3, max_length=3)]
ViaMode = Literal["stop", "pass"]


def _arrival_time(value: Any) -> float | str:
    """``auto``, or a time as :data:`Positive` (> 0, at most :data:`MAX_MAGNITUDE`)."""
    if isinstance(value, str) and value == "auto":
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0:
        if value > MAX_MAGNITUDE:
            raise ValueError(f"Input should be less than or equal to {MAX_MAGNITUDE:.0f}")
        return float(value)
    raise ValueError("expected a time in s > 0, or auto (the planner chooses the shortest verified time)")


ArrivalTime = Annotated[float | str, PlainValidator(_arrival_time)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Origin(_Model):
    lat: Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]
    lon: Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
    alt: Finite


class _Limits(_Model):
    vmax: Positive
    amax: Positive


class _Paz(_Model):
    diameter: Positive
    height: Positive


class _Geofence(_Model):
    min: Point
    max: Point

    @model_validator(mode="after")
    def _ordered(self) -> _Geofence:
        for axis, lo, hi in zip("xyz", self.min, self.max, strict=True):
            if not lo < hi:
                raise ValueError(f"geofence min must be below max on every axis; on {axis}: min {lo:g} >= max {hi:g}")
        return self


class _Planner(_Model):
    strategy: Literal["tau-h", "tau-g", "tau-j", "oaat"] = "tau-h"
    particles: Annotated[int, Field(ge=2, le=100000)] = DEFAULT_PARTICLES
    iterations: Annotated[int, Field(ge=1, le=1000000)] = DEFAULT_ITERATIONS
    seed: Annotated[int, Field(ge=0, le=MAX_SEED)] = 0


class _Vehicle(_Model):
    id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
    start: Point
    via: list[Point] = Field(default_factory=list, max_length=MAX_VIA_POINTS)
    goal: Point
    via_mode: ViaMode | None = None


class _Mission(_Model):
    name: Annotated[str, Field(min_length=1, max_length=200)]
    frame: Literal["enu", "ned"] = "enu"
    origin: _Origin | None = None
    arrival_time: ArrivalTime
    arrival_slack: Annotated[float, Field(ge=1.0, le=10.0, allow_inf_nan=False)] | None = None
    via_mode: ViaMode = "stop"
    via_tolerance: Positive = DEFAULT_VIA_TOLERANCE
    limits: _Limits
    paz: _Paz
    safe_distance: Positive
    tracking_tolerance: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    geofence: _Geofence | None = None
    planner: _Planner = Field(default_factory=_Planner)
    vehicles: Annotated[list[_Vehicle], Field(min_length=1, max_length=MAX_VEHICLES)]


# --------------------------------------------------------------------------- errors


_TYPE_WORDS = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "list_type": "a list",
    "model_type": "a mapping",
    "dict_type": "a mapping",
    "bool_type": "true or false",
}


def _describe(err: ErrorDetails, loc: tuple[Any, ...]) -> str:
    kind = err["type"]
    if kind == "extra_forbidden":
        return "unknown key (not part of the mission format; check the spelling)"
    if kind == "missing":
        return "required field is missing"
    if kind in ("too_short", "too_long"):
        ctx = err.get("ctx", {})
        got = ctx.get("actual_length")
        point = bool(loc) and (loc[-1] in ("start", "goal", "min", "max") or (len(loc) > 1 and loc[-2] == "via"))
        if point:
            return f"expected a point of 3 numbers [x, y, z], got {got} value{'s' if got != 1 else ''}"
        if kind == "too_short":
            return f"expected at least {ctx.get('min_length')} item(s), got {got}"
        return f"expected at most {ctx.get('max_length')} item(s), got {got}"
    if kind in _TYPE_WORDS:
        return f"expected {_TYPE_WORDS[kind]}, got {quoted(err.get('input'))}"
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if "input" in err and kind not in ("model_attributes_type",):
        return f"{msg} (got {quoted(err['input'])})"
    return msg


def _validation_error(source: str, exc: ValidationError, root: yaml.Node | None) -> InputError:
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith(("function-", "model["))))
        # union branches (``origin`` may be null) add a type tag to the location: drop it
        loc = tuple(p for p in loc if p not in ("_Origin", "_Geofence", "none"))
        line = node_line(root, loc)
        where = f"line {line}: " if line else ""
        lines.append(f"{where}{field_path(loc)}: {_describe(err, loc)}")
    uniq = list(dict.fromkeys(lines))
    head = f"{source}: invalid mission ({len(uniq)} error{'s' if len(uniq) > 1 else ''})"
    return InputError(head + ":\n  " + listed(uniq))


# --------------------------------------------------------------------------- conversion


def _vec(p: Sequence[float]) -> Vec3:
    return (float(p[0]), float(p[1]), float(p[2]))


def _from_model(m: _Mission) -> Mission:
    auto = m.arrival_time == "auto"
    paz = Paz(float(m.paz.diameter), float(m.paz.height))
    tol = default_tracking_tolerance(paz, float(m.safe_distance)) if m.tracking_tolerance is None else float(m.tracking_tolerance)
    return Mission(
        name=m.name,
        frame=m.frame,
        origin=None if m.origin is None else Origin(float(m.origin.lat), float(m.origin.lon), float(m.origin.alt)),
        arrival_time=math.inf if auto else float(m.arrival_time),
        limits=Limits(float(m.limits.vmax), float(m.limits.amax)),
        paz=paz,
        safe_distance=float(m.safe_distance),
        tracking_tolerance=tol,
        geofence=None if m.geofence is None else Geofence(_vec(m.geofence.min), _vec(m.geofence.max)),
        planner=PlannerSettings(m.planner.strategy, m.planner.particles, m.planner.iterations, m.planner.seed),
        vehicles=tuple(
            VehicleSpec(v.id, _vec(v.start), tuple(_vec(p) for p in v.via), _vec(v.goal), v.via_mode or m.via_mode)
            for v in m.vehicles
        ),
        via_mode=m.via_mode,
        via_tolerance=float(m.via_tolerance),
        arrival_slack=(float(m.arrival_slack) if m.arrival_slack is not None else DEFAULT_ARRIVAL_SLACK) if auto else None,
    )


def _cross_field_problems(m: _Mission, root: yaml.Node | None) -> list[str]:
    """Rules between fields that the models cannot state (each names its field and line)."""
    problems = []
    if m.arrival_slack is not None and m.arrival_time != "auto":
        line = node_line(root, ("arrival_slack",))
        problems.append(
            f"{f'line {line}: ' if line else ''}arrival_slack: only with arrival_time: auto "
            f"(arrival_time is {m.arrival_time!r})"
        )
    return problems


def mission_to_dict(m: Mission) -> dict[str, Any]:
    """The mission as plain JSON/YAML-ready data (the mission format, every field explicit).

    The fields added after the first plan format (``via_mode``, ``via_tolerance``,
    ``arrival_slack``, ``tracking_tolerance``, a vehicle's own ``via_mode``) appear only when they differ from their
    defaults, so a mission that does not use them gives the same data (and plan files) as before.
    """
    out: dict[str, Any] = {
        "name": m.name,
        "frame": m.frame,
        "origin": None if m.origin is None else {"lat": m.origin.lat, "lon": m.origin.lon, "alt": m.origin.alt},
        "arrival_time": "auto" if m.auto_arrival else m.arrival_time,
    }
    if m.arrival_slack is not None:
        out["arrival_slack"] = m.arrival_slack
    if m.via_mode != "stop":
        out["via_mode"] = m.via_mode
    if m.via_tolerance != DEFAULT_VIA_TOLERANCE:
        out["via_tolerance"] = m.via_tolerance
    out |= {
        "limits": {"vmax": m.limits.vmax, "amax": m.limits.amax},
        "paz": {"diameter": m.paz.diameter, "height": m.paz.height},
        "safe_distance": m.safe_distance,
    }
    if m.tracking_tolerance != default_tracking_tolerance(m.paz, m.safe_distance):
        out["tracking_tolerance"] = m.tracking_tolerance
    return out | {
        "geofence": None if m.geofence is None else {"min": list(m.geofence.min), "max": list(m.geofence.max)},
        "planner": {
            "strategy": m.planner.strategy,
            "particles": m.planner.particles,
            "iterations": m.planner.iterations,
            "seed": m.planner.seed,
        },
        "vehicles": [
            {"id": v.id, "start": list(v.start), "via": [list(p) for p in v.via], "goal": list(v.goal)}
            | ({"via_mode": v.via_mode} if v.via_mode != m.via_mode else {})
            for v in m.vehicles
        ],
    }


def mission_from_dict(data: Any, source: str = "<mission>", *, _root: yaml.Node | None = None) -> Mission:
    """Validate plain data (as from YAML/JSON) into a :class:`Mission`; raises ``InputError``.

    Runs field validation, then every geometric pre-check (:func:`geometry_problems`).
    """
    if not isinstance(data, dict):
        raise InputError(f"{source}: a mission must be a mapping of fields, got {type(data).__name__}")
    try:
        model = _Mission.model_validate(data)
    except ValidationError as exc:
        raise _validation_error(source, exc, _root) from None
    cross = _cross_field_problems(model, _root)
    if cross:
        raise InputError(f"{source}: invalid mission ({len(cross)} error{'s' if len(cross) > 1 else ''}):\n  " + "\n  ".join(cross))
    mission = _from_model(model)
    problems = geometry_problems(mission)
    if problems:
        head = f"{source}: mission fails its pre-checks ({len(problems)} problem{'s' if len(problems) > 1 else ''})"
        raise InputError(head + ":\n  " + listed(problems))
    return mission


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read and validate a mission YAML file; raises ``InputError`` (file, line, field)."""
    source = str(path)
    data, root = read_yaml_file(path, "mission", MAX_MISSION_BYTES)
    if data is None:
        raise InputError(f"{source}: the mission file is empty")
    return mission_from_dict(data, source, _root=root)
