"""pymavlink connection strings: which ones gcs-tau accepts, and who speaks first on each.

- ``udpin:HOST:PORT`` / ``udp:HOST:PORT``: the GCS listens; the vehicle must send first
  (ArduPilot SITL and PX4 SITL send their telemetry to 14550/14540 by themselves).
- ``udpout:HOST:PORT``: the GCS sends first (its 1 Hz heartbeat, sent at once on open),
  the vehicle answers to the sender's address.
- ``udpbcast:HOST:PORT``: the GCS broadcasts.
- ``tcp:HOST:PORT``: the GCS connects to a vehicle's TCP server (SITL 5760).
- ``tcpin:HOST:PORT``: the GCS accepts one vehicle's TCP connection.
- serial: ``/dev/ttyUSB0``, ``/dev/ttyACM0,57600``, ``COM3,115200`` (baud default 115200).
"""

from __future__ import annotations

import re

from gcs_tau.core.errors import InputError

_HOSTPORT = re.compile(r"^(?P<host>[A-Za-z0-9._\-]+|\[[0-9A-Fa-f:]+\]):(?P<port>\d{1,5})$")
_NET_PREFIXES = ("udpin:", "udpout:", "udpbcast:", "udp:", "tcpin:", "tcp:")
_SERIAL = re.compile(r"^(?P<dev>/dev/[^,\s]+|COM\d+)(,(?P<baud>\d+))?$", re.IGNORECASE)


def validate_connection(url: str, *, where: str = "connection") -> str:
    """Check a pymavlink connection string; return it stripped.

    Raises ``InputError`` naming ``where`` and what was expected when ``url`` is not
    one of ``udpin:``/``udpout:``/``udp:``/``udpbcast:``/``tcp:``/``tcpin:`` followed by
    ``HOST:PORT`` (port 1-65535), or a serial device ``/dev/...[,BAUD]`` / ``COMn[,BAUD]``.
    """
    text = str(url).strip()
    expected = (
        "expected udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, udpbcast:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device (/dev/ttyUSB0[,BAUD], COM3[,BAUD])"
    )
    for prefix in _NET_PREFIXES:
        if text.startswith(prefix):
            m = _HOSTPORT.match(text[len(prefix):])
            if not m:
                raise InputError(f"{where}: {text!r} is not a valid connection string: {prefix} needs HOST:PORT; {expected}")
            port = int(m.group("port"))
            if not 1 <= port <= 65535:
                raise InputError(f"{where}: {text!r}: port {port} out of range 1-65535")
            return text
    m = _SERIAL.match(text)
    if m:
        baud = m.group("baud")
        if baud is not None and int(baud) <= 0:
            raise InputError(f"{where}: {text!r}: baud rate must be positive")
        return text
    raise InputError(f"{where}: {text!r} is not a valid connection string; {expected}")
