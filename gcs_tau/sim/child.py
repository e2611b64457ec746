"""Entry point of the fleet process started by ``SimFleet`` (``python -m gcs_tau.sim.child``).

Protocol (one JSON object per line): stdin line 1 = ``{"config": {...}, "spawns": [...]}``;
stdout answers ``{"vehicles": [...]}`` (or ``{"error": ...}``); then each stdin line
``{"cmd": "stats"}`` is answered with one stdout line. EOF on stdin (or SIGTERM) stops the
engine, which writes its record and closes its sockets; SIGINT is ignored (see
:mod:`gcs_tau.sim.fleet`).
"""

from __future__ import annotations

import dataclasses
import json
import queue
import signal
import sys
import threading


def main() -> int:
    # Ctrl-C belongs to the GCS (it aborts the flight and then closes our stdin); we stop on EOF or SIGTERM only
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from gcs_tau.sim.engine import SimConfig, SimEngine, VehicleSpawn

    first = sys.stdin.readline()
    try:
        req = json.loads(first)
        cfg = dict(req["config"])
        cfg["wind"] = tuple(cfg.get("wind", (0.0, 0.0, 0.0)))
        engine = SimEngine([VehicleSpawn(**s) for s in req["spawns"]], SimConfig(**cfg))
    except Exception as err:  # any failure is reported to the parent
        print(json.dumps({"error": f"{type(err).__name__}: {err}"}), flush=True)
        return 2
    commands: queue.Queue[str | None] = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            commands.put(line)
        commands.put(None)

    threading.Thread(target=read_stdin, daemon=True).start()
    stopping = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stopping.set())

    def poll() -> None:
        while True:
            try:
                line = commands.get_nowait()
            except queue.Empty:
                return
            if line is None:
                stopping.set()
                return
            try:
                cmd = json.loads(line).get("cmd")
            except json.JSONDecodeError:
                cmd = None
            if cmd == "stats":
                print(json.dumps(engine.stats()), flush=True)
            elif cmd == "stop":
                stopping.set()
                print(json.dumps({"stopped": True}), flush=True)
            else:
                print(json.dumps({"error": f"unknown command {cmd!r}"}), flush=True)

    try:
        print(json.dumps({"vehicles": [dataclasses.asdict(v) for v in engine.vehicles]}), flush=True)
        engine.run(stopping.is_set, poll=poll)
    finally:
        engine.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
