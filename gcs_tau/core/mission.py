"""The mission: what the fleet must do, validated from YAML.

A mission is plain frozen dataclasses (:class:`Mission` and its parts). It is read from
YAML by :func:`load_mission` (PyYAML ``safe_load`` with duplicate keys rejected) and
validated by pydantic v2 models that forbid unknown keys. Every error names the field
path (``vehicles[2].goal``), the YAML line when known, and what was expected; errors
raise :class:`gcs_tau.core.errors.InputError`.

Coordinates are metres in the mission frame (``enu`` by default, or ``ned``), relative
to ``origin``. After field validation, the geometric pre-checks run (duplicate ids,
starts or goals inside each other's PAZ, points outside the geofence, a ``safe_distance``
the PAZ does not cover); the timing pre-check (arrival time too short for the limits)
depends on the tau law and lives in :func:`gcs_tau.planning.planner.precheck_timing`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from gcs_tau.core.errors import InputError

Vec3 = tuple[float, float, float]

STRATEGIES: tuple[str, ...] = ("tau-h", "tau-g", "tau-j", "oaat")
"""Planner strategies: the three tau laws, and ``oaat`` (straight lines, delays, waypoints)."""



def law_of(strategy: str) -> str:
    """The tau law a strategy flies: its own for the tau strategies, tau-H timing for ``oaat``
    (whose segments are straight lines: equal k on every axis)."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
    return "tau-h" if strategy == "oaat" else strategy


DEFAULT_PARTICLES = 40
DEFAULT_ITERATIONS = 150


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the mission frame: degrees, metres above mean sea level."""

    lat: float
    lon: float
    alt: float


@dataclass(frozen=True)
class Limits:
    """Per-axis limits of Eq. 14: ``vmax`` (m/s) and ``amax`` (m/s^2)."""

    vmax: float
    amax: float


@dataclass(frozen=True)
class Paz:
    """Protected airspace zone of Eq. 13: ellipsoid of ``diameter`` D and ``height`` L (m)."""

    diameter: float
    height: float

    @property
    def inverse_semi_axes(self) -> np.ndarray:
        """``(2/D, 2/D, 2/L)`` (1/m): scaling that maps the PAZ to the unit sphere, shape (3,)."""
        return np.array([2.0 / self.diameter, 2.0 / self.diameter, 2.0 / self.height])


@dataclass(frozen=True)
class Geofence:
    """Axis-aligned box (m, mission frame) every vehicle centre must stay in."""

    min: Vec3
    max: Vec3


@dataclass(frozen=True)
class PlannerSettings:
    """Planner defaults stored in the mission (the CLI can override each)."""

    strategy: str = "tau-h"
    particles: int = DEFAULT_PARTICLES
    iterations: int = DEFAULT_ITERATIONS
    seed: int = 0


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle's route: ``start``, optional ``via`` points (in order), ``goal`` (m)."""

    id: str
    start: Vec3
    via: tuple[Vec3, ...]
    goal: Vec3

    @property
    def route(self) -> np.ndarray:
        """Start, via points, goal: ``(m+1, 3)`` (m)."""
        return np.array([self.start, *self.via, self.goal], dtype=float)


@dataclass(frozen=True)
class Mission:
    """A validated mission (see ``docs/mission-format.md``)."""

    name: str
    frame: str
    origin: Origin | None
    arrival_time: float
    limits: Limits
    paz: Paz
    safe_distance: float
    geofence: Geofence | None
    planner: PlannerSettings
    vehicles: tuple[VehicleSpec, ...]

    @property
    def ids(self) -> tuple[str, ...]:
        """Vehicle ids in mission order."""
        return tuple(v.id for v in self.vehicles)


# --------------------------------------------------------------------------- pydantic models

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Point = Annotated[list[Finite], Field(min_length=3, max_length=3)]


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
        for axis, lo, hi in zip("xyz", self.min, self.max):
            if not lo < hi:
                raise ValueError(f"geofence min must be below max on every axis; on {axis}: min {lo:g} >= max {hi:g}")
        return self


class _Planner(_Model):
    strategy: Literal["tau-h", "tau-g", "tau-j", "oaat"] = "tau-h"
    particles: Annotated[int, Field(ge=2, le=100000)] = DEFAULT_PARTICLES
    iterations: Annotated[int, Field(ge=1, le=1000000)] = DEFAULT_ITERATIONS
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0


