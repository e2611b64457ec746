"""The live view's own process (``gcs-tau fly --view``): it owns the web server, so that the flight's
process only hands data over (:mod:`gcs_tau.view.feed`) and shares its interpreter with no server.

:class:`LiveViewProcess` (in the flight's process) listens on the view's address itself (so
``--view`` fails at once, with the address and token known before the flight), starts
``python -m gcs_tau.view.process`` in its own session (the operator's Ctrl-C is the flight's: the
page keeps showing the abort), hands it the listening socket and one end of a ``SOCK_SEQPACKET``
socket pair, and writes the plan and the page's settings on its stdin. The child builds a
:class:`~gcs_tau.view.live.LiveState` and its :class:`~gcs_tau.view.server.ViewServer` on that
socket, answers ``ready``, then reads the feed every :data:`READ_PERIOD` s without waiting on it
(:func:`~gcs_tau.view.feed.decode`: from the flight's process only) and applies its events and the
newest fleet. It ends when its feed ends: the flight's
:meth:`LiveViewProcess.stop` (it replies first with the CPU s it used), the flight's process gone
(its end of the pair closed by the kernel, a crash included), or its parent changed; ``stop`` ends
it by SIGTERM, then SIGKILL, when it does not.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

from gcs_tau.core.childproc import child_environment, module_command
from gcs_tau.planning.planfile import Plan, plan_text
from gcs_tau.view.feed import LiveFeed, decode
from gcs_tau.view.live import LiveState
from gcs_tau.view.server import listen, token_for, view_url

MESSAGE_BYTES = 1 << 20
"""The largest message of the feed (socket buffers of this size on both ends; a larger snapshot is dropped)."""
READY_TIMEOUT_S = 60.0
"""Wall s the view's process may take to start (imports, the plan's layout) on a loaded machine."""
READ_PERIOD = 0.05
"""Wall s between two reads of the feed by the view's process (it never waits on the socket: a send wakes no one)."""
VIEW_NICE = 10
"""How much nicer than the flight the view's process runs."""
STOP_TIMEOUT_S = 5.0
"""Wall s the view's process may take to end once its feed ended, before SIGTERM (then as long before SIGKILL)."""


@dataclass(frozen=True)
class ViewCost:
    """What the live view cost, for the console: ``flight_cpu_s`` thread CPU s of the feed in the flight's
    process, ``sent`` and ``dropped`` snapshots, ``server_cpu_s`` the view's process's CPU s (None when it
    did not say)."""

    flight_cpu_s: float
    sent: int
    dropped: int
    server_cpu_s: float | None

    def line(self, wall_s: float) -> str:
        """One console line over ``wall_s`` wall s of flight."""
        per_s = 1e3 * self.flight_cpu_s / wall_s if wall_s > 0 else float("nan")
        server = f"; its server process {self.server_cpu_s:.2f} s CPU" if self.server_cpu_s is not None else ""
        return (f"live view: {self.sent} snapshots handed over ({self.dropped} dropped), {per_s:.3f} ms CPU per s "
                f"in the flight's process{server}")


