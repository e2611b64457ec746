"""The fleet file (``--fleet FLEET.yaml``): which connection reaches which vehicle.

```yaml
vehicles:
  uav1: udpin:0.0.0.0:14550                 # short form: just the connection string
  uav2: {connect: "tcp:192.168.1.12:5760", autopilot: px4}
  uav3: {connect: /dev/ttyUSB0, baud: 57600, sysid: 3}
```

Each vehicle id must be a vehicle of the plan. ``connect`` is a pymavlink connection
string (see ``gcs_tau.mavlink.connection.validate_connection``); ``autopilot`` (``ardupilot`` or
``px4``) is only needed when the HEARTBEAT does not tell (and is checked against it
when it does); ``sysid`` picks one system when the connection carries several;
``baud`` is for serial ports. Unknown keys are errors. Every error names the field
path (``vehicles.uav2.autopilot``) and what was expected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gcs_tau.core.errors import InputError
from gcs_tau.core.yamlfile import field_path, yaml_error
from gcs_tau.mavlink.connection import validate_connection
from gcs_tau.mavlink.modes import Autopilot

AUTOPILOT_NAMES: dict[str, Autopilot] = {"ardupilot": "ardupilot", "px4": "px4"}
"""The ``--autopilot`` / fleet-file ``autopilot`` values."""


@dataclass(frozen=True)
class FleetEntry:
    """One vehicle of a fleet: id, connection string and the optional hints."""

    id: str
    connect: str
    autopilot: Autopilot | None = None
    sysid: int | None = None
    baud: int = 115200


class _Vehicle(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    connect: str
    autopilot: Autopilot | None = None
    sysid: int | None = Field(default=None, ge=1, le=254)
    baud: int = Field(default=115200, gt=0)

    @field_validator("connect")
    @classmethod
    def _connect(cls, v: str) -> str:
        try:
            return validate_connection(v, where="connection")
        except InputError as err:
            raise ValueError(str(err).removeprefix("connection: ")) from None


class _Fleet(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    vehicles: dict[str, _Vehicle] = Field(min_length=1)

    @field_validator("vehicles", mode="before")
    @classmethod
    def _short_form(cls, v: Any) -> Any:
        if isinstance(v, Mapping):
            return {str(k): ({"connect": x} if isinstance(x, str) else x) for k, x in v.items()}
        return v


def format_validation_error(err: ValidationError, source: str) -> str:
    """One line per problem: ``source: field.path: message``."""
    lines = []
    for e in err.errors():
        loc = field_path(tuple(x for x in e["loc"] if x not in ("function-after", "function-before")))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (expected one of: connect, autopilot, sysid, baud)" if loc.count(".") >= 2 else "unknown key (expected: vehicles)"
        lines.append(f"{source}: {loc}: {msg}")
    return "\n".join(lines)


def parse_fleet(data: Any, source: str = "fleet") -> dict[str, FleetEntry]:
    """Validate a fleet mapping (as loaded from YAML) into ``{id: FleetEntry}``."""
    if not isinstance(data, Mapping):
        raise InputError(f"{source}: expected a mapping with key 'vehicles', got {type(data).__name__}")
    try:
        model = _Fleet.model_validate(data)
    except ValidationError as err:
        raise InputError(format_validation_error(err, source)) from None
    seen: dict[str, str] = {}
    for vid, v in model.vehicles.items():
        if v.connect in seen and not v.connect.startswith("udpout:"):
            raise InputError(
                f"{source}: vehicles.{vid}.connect: {v.connect!r} is also used by vehicle {seen[v.connect]}; "
                "each vehicle needs its own connection"
            )
        seen[v.connect] = vid
    return {vid: FleetEntry(vid, v.connect, v.autopilot, v.sysid, v.baud) for vid, v in model.vehicles.items()}


def load_fleet(path: str | Path) -> dict[str, FleetEntry]:
    """Read and validate ``FLEET.yaml``; ``InputError`` naming the file and field on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(f"{p}: cannot read fleet file: {err.strerror or err}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise yaml_error(str(p), err) from None
    return parse_fleet(data, str(p))


def parse_connect_args(items: list[str] | None) -> dict[str, FleetEntry]:
    """``--connect ID=URL`` options into ``{id: FleetEntry}`` (``InputError`` naming the bad one)."""
    out: dict[str, FleetEntry] = {}
    for item in items or []:
        vid, sep, url = item.partition("=")
        vid = vid.strip()
        if not sep or not vid or not url.strip():
            raise InputError(f"--connect {item!r}: expected ID=CONNECTION, e.g. uav1=udpin:0.0.0.0:14550")
        if vid in out:
            raise InputError(f"--connect: vehicle {vid} given twice")
        out[vid] = FleetEntry(vid, validate_connection(url, where=f"--connect {vid}"))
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