class _Vehicle(_Model):
    id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
    start: Point
    via: list[Point] = Field(default_factory=list)
    goal: Point


class _Mission(_Model):
    name: Annotated[str, Field(min_length=1, max_length=200)]
    frame: Literal["enu", "ned"] = "enu"
    origin: _Origin | None = None
    arrival_time: Positive
    limits: _Limits
    paz: _Paz
    safe_distance: Positive
    geofence: _Geofence | None = None
    planner: _Planner = Field(default_factory=_Planner)
    vehicles: Annotated[list[_Vehicle], Field(min_length=1)]


# --------------------------------------------------------------------------- YAML


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML keeps the last one silently)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {key!r} (first at line {seen[key].start_mark.line + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def yaml_error(source: str, err: yaml.YAMLError) -> InputError:
    """``InputError`` for a YAML syntax error: ``source: YAML syntax error at line L, column C: ...``."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "unknown line"
    detail = f"{context}: {problem}" if context and problem and context not in problem else problem
    return InputError(f"{source}: YAML syntax error at {where}: {detail}")


def _node_line(root: yaml.Node | None, loc: Sequence[Any]) -> int | None:
    """1-based line of the YAML node at path ``loc`` (deepest existing node), if any."""
    node = root
    line = None if node is None else node.start_mark.line + 1
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.value == str(part):
                    nxt = v
                    line = k.start_mark.line + 1
                    break
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
        if node is None:
            break
    return line


# --------------------------------------------------------------------------- errors


def field_path(loc: Sequence[Any]) -> str:
    """``('vehicles', 2, 'goal')`` -> ``vehicles[2].goal``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


_TYPE_WORDS = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "list_type": "a list",
    "model_type": "a mapping",
    "dict_type": "a mapping",
    "bool_type": "true or false",
}


def _describe(err: dict[str, Any], loc: tuple[Any, ...]) -> str:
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
        return f"expected {_TYPE_WORDS[kind]}, got {err.get('input')!r}"
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if "input" in err and kind not in ("model_attributes_type",):
        return f"{msg} (got {err['input']!r})"
    return msg


def _validation_error(source: str, exc: ValidationError, root: yaml.Node | None) -> InputError:
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith(("function-", "model["))))
        # union branches (``origin`` may be null) add a type tag to the location: drop it
        loc = tuple(p for p in loc if p not in ("_Origin", "_Geofence", "none"))
        line = _node_line(root, loc)
        where = f"line {line}: " if line else ""
        lines.append(f"{where}{field_path(loc)}: {_describe(err, loc)}")
    uniq = list(dict.fromkeys(lines))
    head = f"{source}: invalid mission ({len(uniq)} error{'s' if len(uniq) > 1 else ''})"
    return InputError(head + ":\n  " + "\n  ".join(uniq))


# --------------------------------------------------------------------------- conversion


def _vec(p: Sequence[float]) -> Vec3:
    return (float(p[0]), float(p[1]), float(p[2]))


def _from_model(m: _Mission) -> Mission:
    return Mission(
        name=m.name,
        frame=m.frame,
        origin=None if m.origin is None else Origin(float(m.origin.lat), float(m.origin.lon), float(m.origin.alt)),
        arrival_time=float(m.arrival_time),
        limits=Limits(float(m.limits.vmax), float(m.limits.amax)),
        paz=Paz(float(m.paz.diameter), float(m.paz.height)),
        safe_distance=float(m.safe_distance),
        geofence=None if m.geofence is None else Geofence(_vec(m.geofence.min), _vec(m.geofence.max)),
        planner=PlannerSettings(m.planner.strategy, m.planner.particles, m.planner.iterations, m.planner.seed),
        vehicles=tuple(
            VehicleSpec(v.id, _vec(v.start), tuple(_vec(p) for p in v.via), _vec(v.goal)) for v in m.vehicles
        ),
    )


