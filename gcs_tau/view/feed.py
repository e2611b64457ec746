"""The live view's feed (``gcs-tau fly --view``): the flight's observer, and the child process that serves the page.

None of the view runs in the flight's process but :meth:`LiveFeed.status` (a
:class:`~gcs_tau.flight.observer.FlightObserver`) and :meth:`LiveFeed.event`: at most every
:data:`PUBLISH_PERIOD` s the feed takes a :class:`~gcs_tau.view.live.LiveFrame` of what the loop
already has (:func:`collect`) and writes it, pickled, to the pipe of the view's child process
(``python -m gcs_tau.view.child``, at nice +:data:`CHILD_NICE`). It never blocks: the pipe is
non-blocking, a frame that finds the last one still unread is dropped (the next one replaces it),
events wait in a bounded buffer. The child builds the page's snapshot
(:class:`~gcs_tau.view.live.LiveState`), encodes its JSON and answers the page's HTTP
(:mod:`gcs_tau.view.server`) on the listening socket this process bound (so an address it
cannot listen on is refused before the flight), and ends when the pipe closes. The flight's
thread so never encodes JSON or answers a request, and the GIL is never held by the view
(docs/benchmarks.md: "What an open live page costs the stream").
"""

from __future__ import annotations

import contextlib
import os
import pickle
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from typing import IO, TYPE_CHECKING, Any

from gcs_tau.planning.planfile import Plan
from gcs_tau.view.live import LiveFrame, VehicleReport
from gcs_tau.view.server import page_url, token_for

if TYPE_CHECKING:
    from gcs_tau.flight.loop import FlightLoop
    from gcs_tau.flight.monitor import Assessment
    from gcs_tau.mavlink.traffic import Traffic

PUBLISH_PERIOD = 0.1
"""Wall s between two frames sent by the flight loop (10 Hz: the page polls at 10 Hz)."""
CHILD_NICE = 10
"""The view's child process runs at this niceness: it yields the CPU to the flight."""
MAX_PENDING = 1 << 20
"""Bytes of events the feed keeps for a child that does not read; past them it stops feeding."""
HEADER = struct.Struct(">I")
"""Each message on the pipe: its length (4 bytes, big-endian), then the pickle."""


def write_message(out: IO[bytes], msg: tuple[Any, ...]) -> None:
    """One message, blocking (the first, before the flight)."""
    body = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    out.write(HEADER.pack(len(body)) + body)
    out.flush()


def read_message(src: IO[bytes]) -> tuple[Any, ...] | None:
    """The next message from the pipe, or None at its end."""
    head = src.read(HEADER.size)
    if len(head) < HEADER.size:
        return None
    body = src.read(HEADER.unpack(head)[0])
    return tuple(pickle.loads(body)) if body else None


def _link_rate(traffic: Traffic) -> int:
    """B/s both ways over the last closed window of the vehicle's link (shared links: the whole link's)."""
    now = time.monotonic()
    return round(traffic.up.recent(now) + traffic.down.recent(now))


def collect(loop: FlightLoop, a: Assessment, ids: list[str], errors: Mapping[str, float]) -> LiveFrame:
    """The :class:`~gcs_tau.view.live.LiveFrame` of the loop now (``errors``: each vehicle's largest
    tracking error since the last frame, m): plain numbers the loop already has, nothing computed."""
    s = loop.s
    vehicles = []
    for vid in ids:
        tel = s.telemetry.get(vid)
        latest = tel.latest if tel is not None else None
        pos = tuple(latest.pos.tolist()) if latest is not None else None
        link = s.links.get(vid)
        if link is None:
            vehicles.append(VehicleReport(pos, tracking_error=errors.get(vid)))
            continue
        st = link.state
        vehicles.append(VehicleReport(pos, st.mode, bool(st.armed), link.rx_age() * s.opts.speedup, st.battery_remaining,
                                      _link_rate(link.port.traffic), errors.get(vid)))
    sep = a.min_sep
    return LiveFrame(float(a.t) if s.clock.fixed else None, str(s.phase), tuple(vehicles),
                     (float(sep[0]), sep[1][0], sep[1][1]) if sep is not None else None)


