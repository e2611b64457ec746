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
``baud`` is for serial ports (which need the optional ``pyserial`` package). Unknown and
duplicate keys are errors; the file holds at most 1 MiB and 1,000 vehicles
(:mod:`gcs_tau.core.limits`). Every error names the field path (``vehicles.uav2.autopilot``)
and what was expected.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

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


class _Vehicle(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    connect: str
    autopilot: Autopilot | None = None
    sysid: int | None = Field(default=None, ge=1, le=254)
    baud: int = Field(default=115200, gt=0)
    drag_feed_forward: float = Field(default=0.0, ge=0.0, le=MAX_DRAG_PER_S, allow_inf_nan=False)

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


def check_drivers(fleet: Mapping[str, FleetEntry], source: str) -> None:
    """``InputError`` when a vehicle of ``fleet`` is on a serial port and the pyserial package
    that pymavlink opens serial ports with (an optional dependency) is not installed."""
    serial = [e.id for e in fleet.values() if not e.connect.startswith(("udp", "tcp"))]
    if serial and importlib.util.find_spec("serial") is None:
        raise InputError(f"{source}: {', '.join(serial)} on a serial port, which needs the pyserial package "
                         "(not installed): pip install pyserial")


def format_validation_error(err: ValidationError, source: str) -> str:
    """One line per problem: ``source: field.path: message``."""
    lines = []
    for e in err.errors():
        loc = field_path(tuple(x for x in e["loc"] if x not in ("function-after", "function-before")))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (expected one of: connect, autopilot, sysid, baud, drag_feed_forward)" if loc.count(".") >= 2 else "unknown key (expected: vehicles)"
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
    seen: dict[str, str] = {}
    for vid, v in model.vehicles.items():
        if v.connect in seen and not v.connect.startswith("udpout:"):
            raise InputError(
                f"{source}: vehicles.{vid}.connect: {v.connect!r} is also used by vehicle {seen[v.connect]}; "
                "each vehicle needs its own connection"
            )
        seen[v.connect] = vid
    return {vid: FleetEntry(vid, v.connect, v.autopilot, v.sysid, v.baud, v.drag_feed_forward) for vid, v in model.vehicles.items()}


def load_fleet(path: str | Path) -> dict[str, FleetEntry]:
    """Read and validate ``FLEET.yaml``; ``InputError`` naming the file and field on any problem."""
    data, _ = read_yaml_file(path, "fleet", MAX_FLEET_BYTES)
    if data is None:
        raise InputError(f"{path}: the fleet file is empty")
    return parse_fleet(data, str(Path(path)))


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