class LiveViewProcess:
    """The live view of a flight of ``plan`` served by its own process on ``host:port`` (see the module
    docstring); ``OSError`` when it cannot listen there, ``RuntimeError`` when the process does not start.
    :attr:`feed` is the flight's observer; :meth:`stop` ends it all (idempotent)."""

    def __init__(self, plan: Plan, t_span: tuple[float, float], tracking_limit: float | None, host: str, port: int) -> None:
        listener = listen(host, port)
        self.token = token_for(host)
        host_, port_ = listener.getsockname()[:2]
        self.address: tuple[str, int] = (str(host_), int(port_))
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        for s in (mine, theirs):
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, MESSAGE_BYTES)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, MESSAGE_BYTES)
        setup = {"plan": plan_text(plan), "t_span": list(t_span), "tracking_limit": tracking_limit, "token": self.token,
                 "listen_fd": listener.fileno(), "feed_fd": theirs.fileno()}
        self.proc = subprocess.Popen(module_command("gcs_tau.view.process"), stdin=subprocess.PIPE, env=child_environment(),
                                     pass_fds=(listener.fileno(), theirs.fileno()), start_new_session=True)
        listener.close()  # the child's now (the port stays bound by its copy)
        theirs.close()
        self.started = time.monotonic()
        self._stopped: ViewCost | None = None
        try:
            assert self.proc.stdin is not None
            self.proc.stdin.write(json.dumps(setup).encode())
            self.proc.stdin.close()
            mine.settimeout(READY_TIMEOUT_S)
            if mine.recv(64) != b"ready":
                raise RuntimeError("the live view's process ended before it served")
        except (OSError, RuntimeError) as err:
            mine.close()
            self._end()
            raise RuntimeError(f"the live view's process did not start: {err}") from None
        self.feed = LiveFeed(mine, list(plan.trajectories))

    @property
    def url(self) -> str:
        """The page's address (with the token when one is needed)."""
        return view_url(*self.address, self.token)

    def stop(self) -> ViewCost:
        """End the feed and the view's process; what the view cost (the same on every call)."""
        if self._stopped is not None:
            return self._stopped
        feed = self.feed
        feed.open = False
        server_cpu: float | None = None
        try:
            feed.sock.shutdown(socket.SHUT_WR)  # the child sees the end of its feed and says its CPU time
            feed.sock.setblocking(True)
            feed.sock.settimeout(STOP_TIMEOUT_S)
            server_cpu = float(feed.sock.recv(64).decode() or "nan")
        except (OSError, ValueError):
            pass
        feed.close()
        self._end()
        self._stopped = ViewCost(feed.cpu_s, feed.sent, feed.dropped, server_cpu if server_cpu == server_cpu else None)
        return self._stopped

    def _end(self) -> None:
        for how in (None, self.proc.terminate, self.proc.kill):
            if how is not None:
                how()
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
                return
            except subprocess.TimeoutExpired:
                continue


def background() -> None:
    """Lower this process's priority by :data:`VIEW_NICE` (its threads so far, numpy's included, and those it
    starts after): on a busy machine the flight gets the cores first; the view still gets a share, where Linux's
    ``SCHED_IDLE`` (tried) could starve it to a standstill on a saturated machine."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + VIEW_NICE))


def main() -> int:
    """The view's process: see the module docstring (stdin: the setup as one JSON object)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # in its own session already; a stray Ctrl-C is the flight's too
    background()
    from gcs_tau.planning.planfile import plan_from_dict
    from gcs_tau.view.server import ViewServer

    setup = json.loads(sys.stdin.buffer.read())
    feed = socket.socket(fileno=int(setup["feed_fd"]))
    listener = socket.socket(fileno=int(setup["listen_fd"]))
    parent = os.getppid()
    live = LiveState(plan_from_dict(json.loads(setup["plan"]), "<the flight's plan>"), tuple(setup["t_span"]),
                     setup["tracking_limit"])
    server = ViewServer(live, token=setup["token"], sock=listener).start()
    feed.send(b"ready")
    feed.setblocking(False)
    try:
        while _apply(feed, live):
            if os.getppid() != parent:  # the flight's process is gone
                return 0
            time.sleep(READ_PERIOD)
        with contextlib.suppress(OSError):
            feed.setblocking(True)
            feed.send(repr(time.process_time()).encode())
        return 0
    finally:
        server.stop()


def _apply(feed: socket.socket, live: LiveState) -> bool:
    """Read every message waiting on ``feed`` and apply its events and the newest fleet to ``live``;
    False once the feed has ended."""
    newest = None
    try:
        while True:
            message = feed.recv(MESSAGE_BYTES)
            if not message:
                return False
            fleet, events = decode(message)
            for e in events:
                live.event(e.name, e.vehicle, e.mission_time, e.detail)
            newest = fleet or newest
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        if newest is not None:
            live.update(newest)


if __name__ == "__main__":
    sys.exit(main())
