"""The legs file: one vehicle's verified legs for the on-board player (``docs/onboard.md``).

A small ASCII text the Lua player (``tau_player.lua``) parses in a few lines: a header (format,
version, vehicle id, via mode), the vehicle's frame (the exact affine map from the mission frame
to the vehicle's LOCAL_NED: ``ned = M @ x + b``, ``M`` row-major), one leg per line in the mission
frame and on the mission clock (``t0`` relative to the mission start, which the ground station
gives later), and a last line with the FNV-1a 32-bit hash of every byte before it. Numbers are
written with ``%.17g``, so reading gives back the same doubles bit for bit.

The legs stay on mission axes because each axis closes its own gap with its own ``k``: a rotated
leg is not a per-axis tau leg in NED, so the player evaluates the mission-frame state and applies
``M``, ``b`` (the frame offset to the vehicle's EKF origin included). Pure except
:func:`write_legs` and :func:`read_legs`.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.errors import InputError
from gcs_tau.core.fileio import atomic_write_text, read_text_file
from gcs_tau.core.tau import LAWS
from gcs_tau.core.trajectory import VIA_MODES, Segment, Trajectory

Array = NDArray[np.float64]

LEGS_FORMAT = "gcs-tau-legs"
LEGS_VERSION = 1
HASH_NAME = "fnv1a32"
MAX_LEGS = 400
"""Legs a file may hold (as the player: a vehicle has at most 100 via points, plus inserted waypoints)."""
MAX_LEGS_BYTES = 256 * 1024
_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_FNV_OFFSET = 0x811C9DC5
_FNV_PRIME = 0x01000193


class AffineFrame(Protocol):
    """Mission frame -> one vehicle's LOCAL_NED: ``ned = x @ m.T + b`` (``gcs_tau.flight.setpoints.VehicleFrame``)."""

    @property
    def m(self) -> Array: ...

    @property
    def b(self) -> Array: ...


def fnv1a32(data: bytes) -> int:
    """FNV-1a, 32 bits: ``h = 0x811c9dc5``; per byte ``h = ((h ^ byte) * 0x01000193) mod 2^32``."""
    h = _FNV_OFFSET
    for byte in data:
        h = ((h ^ byte) * _FNV_PRIME) & 0xFFFFFFFF
    return h


@dataclass(frozen=True, eq=False)
class Legs:
    """One vehicle's legs as the file holds them: ``m`` (3, 3), ``b`` (3,) its frame; ``hash`` 8 hex digits."""

    vehicle_id: str
    trajectory: Trajectory
    m: Array
    b: Array
    hash: str


def _num(x: float) -> str:
    if not math.isfinite(x):
        raise ValueError(f"legs hold finite numbers only, got {x!r}")
    return format(float(x), ".17g")


def legs_text(vehicle_id: str, trajectory: Trajectory, frame: AffineFrame) -> str:
    """The legs file of ``vehicle_id`` flying ``trajectory`` (mission frame, mission clock) in ``frame``.

    ``ValueError`` for an id the file cannot carry (not ``[A-Za-z0-9_.-]{1,64}``, as mission ids),
    a non-finite number, or more than :data:`MAX_LEGS` legs.
    """
    if not _ID.match(vehicle_id):
        raise ValueError(f"vehicle id {vehicle_id!r}: expected 1-64 characters of A-Z a-z 0-9 _ . -")
    segs = trajectory.segments
    if len(segs) > MAX_LEGS:
        raise ValueError(f"{len(segs)} legs; a legs file holds at most {MAX_LEGS}")
    m = np.asarray(frame.m, dtype=float).reshape(3, 3)
    b = np.asarray(frame.b, dtype=float).reshape(3)
    lines = [
        f"{LEGS_FORMAT} {LEGS_VERSION}",
        f"vehicle {vehicle_id}",
        f"via_mode {trajectory.via_mode}",
        "frame " + " ".join(_num(x) for x in [*m.ravel(), *b]),
        f"legs {len(segs)}",
    ]
    for s in segs:
        nums = [s.t0, s.duration, *s.start, *s.goal, *s.k]
        lines.append(f"leg {s.law} " + " ".join(_num(x) for x in nums))
    payload = "\n".join(lines) + "\n"
    return payload + f"{HASH_NAME} {fnv1a32(payload.encode('ascii')):08x}\n"