class LiveFeed:
    """The live view of a flight of ``plan``: listens on ``host:port`` (port 0: a free one; ``OSError``
    when it cannot), starts the child that serves it, and feeds it (see the module docstring).

    ``t_span`` the mission times the altitude strip shows (s), ``tracking_limit`` (m) the abort
    limit the page marks; ``clock`` (monotonic s) is injectable for tests. :meth:`stop` (or the
    context manager) closes the pipe and waits for the child."""

    def __init__(self, plan: Plan, t_span: tuple[float, float], tracking_limit: float | None, host: str, port: int,
                 *, period: float = PUBLISH_PERIOD, clock: Callable[[], float] = time.monotonic) -> None:
        self.ids = list(plan.trajectories)
        self.period, self.clock = float(period), clock
        self.token = token_for(host)
        self.dropped = 0
        self._next = -float("inf")
        self._errors: dict[str, float] = {}
        self._out = bytearray()
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.create_server((host, port), family=family)
        try:
            bound = sock.getsockname()
            self.url = page_url(str(bound[0]), int(bound[1]), self.token)
            self.child = subprocess.Popen([sys.executable, "-m", "gcs_tau.view.child", str(sock.fileno())],
                                          stdin=subprocess.PIPE, pass_fds=(sock.fileno(),))
        finally:
            sock.close()  # the child has its own copy
        assert self.child.stdin is not None
        self._pipe: IO[bytes] | None = self.child.stdin
        write_message(self._pipe, ("init", plan, t_span, tracking_limit, self.token))
        os.set_blocking(self._pipe.fileno(), False)

    # ------------------------------------------------------------------ the flight's side (its thread)

    def status(self, loop: FlightLoop, a: Assessment) -> None:
        """After a run of the flight's monitor: keep its tracking errors; at most every ``period`` s send
        a frame (returns at once otherwise)."""
        for vid, e in a.errors.items():
            self._errors[vid] = max(e, self._errors.get(vid, 0.0))
        if self._out:
            self._flush()
        now = self.clock()
        if now < self._next:
            return
        self._next = now + self.period
        frame = collect(loop, a, self.ids, self._errors)
        self._errors = {}
        self.send(("frame", frame), droppable=True)

    def event(self, name: str, vehicle: str | None, mission_time: float | None, detail: Mapping[str, Any]) -> None:
        """A logged event, passed on (its plain details)."""
        plain = {k: v for k, v in detail.items() if isinstance(v, (str, int, float, bool)) or v is None}
        self.send(("event", name, vehicle, mission_time, plain), droppable=False)

    def send(self, msg: tuple[Any, ...], droppable: bool) -> None:
        """Queue ``msg`` for the child and write what the pipe takes now; a ``droppable`` one is dropped
        while anything else still waits."""
        if self._pipe is None:
            return
        if droppable and self._out:
            self.dropped += 1
            return
        body = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        self._out += HEADER.pack(len(body)) + body
        if len(self._out) > MAX_PENDING:
            self._close()  # the child reads nothing: the view is gone, the flight goes on
            return
        self._flush()

    def _flush(self) -> None:
        assert self._pipe is not None
        try:
            n = os.write(self._pipe.fileno(), self._out)
        except BlockingIOError:
            return
        except OSError:  # the child ended: the view is gone, the flight goes on
            self._close()
            return
        del self._out[:n]

    # ------------------------------------------------------------------ lifetime

    def _close(self) -> None:
        self._out.clear()
        if self._pipe is not None:
            with contextlib.suppress(OSError):
                self._pipe.close()
            self._pipe = None

    def stop(self) -> None:
        """End the view: close the pipe (the child stops serving and exits) and wait for it (killed after 5 s)."""
        if self._pipe is not None:
            os.set_blocking(self._pipe.fileno(), True)
            if self._out:
                self._flush()
        self._close()
        try:
            self.child.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.child.kill()
            self.child.wait(timeout=5.0)

    def __enter__(self) -> LiveFeed:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
