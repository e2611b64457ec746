"""The fleet view's push of the fleet to the page: one long-lived ``text/event-stream`` answer (server-sent events).

:func:`stream` answers ``GET /events`` in the server's handler thread for that page: every
:data:`STREAM_PERIOD` s it asks the source for its snapshot, and when the snapshot's JSON differs from
the last one sent it writes it as one event (``data: JSON``). The page never polls: the browser's
``EventSource`` keeps the answer open and reconnects on its own (after :data:`RETRY_MS` ms) when it
breaks. A browser that is behind gets the latest snapshot, never a backlog: the socket's send buffer is
kept small (:data:`SEND_BUFFER` bytes) and an event is written only when the socket is writable now
(the snapshot of that tick is skipped otherwise; the next one is the newest). When nothing changes
(a replay held at its end) nothing is sent but a comment line every :data:`KEEPALIVE_S` s, which
also finds a page that went away. The stream ends when the server stops or the page goes.
"""

from __future__ import annotations

import json
import select
import socket
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler
from typing import Any

STREAM_PERIOD = 0.1
"""Wall s between two looks at the source (10 Hz: the flight hands a snapshot over every 0.1 s)."""
RETRY_MS = 1000
"""ms the browser waits before it reconnects a broken stream (sent as the stream's ``retry:`` field)."""
KEEPALIVE_S = 10.0
"""Wall s of silence after which a comment line is sent (it finds a page that went away)."""
SEND_BUFFER = 32 * 1024
"""Bytes of the stream's socket send buffer (Linux doubles it): a few snapshots of 3-6 KB, so that a
browser behind finds the newest snapshot next, not a queue of old ones."""


def event_bytes(snapshot: dict[str, Any]) -> bytes:
    """One server-sent event carrying ``snapshot`` as JSON (on one ``data:`` line: JSON has no raw newline)."""
    return b"data: " + json.dumps(snapshot, allow_nan=False, separators=(",", ":")).encode() + b"\n\n"


def _writable(sock: socket.socket) -> bool:
    return bool(select.select([], [sock], [], 0)[1])


def stream(h: BaseHTTPRequestHandler, snapshot: Callable[[], dict[str, Any]], stopping: threading.Event,
           period: float | None = None) -> None:
    """Answer ``h`` with the event stream of ``snapshot()`` (see the module docstring) until ``stopping`` is set
    or the page goes away; ``period`` wall s between two looks at the source (:data:`STREAM_PERIOD` when None)."""
    period = STREAM_PERIOD if period is None else period
    sock = h.connection
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
    h.send_response(200)
    h.send_header("Content-Type", "text/event-stream; charset=utf-8")
    h.send_header("Cache-Control", "no-store")
    h.send_header("X-Content-Type-Options", "nosniff")
    h.end_headers()
    h.wfile.write(f"retry: {RETRY_MS}\n\n".encode())
    last, wrote = b"", time.monotonic()
    while not stopping.is_set():
        event = event_bytes(snapshot())
        if event != last:
            if _writable(sock):  # else the page is behind: skip this one, the next look sends the newest
                h.wfile.write(event)
                last, wrote = event, time.monotonic()
        elif time.monotonic() - wrote >= KEEPALIVE_S:
            h.wfile.write(b":\n\n")
            wrote = time.monotonic()
        stopping.wait(period)
