"""The flight's side of the live view (``gcs-tau fly --view``): :class:`LiveFeed` hands the fleet's plain
data to the view's own process and never waits for it.

The flight loop calls :meth:`LiveFeed.status` after every run of its monitor; at most every
:data:`PUBLISH_PERIOD` wall s it copies what the loop already has into a :class:`FleetNow`
(the mission time, the phase, each vehicle's latest reported position, mode, armed state, link
age, battery and B/s, the monitor's largest tracking error since the last one and its closest
pair) as plain tuples, writes them with :mod:`marshal` (a few us) and sends them as one message on a
non-blocking socket to the view's process
(:mod:`gcs_tau.view.process`), which turns it into the page's snapshot, encodes it and answers
the page. :meth:`LiveFeed.event` sends each logged event the same way. The view's process reads
its socket every :data:`~gcs_tau.view.process.READ_PERIOD` s and never waits on it, so that a send
wakes no one (a wake-up cost the sender about 30 us of CPU here). When the view's process
is slow (its socket buffer full) a snapshot is dropped and the next one replaces it; events not
sent wait for the next send (the last :data:`~gcs_tau.view.replay.EVENTS_SHOWN`); when the
process is gone the feed stops sending. Nothing here blocks, and the flight's process runs no
thread and no server for the view: what the view costs it is :attr:`LiveFeed.cpu_s`.
"""

from __future__ import annotations

import marshal
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

from gcs_tau.view.replay import EVENTS_SHOWN

if TYPE_CHECKING:
    from gcs_tau.flight.loop import FlightLoop
    from gcs_tau.flight.monitor import Assessment
    from gcs_tau.mavlink.traffic import Traffic

PUBLISH_PERIOD = 0.1
"""Wall s between two snapshots handed over by the flight (10 Hz: the page's event stream looks at 10 Hz)."""


class VehicleNow(NamedTuple):
    """One vehicle as the flight knows it now: ``pos`` its latest reported position (m, mission frame) or
    None, ``tracking_error`` (m) the largest since the last snapshot (the last one known when the monitor has
    seen no new position since: telemetry may come slower than snapshots) or None, ``link_age`` (vehicle s),
    ``battery`` (%), ``bytes_per_s`` (B/s both ways on its link); the link's fields None without a link."""

    id: str
    pos: tuple[float, float, float] | None
    tracking_error: float | None
    mode: str | None = None
    armed: bool | None = None
    link_age: float | None = None
    battery: int | None = None
    bytes_per_s: int | None = None


class FleetNow(NamedTuple):
    """The fleet now: ``t`` the mission time (s) once the synchronised start is fixed (None before),
    ``phase`` the flight's, ``min_sep`` the monitor's closest reported pair (m, (id, id)) or None."""

    t: float | None
    phase: str
    vehicles: tuple[VehicleNow, ...]
    min_sep: tuple[float, tuple[str, str]] | None


class EventNow(NamedTuple):
    """A logged event (``mission_time`` s, None before the synchronised start; ``detail`` its plain fields)."""

    name: str
    vehicle: str | None
    mission_time: float | None
    detail: dict[str, Any]


def decode(message: bytes) -> tuple[FleetNow | None, list[EventNow]]:
    """One message of the feed (from the flight's process only): the fleet (None in an events-only message)
    and the events not sent before, oldest first."""
    fleet, events = marshal.loads(message)
    now = None
    if fleet is not None:
        t, phase, vehicles, sep = fleet
        now = FleetNow(t, phase, tuple(VehicleNow(*v) for v in vehicles), (sep[0], tuple(sep[1])) if sep else None)
    return now, [EventNow(*e) for e in events]


Plain = tuple[Any, ...]
"""A :class:`FleetNow`, :class:`VehicleNow` or :class:`EventNow` as the plain tuple of its fields (exact
built-in types only: what :mod:`marshal` writes)."""


