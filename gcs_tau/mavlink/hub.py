"""One thread driving a fleet's GCS links: ``select()`` over their ports' descriptors (one per physical link), heartbeats, retries."""

from __future__ import annotations

import math
import select
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence

from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.port import LinkPort

WAITED = 0.0005
"""Wall s: a ``select()`` that returned later than this waited for its data (it arrived then)."""
SERVICE_EVERY = 0.01
"""Wall s between two sweeps of the links' service: a GCS woken for each message as it arrives (200 vehicles'
telemetry, about 2,000 a second) swept every link each time, 0.09 ms at 200 links."""
SERVICE_LONGEST = 0.1
"""Wall s the links' service (heartbeats, TIMESYNC, command retries, all due at periods of 1 s or more) may wait
at most because a pump reached its ``stop_at`` (a setpoint tick due) before getting to it."""


class LinkHub:
    """Drives a set of links from one thread: ``select()`` over their descriptors,
    read what arrived, send heartbeats, retry commands."""

    def __init__(self, links: Iterable[VehicleLink], clock: Callable[[], float] = time.monotonic) -> None:
        self.links: list[VehicleLink] = list(links)
        self.clock = clock
        self._serviced = -math.inf
        self._to_service: deque[VehicleLink] = deque()
        """The links the current service sweep has not reached yet (a sweep stops where a tick is due)."""

    def pump(self, timeout: float, stop_at: float | None = None) -> None:
        """Wait up to ``timeout`` seconds (wall) for traffic, then handle it; links not
        yet read when the monotonic time passes ``stop_at`` are left for the next call, and so is the rest of a port's
        (so that a setpoint deadline is not missed behind a burst of telemetry), and so is the links' service
        (heartbeats, TIMESYNC, retries: :meth:`VehicleLink.service`), or the rest of its sweep, unless it waited
        :data:`SERVICE_LONGEST`; the service runs at most every :data:`SERVICE_EVERY`.

        Each port read (shared by its vehicles) is told how long its data may have waited unread
        (:attr:`LinkPort.read_delay`): since the link was last found empty, when this
        ``select()`` found the data already there (the GCS was busy or not scheduled); about 0
        when ``select()`` waited for it."""
        ports: dict[int, LinkPort] = {}
        for link in self.links:
            if not link.closed:
                ports.setdefault(id(link.port), link.port)
        fds: dict[int, LinkPort] = {}
        no_fd = []
        for port in ports.values():
            fd = port.fileno()
            if fd is None:
                no_fd.append(port)
            else:
                fds[fd] = port
        if no_fd:
            timeout = min(timeout, 0.005)
        if fds:
            called = self.clock()
            try:
                ready, _, _ = select.select(list(fds), [], [], max(0.0, timeout))
            except (OSError, ValueError):
                ready = list(fds)
            returned = self.clock()
            waited = returned - called >= WAITED
            for fd, port in fds.items():
                if fd not in ready:
                    port.watched_until = returned  # nothing waiting on it: what comes next is new
            for fd in ready:
                port = fds[fd]
                # data select waited for arrived then; data found at once may have waited since we last looked
                port.read_delay = self.clock() - (returned if waited else min(port.watched_until, called))
                port.poll(stop_at)
                if not port.cut:  # read to its end: what comes next is new
                    port.watched_until = self.clock()
                if stop_at is not None and self.clock() >= stop_at:
                    break
        elif timeout > 0:
            time.sleep(timeout)
        for port in no_fd:
            port.poll()
        self._service(stop_at)

    def _service(self, stop_at: float | None) -> None:
        """The links' service (:meth:`VehicleLink.service`, its port's too: idempotent within their periods, so once
        for a shared port), a sweep over every link at most every :data:`SERVICE_EVERY`. A sweep stops once the
        monotonic time passes ``stop_at`` (a setpoint tick due) and the next call goes on from the next link, unless
        it has waited :data:`SERVICE_LONGEST`: 200 links' heartbeats and TIMESYNC requests fall due in the same sweep
        each second, ~10 ms of sends in one go, which crossed a tick's deadline."""
        now = self.clock()
        if not self._to_service:
            if now - self._serviced < SERVICE_EVERY:
                return
            self._serviced = now
            self._to_service.extend(self.links)
        urgent = now - self._serviced >= SERVICE_LONGEST
        while self._to_service:
            if stop_at is not None and not urgent and now >= stop_at:
                return  # a setpoint is due: the rest of the sweep waits for the next call
            self._to_service.popleft().service(now)
            now = self.clock()

    def wait_until(
        self, condition: Callable[[], bool], timeout: float, *, step: float = 0.02,
        on_step: Callable[[], None] | None = None,
    ) -> bool:
        """Pump until ``condition()`` is true (True) or ``timeout`` wall seconds pass (False)."""
        deadline = self.clock() + timeout
        while True:
            if condition():
                return True
            now = self.clock()
            if now >= deadline:
                return condition()
            self.pump(min(step, deadline - now))
            if on_step is not None:
                on_step()

    def wait_commands(self, commands: Sequence[PendingCommand], timeout: float = 30.0) -> bool:
        """Pump until every command is done (acknowledged or out of retries)."""
        return self.wait_until(lambda: all(c.done for c in commands), timeout)

    def close(self) -> None:
        for link in self.links:
            link.close()