def write_legs(path: str | os.PathLike[str], vehicle_id: str, trajectory: Trajectory, frame: AffineFrame) -> str:
    """Write :func:`legs_text` to ``path`` atomically; returns the hash (8 hex digits) the player reports."""
    text = legs_text(vehicle_id, trajectory, frame)
    atomic_write_text(path, text)
    return text.rsplit(" ", 1)[1].strip()


def _floats(words: list[str], n: int, where: str) -> list[float]:
    if len(words) != n:
        raise InputError(f"{where}: expected {n} numbers, got {len(words)}")
    try:
        out = [float(w) for w in words]
    except ValueError:
        raise InputError(f"{where}: expected numbers, got {' '.join(words)[:80]!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise InputError(f"{where}: numbers must be finite")
    return out


def parse_legs(text: str, source: str = "legs file") -> Legs:
    """Parse a legs file; ``InputError`` naming the line and what was expected (the hash is checked first)."""
    body, sep, last = text.rstrip("\n").rpartition("\n")
    payload = body + sep
    words = last.split()
    if not sep or len(words) != 2 or words[0] != HASH_NAME or not re.fullmatch(r"[0-9a-f]{8}", words[1]):
        raise InputError(f"{source}: last line: expected '{HASH_NAME} <8 hex digits>'")
    try:
        data = payload.encode("ascii")
    except UnicodeEncodeError:
        raise InputError(f"{source}: not ASCII text") from None
    got = f"{fnv1a32(data):08x}"
    if got != words[1]:
        raise InputError(f"{source}: hash does not match: the file says {words[1]}, its contents hash to {got} (corrupted or edited)")
    lines = payload.split("\n")[:-1]
    if len(lines) < 5:
        raise InputError(f"{source}: {len(lines)} lines before the hash; expected a header of 5 and the legs")

    def field(i: int, key: str) -> list[str]:
        w = lines[i].split()  # any run of blanks, as the Lua player's %S+
        if len(w) < 2 or w[0] != key:
            raise InputError(f"{source}: line {i + 1}: expected '{key} ...'")
        return w[1:]

    if field(0, LEGS_FORMAT) != [str(LEGS_VERSION)]:
        raise InputError(f"{source}: line 1: expected '{LEGS_FORMAT} {LEGS_VERSION}'")
    vid = field(1, "vehicle")
    if len(vid) != 1 or not _ID.match(vid[0]):
        raise InputError(f"{source}: line 2: expected 'vehicle <id>'")
    mode = field(2, "via_mode")
    if len(mode) != 1 or mode[0] not in VIA_MODES:
        raise InputError(f"{source}: line 3: expected 'via_mode stop' or 'via_mode pass'")
    fr = _floats(field(3, "frame"), 12, f"{source}: line 4 (frame)")
    count = field(4, "legs")
    if len(count) != 1 or not count[0].isdigit() or not 1 <= int(count[0]) <= MAX_LEGS:
        raise InputError(f"{source}: line 5: expected 'legs <1-{MAX_LEGS}>'")
    n = int(count[0])
    if len(lines) != 5 + n:
        raise InputError(f"{source}: 'legs {n}' but {len(lines) - 5} leg lines")
    segs = []
    for i in range(5, 5 + n):
        w = field(i, "leg")
        where = f"{source}: line {i + 1} (leg {i - 4})"
        if w[0] not in LAWS:
            raise InputError(f"{where}: law {w[0][:20]!r}; expected one of {', '.join(LAWS)}")
        x = _floats(w[1:], 11, where)
        try:
            segs.append(Segment(w[0], x[0], x[1], (x[2], x[3], x[4]), (x[5], x[6], x[7]), (x[8], x[9], x[10])))
        except ValueError as err:
            raise InputError(f"{where}: {err}") from None
    try:
        traj = Trajectory(tuple(segs), mode[0])
    except ValueError as err:
        raise InputError(f"{source}: {err}") from None
    return Legs(vid[0], traj, np.array(fr[:9]).reshape(3, 3), np.array(fr[9:]), words[1])


def read_legs(path: str | os.PathLike[str]) -> Legs:
    """Read and check the legs file at ``path`` (:func:`parse_legs`)."""
    return parse_legs(read_text_file(path, "legs", MAX_LEGS_BYTES), str(path))
