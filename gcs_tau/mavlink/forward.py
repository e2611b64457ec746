"""``fly --forward URL``: every vehicle's MAVLink relayed to other ground-station tools
(QGroundControl, MAVProxy, Mission Planner), as ``mavproxy.py --out URL`` does, one way.

Every packet a vehicle sends is written, byte for byte (its own system id, sequence number
and signature), to every output, so a tool listening there sees each vehicle as if it were
connected to it: HEARTBEAT, position, attitude, modes, STATUSTEXT. Unlike MAVProxy, nothing
goes back: what the tools send (their heartbeats, parameter or mission downloads, stream-rate
requests, commands) is read and dropped (counted), because during a flight only gcs-tau
commands the vehicles, and a tool's stream-rate request or parameter download would change
or crowd the telemetry the flight's monitor depends on. URLs are pymavlink connection strings
(:mod:`gcs_tau.mavlink.connection`); ``udpout:127.0.0.1:14550`` is where QGroundControl listens.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

from gcs_tau.mavlink.connection import validate_connection
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.mavlink.link import GCS_COMPONENT_ID, GCS_SYSTEM_ID, LinkError, VehicleLink


class ForwardRelay:
    """Relays the packets of the links it is attached to (:meth:`attach`) to ``urls``.

    ``relayed`` counts the packets written to each output, ``dropped`` those read from it.
    """

    def __init__(self, urls: Sequence[str]) -> None:
        self.urls = [validate_connection(u, where="--forward") for u in urls]
        self.outputs: list[Any] = []
        self.relayed = dict.fromkeys(self.urls, 0)
        self.dropped = dict.fromkeys(self.urls, 0)
        self.closed = False
        try:
            for url in self.urls:
                self.outputs.append(mavutil.mavlink_connection(url, source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID,
                                                               autoreconnect=False, retries=1))
        except (OSError, ValueError) as err:
            self.close()
            raise LinkError(f"--forward {url}: cannot open: {err}") from err

    def attach(self, link: VehicleLink) -> None:
        """Relay everything ``link`` receives from its vehicle."""
        link.handlers.append(self._from_vehicle)

    def _from_vehicle(self, _link: VehicleLink, msg: Any) -> None:
        if self.closed:
            return
        buf = msg.get_msgbuf()
        for url, out in zip(self.urls, self.outputs, strict=True):
            try:
                out.write(buf)
                self.relayed[url] += 1
            except OSError:
                pass  # nobody listening (yet): as mavproxy, keep going
        self._drain()

    def _drain(self) -> None:
        """Read and drop what the tools sent (bounded per call)."""
        for url, out in zip(self.urls, self.outputs, strict=True):
            for _ in range(100):
                try:
                    m = out.recv_msg()
                except (OSError, ConnectionError):
                    break
                if m is None:
                    break
                self.dropped[url] += 1

    def counts(self) -> dict[str, dict[str, int]]:
        """``{url: {"relayed": n, "dropped": m}}``."""
        return {u: {"relayed": self.relayed[u], "dropped": self.dropped[u]} for u in self.urls}

    def close(self) -> None:
        """Close every output (idempotent)."""
        if self.closed:
            return
        self.closed = True
        for out in self.outputs:
            with contextlib.suppress(OSError):
                out.close()
