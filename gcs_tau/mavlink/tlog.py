"""MAVLink telemetry logs (``.tlog``), the format MAVProxy, QGroundControl and Mission Planner write."""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

from gcs_tau.mavlink.dialect import mavutil


class TlogWriter:
    """A standard MAVLink telemetry log (``.tlog``): for every message, an 8-byte
    big-endian timestamp (microseconds since the UNIX epoch) followed by the raw
    MAVLink packet. MAVProxy, QGroundControl, Mission Planner and pymavlink's
    ``mavlogdump.py`` read it. Both directions are logged (received and sent)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - open for the whole flight; close() closes it
        self.count = 0

    def write(self, packet: bytes | bytearray, unix_time: float | None = None) -> None:
        """Append one packet stamped with ``unix_time`` (s, default now)."""
        if self._fh is None or not packet:
            return
        usec = int((time.time() if unix_time is None else unix_time) * 1e6)
        self._fh.write(struct.pack(">Q", usec) + bytes(packet))
        self.count += 1

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            self._fh.close()
            self._fh = None


def tlog_messages(path: str | Path, limit: int = 10**7) -> Iterator[Any]:
    """Every MAVLink message of a ``.tlog`` in order (pymavlink messages, both directions), at most ``limit``."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    try:
        for _ in range(limit):
            m = conn.recv_match()
            if m is None:
                return
            yield m
    finally:
        conn.close()