def mission_to_dict(m: Mission) -> dict[str, Any]:
    """The mission as plain JSON/YAML-ready data (the mission format, every field explicit)."""
    return {
        "name": m.name,
        "frame": m.frame,
        "origin": None if m.origin is None else {"lat": m.origin.lat, "lon": m.origin.lon, "alt": m.origin.alt},
        "arrival_time": m.arrival_time,
        "limits": {"vmax": m.limits.vmax, "amax": m.limits.amax},
        "paz": {"diameter": m.paz.diameter, "height": m.paz.height},
        "safe_distance": m.safe_distance,
        "geofence": None if m.geofence is None else {"min": list(m.geofence.min), "max": list(m.geofence.max)},
        "planner": {
            "strategy": m.planner.strategy,
            "particles": m.planner.particles,
            "iterations": m.planner.iterations,
            "seed": m.planner.seed,
        },
        "vehicles": [
            {"id": v.id, "start": list(v.start), "via": [list(p) for p in v.via], "goal": list(v.goal)}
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
    mission = _from_model(model)
    problems = geometry_problems(mission)
    if problems:
        head = f"{source}: mission fails its pre-checks ({len(problems)} problem{'s' if len(problems) > 1 else ''})"
        raise InputError(head + ":\n  " + "\n  ".join(problems))
    return mission


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read and validate a mission YAML file; raises ``InputError`` (file, line, field)."""
    p = Path(path)
    source = str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{source}: no such mission file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{source}: cannot read mission file: {err}") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as err:
        raise yaml_error(source, err) from None
    if data is None:
        raise InputError(f"{source}: the mission file is empty")
    return mission_from_dict(data, source, _root=root)


# --------------------------------------------------------------------------- pre-checks


def paz_metric(delta: np.ndarray, paz: Paz) -> np.ndarray:
    """Eq. 13 left-hand side for relative positions ``delta`` ``(..., 3)``: < 1 is a conflict."""
    q = np.asarray(delta, dtype=float) * paz.inverse_semi_axes
    return np.sum(q * q, axis=-1)


def _fmt(p: Sequence[float]) -> str:
    return "[" + ", ".join(f"{x:g}" for x in p) + "]"


def geometry_problems(m: Mission) -> list[str]:
    """Every geometric pre-check failure, each naming the fields: [] when the mission is sound."""
    problems: list[str] = []
    first: dict[str, int] = {}
    for i, v in enumerate(m.vehicles):
        if v.id in first:
            problems.append(f"vehicles[{i}].id: duplicate id {v.id!r} (already used by vehicles[{first[v.id]}].id)")
        else:
            first[v.id] = i
    cover = min(m.paz.diameter, m.paz.height) / 2.0
    if m.safe_distance > cover:
        problems.append(
            f"safe_distance: {m.safe_distance:g} m is larger than the PAZ half-size min(D, L)/2 = {cover:g} m; "
            "the PAZ (paz.diameter, paz.height) must contain the safe-distance sphere"
        )
    for which in ("start", "goal"):
        pts = np.array([getattr(v, which) for v in m.vehicles])
        if len(pts) > 1:
            rel = pts[:, None, :] - pts[None, :, :]
            metric = paz_metric(rel, m.paz)
            ii, jj = np.nonzero(np.triu(metric < 1.0, 1))
            for i, j in zip(ii.tolist(), jj.tolist()):
                dist = float(np.linalg.norm(rel[i, j]))
                problems.append(
                    f"vehicles[{i}].{which} and vehicles[{j}].{which}: {m.vehicles[i].id!r} and {m.vehicles[j].id!r} "
                    f"are {dist:.3g} m apart, inside each other's PAZ (D={m.paz.diameter:g} m, L={m.paz.height:g} m)"
                )
    if m.geofence is not None:
        lo, hi = np.array(m.geofence.min), np.array(m.geofence.max)
        for i, v in enumerate(m.vehicles):
            named = [("start", v.start)] + [(f"via[{j}]", p) for j, p in enumerate(v.via)] + [("goal", v.goal)]
            for name, p in named:
                arr = np.array(p)
                bad = [
                    f"{axis}={arr[a]:g} {'<' if arr[a] < lo[a] else '>'} {lo[a] if arr[a] < lo[a] else hi[a]:g}"
                    for a, axis in enumerate("xyz")
                    if not lo[a] <= arr[a] <= hi[a]
                ]
                if bad:
                    problems.append(
                        f"vehicles[{i}].{name}: {_fmt(p)} is outside the geofence "
                        f"{_fmt(m.geofence.min)}..{_fmt(m.geofence.max)} ({', '.join(bad)})"
                    )
    return problems


def with_planner(m: Mission, **overrides: Any) -> Mission:
    """A copy of ``m`` with planner settings replaced (``None`` values are ignored)."""
    kept = {k: v for k, v in overrides.items() if v is not None}
    return replace(m, planner=replace(m.planner, **kept)) if kept else m
