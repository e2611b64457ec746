"""``gcs-tau view LOGDIR [--speed X] [--port [HOST:]PORT]``: a read-only web page replaying a flight log."""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

from gcs_tau.commands._values import real

NAME = "view"
HELP = "serve a web page replaying a flight log: top view, altitude, status, separation, events (read-only)"

DEFAULT_PORT = 8765


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logdir", type=Path, metavar="LOGDIR", help="a flight log folder (gcs-tau fly --log)")
    parser.add_argument("--speed", type=real(above=0.0, high=1000.0), default=1.0, metavar="X",
                        help="replay at X times the mission clock (default 1)")
    parser.add_argument("--start", type=real(), default=None, metavar="T",
                        help="start the replay at mission time T s (default: the log's first telemetry, before the "
                             "synchronised start)")
    parser.add_argument("--port", default=str(DEFAULT_PORT), metavar="[HOST:]PORT",
                        help=f"where to serve (default 127.0.0.1:{DEFAULT_PORT}; port 0 picks a free one); bound to an "
                             "address other than loopback the page needs the token printed on the console")


def run(args: argparse.Namespace) -> int:
    from gcs_tau.core.errors import InputError
    from gcs_tau.view.replay import LogReplay, ReplaySource
    from gcs_tau.view.server import ViewServer, parse_bind

    host, port = parse_bind(args.port)
    source = ReplaySource(LogReplay(args.logdir), args.speed, args.start)
    try:
        server = ViewServer.for_address(source, host, port)
    except OSError as err:
        raise InputError(f"--port {args.port}: cannot listen there: {err.strerror or err}") from None
    with server:
        t1 = source.replay.t_span[1]
        print(f"replaying {args.logdir} (mission time {source.t_start:.1f} to {t1:.1f} s at x{args.speed:g}); "
              f"read-only view at {server.url}", flush=True)
        if server.token:
            print(f"token: {server.token} (every request needs it; it is in the address above)", flush=True)
        print("Ctrl-C stops", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            print("stopped", flush=True)
    return 0