class LiveFeed:
    """A :class:`~gcs_tau.flight.observer.FlightObserver` sending the fleet and the events on ``sock`` (one
    end of a ``SOCK_SEQPACKET`` pair, made non-blocking here) as :func:`decode` reads them; see the module
    docstring. ``clock`` (monotonic s) is injectable for tests."""

    def __init__(self, sock: socket.socket, ids: list[str], period: float = PUBLISH_PERIOD,
                 clock: Any = time.monotonic) -> None:
        sock.setblocking(False)
        self.sock, self.ids, self.period, self.clock = sock, list(ids), float(period), clock
        self._next = -math.inf
        self._errors: dict[str, float] = {}
        self._shown: dict[str, float] = {}
        self._events: deque[Plain] = deque(maxlen=EVENTS_SHOWN)
        self._lock = threading.Lock()  # events may come from another thread than the loop's
        self.open = True
        self.sent = self.dropped = 0
        self.cpu_s = 0.0
        """Thread CPU s this feed spent in the flight's process (every call of :meth:`status` and :meth:`event`,
        the two clock reads that measure it included)."""

    def status(self, loop: FlightLoop, a: Assessment) -> None:
        """After a run of the flight's monitor: keep its tracking errors; at most every ``period`` s hand
        the fleet over (returns at once otherwise)."""
        c0 = time.thread_time()
        for vid, e in a.errors.items():
            if e > self._errors.get(vid, -1.0):
                self._errors[vid] = e
        now = self.clock()
        if now >= self._next and self.open:
            self._next = now + self.period
            self._send(self._fleet(loop, a))
        self.cpu_s += time.thread_time() - c0

    def event(self, name: str, vehicle: str | None, mission_time: float | None, detail: Mapping[str, Any]) -> None:
        """A logged event: sent now, or with the next message when the view's process is behind."""
        c0 = time.thread_time()
        t = float(mission_time) if mission_time is not None else None
        self._events.append((str(name), str(vehicle) if vehicle is not None else None, t, _plain(detail)))
        if self.open:
            self._send(None)
        self.cpu_s += time.thread_time() - c0

    def close(self) -> None:
        """Stop sending and close the socket (the view's process sees the end of its feed)."""
        self.open = False
        self.sock.close()

    def _fleet(self, loop: FlightLoop, a: Assessment) -> Plain:
        s = loop.s
        speedup = s.opts.speedup
        now = time.monotonic()
        vehicles: list[Plain] = []
        for vid in self.ids:
            tel = s.telemetry.get(vid)
            latest = tel.latest if tel is not None else None
            pos = (float(latest.pos[0]), float(latest.pos[1]), float(latest.pos[2])) if latest is not None else None
            error = self._errors.pop(vid, None)
            if error is not None:
                self._shown[vid] = float(error)
            err = self._shown.get(vid)
            link = s.links.get(vid)
            if link is None:
                vehicles.append((vid, pos, err))
                continue
            st = link.state
            battery = int(st.battery_remaining) if st.battery_remaining is not None else None
            vehicles.append((vid, pos, err, str(st.mode) if st.mode is not None else None, bool(st.armed),
                             float(link.rx_age()) * speedup, battery, _link_rate(link.port.traffic, now)))
        sep = a.min_sep
        return (float(a.t) if s.clock.fixed else None, str(s.phase), tuple(vehicles),
                (float(sep[0]), (str(sep[1][0]), str(sep[1][1]))) if sep is not None else None)

    def _send(self, fleet: Plain | None) -> None:
        with self._lock:
            try:
                self.sock.send(marshal.dumps((fleet, tuple(self._events))))
            except BlockingIOError:  # the view's process is behind: drop this snapshot, keep the events
                self.dropped += fleet is not None
                return
            except ValueError:  # not marshal's types (cannot happen: every field is coerced): drop it, events and all
                self.dropped += 1
                self._events.clear()
                return
            except OSError:  # the view's process is gone (or the message too large): the flight goes on without it
                self.open = False
                return
            self.sent += fleet is not None
            self._events.clear()


def _plain(detail: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of an event the event log shows (:func:`~gcs_tau.view.replay.event_text` skips dicts and
    lists), each a built-in scalar or its text as the log line shows it."""
    return {str(k): v if v is None or type(v) in (str, int, float, bool) else format(v)
            for k, v in detail.items() if not isinstance(v, (dict, list))}


def _link_rate(traffic: Traffic, now: float) -> int:
    """B/s both ways over the last closed window of the vehicle's link (shared links: the whole link's)."""
    return round(float(traffic.up.recent(now) + traffic.down.recent(now)))
