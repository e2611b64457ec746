"""The live view's child process (``python -m gcs_tau.view.child FD``, started by :class:`~gcs_tau.view.feed.LiveFeed`).

Serves the page on the listening socket ``FD`` inherited from the flight's process, at nice
+:data:`~gcs_tau.view.feed.CHILD_NICE`, with :class:`~gcs_tau.view.live.LiveState` fed by the
messages on standard input (the first ``("init", plan, t_span, tracking_limit, token)``, then
``("frame", LiveFrame)`` and ``("event", name, vehicle, mission_time, detail)``); ends when its
standard input ends (the flight is over, or its process is gone). Ctrl-C is the flight's, not its.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys

from gcs_tau.view.feed import CHILD_NICE, read_message
from gcs_tau.view.live import LiveState
from gcs_tau.view.server import ViewServer


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError):
        os.nice(CHILD_NICE)
    sock = socket.socket(fileno=int(argv[0]))
    src = sys.stdin.buffer
    init = read_message(src)
    if init is None or init[0] != "init":
        return 1
    _, plan, t_span, tracking_limit, token = init
    live = LiveState(plan, t_span, tracking_limit)
    with ViewServer(live, token=token, sock=sock):
        while (msg := read_message(src)) is not None:
            if msg[0] == "frame":
                live.update(msg[1])
            elif msg[0] == "event":
                live.event(*msg[1:])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
