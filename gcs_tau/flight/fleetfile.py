"""The fleet file (``--fleet FLEET.yaml``): which connection reaches which vehicle.

```yaml
vehicles:
  uav1: udpin:0.0.0.0:14550                 # short form: just the connection string
  uav2: {connect: "tcp:192.168.1.12:5760", autopilot: px4}
  uav3: {connect: /dev/ttyUSB0, baud: 57600, sysid: 3}
  r1: {connect: "udpin:0.0.0.0:14660", sysid: 11, capacity: 5000}   # two vehicles on one link
  r2: {connect: "udpin:0.0.0.0:14660", sysid: 12}
```

Each vehicle id must be a vehicle of the plan. ``connect`` is a pymavlink connection
string (see ``gcs_tau.mavlink.connection.validate_connection``); ``autopilot`` (``ardupilot`` or
``px4``) is only needed when the HEARTBEAT does not tell (and is checked against it
when it does); ``sysid`` picks one system when the connection carries several: vehicles
whose ``connect`` strings are equal share one link (one socket or serial port) and each needs
its own ``sysid`` there; ``baud`` is for serial ports; ``capacity`` (B/s, both directions together) is what the link carries (default: a
serial link's baud / 10, else unlimited), given once per link. Unknown and
duplicate keys are errors; the file holds at most 1 MiB and 1,000 vehicles
(:mod:`gcs_tau.core.limits`). Every error names the field path (``vehicles.uav2.autopilot``)
and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gcs_tau.core.errors import InputError, listed, quoted
from gcs_tau.core.limits import MAX_FLEET_BYTES, MAX_VEHICLES
from gcs_tau.core.yamlfile import field_path, read_yaml_file
from gcs_tau.mavlink.connection import validate_connection
from gcs_tau.mavlink.modes import Autopilot

AUTOPILOT_NAMES: dict[str, Autopilot] = {"ardupilot": "ardupilot", "px4": "px4"}
"""The ``--autopilot`` / fleet-file ``autopilot`` values."""
MAX_DRAG_PER_S = 100.0
"""1/s: the largest drag per unit mass fed forward (a quadrotor's is below 1)."""


@dataclass(frozen=True)
class FleetEntry:
    """One vehicle of a fleet: id, connection string and the optional hints."""

    id: str
    connect: str
    autopilot: Autopilot | None = None
    sysid: int | None = None
    baud: int = 115200
    drag: float = 0.0
    """1/s: the airframe's linear drag per unit mass fed forward in its setpoints (``drag_feed_forward``; 0: none)."""
    capacity: float | None = None
    """B/s both directions together of this vehicle's link (``capacity``; None: from the baud of a serial link, else unlimited)."""
    playback: Literal["stream", "onboard"] = "stream"
    """How its plan reaches it (``playback``): streamed setpoints, or played on board (ArduPilot, docs/onboard.md)."""


class _Vehicle(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    connect: str
    autopilot: Autopilot | None = None
    sysid: int | None = Field(default=None, ge=1, le=254)
    baud: int = Field(default=115200, gt=0)
    drag_feed_forward: float = Field(default=0.0, ge=0.0, le=MAX_DRAG_PER_S, allow_inf_nan=False)
    capacity: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    playback: Literal["stream", "onboard"] = "stream"

    @model_validator(mode="after")
    def _playback(self) -> _Vehicle:
        if self.playback == "onboard" and self.autopilot == "px4":
            raise ValueError("playback onboard is for ArduPilot (its Lua player); a PX4 vehicle is streamed: playback: stream")
        return self

    @field_validator("connect")
    @classmethod
    def _connect(cls, v: str) -> str:
        try:
            return validate_connection(v, where="connection")
        except InputError as err:
            raise ValueError(str(err).removeprefix("connection: ")) from None


class _Fleet(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    vehicles: dict[str, _Vehicle] = Field(min_length=1, max_length=MAX_VEHICLES)

    @field_validator("vehicles", mode="before")
    @classmethod
    def _short_form(cls, v: Any) -> Any:
        if isinstance(v, Mapping):
            out = {str(k): ({"connect": x} if isinstance(x, str) else x) for k, x in v.items()}
            if len(out) != len(v):
                raise ValueError("two vehicle ids are the same once read as text (e.g. 1 and '1')")
            return out
        return v


def format_validation_error(err: ValidationError, source: str) -> str:
    """One line per problem: ``source: field.path: message``."""
    lines = []
    for e in err.errors():
        loc = field_path(tuple(x for x in e["loc"] if x not in ("function-after", "function-before")))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (expected one of: connect, autopilot, sysid, baud, drag_feed_forward, capacity, playback)" if loc.count(".") >= 2 else "unknown key (expected: vehicles)"
        if "input" in e and e["type"] not in ("extra_forbidden", "missing") and "got" not in msg:
            msg += f" (got {quoted(e['input'])})"
        lines.append(f"{source}: {loc}: {msg}")
    return listed(lines, "\n")


def parse_fleet(data: Any, source: str = "fleet") -> dict[str, FleetEntry]:
    """Validate a fleet mapping (as loaded from YAML) into ``{id: FleetEntry}``."""
    if not isinstance(data, Mapping):
        raise InputError(f"{source}: expected a mapping with key 'vehicles', got {type(data).__name__}")
    try:
        model = _Fleet.model_validate(data)
    except ValidationError as err:
        raise InputError(format_validation_error(err, source)) from None
    fleet = {vid: FleetEntry(vid, v.connect, v.autopilot, v.sysid, v.baud, v.drag_feed_forward, v.capacity, v.playback)
             for vid, v in model.vehicles.items()}
    check_shared_links(fleet, source, "vehicles.{}")
    return fleet


def shared_links(fleet: Mapping[str, FleetEntry]) -> dict[str, list[FleetEntry]]:
    """``{connection string: its vehicles}`` in fleet order (equal strings are one link)."""
    out: dict[str, list[FleetEntry]] = {}
    for e in fleet.values():
        out.setdefault(e.connect, []).append(e)
    return out


def check_shared_links(fleet: Mapping[str, FleetEntry], source: str, where: str) -> None:
    """On a link carrying several vehicles, each needs a sysid of its own, and the link's
    ``baud``/``capacity`` must agree (``InputError`` naming the vehicles; ``where`` formats a
    vehicle id into its field path, e.g. ``vehicles.{}``)."""
    for url, entries in shared_links(fleet).items():
        if len(entries) < 2:
            continue
        for e in entries:
            if e.sysid is None:
                others = ", ".join(x.id for x in entries if x is not e)
                raise InputError(f"{source}: {where.format(e.id)}: {url!r} is shared with {others}: each vehicle on a shared "
                                 "link needs its sysid (the system id it sends with)")
        by_sysid: dict[int, str] = {}
        for e in entries:
            assert e.sysid is not None
            if e.sysid in by_sysid:
                raise InputError(f"{source}: {where.format(e.id)}: vehicles {by_sysid[e.sysid]} and {e.id} both have sysid "
                                 f"{e.sysid} on {url!r}; on one link every vehicle needs its own system id")
            by_sysid[e.sysid] = e.id
        for name in ("baud", "capacity"):
            values = {getattr(e, name) for e in entries if name == "baud" or e.capacity is not None}
            if len(values) > 1:
                raise InputError(f"{source}: {where.format(entries[-1].id)}.{name}: vehicles {', '.join(e.id for e in entries)} "
                                 f"share {url!r} but give different {name} values ({', '.join(f'{x:g}' for x in sorted(values))})")


def load_fleet(path: str | Path) -> dict[str, FleetEntry]:
    """Read and validate ``FLEET.yaml``; ``InputError`` naming the file and field on any problem."""
    data, _ = read_yaml_file(path, "fleet", MAX_FLEET_BYTES)
    if data is None:
        raise InputError(f"{path}: the fleet file is empty")
    return parse_fleet(data, str(Path(path)))


def parse_connect_args(items: list[str] | None) -> dict[str, FleetEntry]:
    """``--connect ID=URL[@SYSID]`` options into ``{id: FleetEntry}`` (``InputError`` naming the bad
    one). Equal URLs are one shared link; each vehicle there needs its ``@SYSID``."""
    out: dict[str, FleetEntry] = {}
    for item in items or []:
        vid, sep, url = item.partition("=")
        vid = vid.strip()
        if not sep or not vid or not url.strip():
            raise InputError(f"--connect {item!r}: expected ID=CONNECTION[@SYSID], e.g. uav1=udpin:0.0.0.0:14550")
        if vid in out:
            raise InputError(f"--connect: vehicle {vid} given twice")
        sysid = None
        if "@" in url:
            url, _, text = url.rpartition("@")
            if not text.strip().isdigit() or not 1 <= int(text) <= 254:
                raise InputError(f"--connect {item!r}: @SYSID must be a system id 1-254, got {text!r}")
            sysid = int(text)
        out[vid] = FleetEntry(vid, validate_connection(url, where=f"--connect {vid}"), sysid=sysid)
    check_shared_links(out, "--connect", "{}")
    return out


def parse_autopilot_args(items: list[str] | None, vehicle_ids: list[str]) -> dict[str, Autopilot]:
    """``--autopilot px4`` (every vehicle) / ``--autopilot ID=px4`` options -> ``{id: autopilot}``."""
    out: dict[str, Autopilot] = {}
    for item in items or []:
        vid, sep, name = item.partition("=")
        if not sep:
            vid, name = "", item
        ap = AUTOPILOT_NAMES.get(name.strip().lower())
        if ap is None:
            raise InputError(f"--autopilot {item!r}: expected ardupilot or px4 (optionally ID=ardupilot|px4)")
        if not vid:
            for v in vehicle_ids:
                out.setdefault(v, ap)
            continue
        if vid not in vehicle_ids:
            raise InputError(f"--autopilot {item!r}: no vehicle {vid!r} in the plan (vehicles: {', '.join(vehicle_ids)})")
        out[vid] = ap
    return out


def parse_drag_args(items: list[str] | None, vehicle_ids: list[str] | None) -> dict[str, float]:
    """``--drag-feed-forward PER_S`` (every vehicle) / ``ID=PER_S`` -> ``{id: 1/s}`` (``vehicle_ids``
    None: only the values are checked, before the plan is known)."""
    out: dict[str, float] = {}
    for item in items or []:
        vid, sep, text = item.partition("=")
        if not sep:
            vid, text = "", item
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not 0.0 <= value <= MAX_DRAG_PER_S or (sep and not vid.strip()):
            raise InputError(f"--drag-feed-forward {item!r}: expected a drag per unit mass 0-{MAX_DRAG_PER_S:g} /s, optionally ID=PER_S")
        if vehicle_ids is None:
            continue
        if not vid:
            out.update({v: value for v in vehicle_ids if v not in out})
        elif vid not in vehicle_ids:
            raise InputError(f"--drag-feed-forward {item!r}: no vehicle {vid!r} in the plan (vehicles: {', '.join(vehicle_ids)})")
        else:
            out[vid] = value
    return out


def parse_link_capacity_args(items: list[str] | None) -> dict[str | None, float]:
    """``--link-capacity B/s`` (every link) / ``LINK=B/s`` (the link of connection string LINK) ->
    ``{connection or None: B/s}`` (``InputError`` naming the bad one)."""
    out: dict[str | None, float] = {}
    for item in items or []:
        link, sep, text = item.rpartition("=")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0) or (sep and not link.strip()):
            raise InputError(f"--link-capacity {item!r}: expected bytes per second > 0, optionally LINK=B/s "
                             "(LINK a connection string of the fleet)")
        out[validate_connection(link, where=f"--link-capacity {item!r}") if sep else None] = value
    return out


def apply_link_capacity(fleet: Mapping[str, FleetEntry], caps: Mapping[str | None, float]) -> dict[str, FleetEntry]:
    """``fleet`` with the ``--link-capacity`` values (:func:`parse_link_capacity_args`) as its links' capacities
    (``InputError`` for a LINK that is no vehicle's connection)."""
    urls = {e.connect for e in fleet.values()}
    unknown = [u for u in caps if u is not None and u not in urls]
    if unknown:
        raise InputError(f"--link-capacity {unknown[0]}=...: no vehicle uses that connection (links: {', '.join(sorted(urls))})")
    out = {}
    for vid, e in fleet.items():
        cap = caps.get(e.connect, caps.get(None, e.capacity))
        out[vid] = replace(e, capacity=cap)
    return out


def check_autopilot_names(items: list[str] | None) -> None:
    """``InputError`` for an ``--autopilot`` value that is not ``ardupilot``/``px4`` (or ``ID=`` one
    of them); checked before the plan, and so its vehicle ids, is known."""
    for item in items or []:
        vid, sep, name = item.partition("=")
        if not sep:
            name = item
        if AUTOPILOT_NAMES.get(name.strip().lower()) is None or (sep and not vid.strip()):
            raise InputError(f"--autopilot {item!r}: expected ardupilot or px4 (optionally ID=ardupilot|px4)")


def match_fleet(fleet: dict[str, FleetEntry], vehicle_ids: list[str], source: str) -> None:
    """Every plan vehicle must have a connection and every connection a plan vehicle."""
    missing = [v for v in vehicle_ids if v not in fleet]
    extra = [v for v in fleet if v not in vehicle_ids]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"no connection for plan vehicle(s) {', '.join(missing)}")
        if extra:
            parts.append(f"vehicle(s) {', '.join(extra)} not in the plan (plan vehicles: {', '.join(vehicle_ids)})")
        raise InputError(f"{source}: " + "; ".join(parts))
