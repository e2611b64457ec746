"""``gcs-tau sim``: run a simulated ArduPilot/PX4 fleet on UDP loopback until Ctrl-C.

Each vehicle is its own MAVLink 2 endpoint with its own system id; one line per vehicle
gives its id, sysid, autopilot and the connection strings to use (pymavlink and MAVSDK).
The GCS speaks first on ``udpout:`` (any packet registers it); with ``--out-base-port``
the vehicles also speak first to ``127.0.0.1:Q+i`` for a GCS listening with ``udpin:``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs_tau.sim import VehicleSpawn

NAME = "sim"
HELP = "run a simulated fleet of ArduPilot/PX4 vehicles (MAVLink 2 over UDP loopback)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--vehicles", type=int, metavar="N", help="N vehicles in a row at the default location")
    src.add_argument("--plan", metavar="PLAN.json", help="one vehicle per plan vehicle, on the ground below its start")
    parser.add_argument("--autopilot", default="ardupilot", help="ardupilot | px4 | ID=AP,ID=AP,... (default ardupilot)")
    parser.add_argument("--base-port", type=int, default=0, metavar="P", help="vehicle i binds port P+i (default: free ports)")
    parser.add_argument("--out-base-port", type=int, default=None, metavar="Q",
                        help="vehicle i also sends to 127.0.0.1:Q+i (for a GCS using udpin)")
    parser.add_argument("--speedup", type=float, default=1.0, metavar="S", help="sim time runs S x wall time")
    parser.add_argument("--loss", type=float, default=0.0, metavar="FRACTION", help="packet loss, both directions")
    parser.add_argument("--latency", type=float, default=0.0, metavar="MS", help="one-way latency (wall ms)")
    parser.add_argument("--seed", type=int, default=0, help="seed of loss, noise and gusts")
    parser.add_argument("--signing-key", default=None, metavar="KEY", help="MAVLink 2 signing passphrase")
    parser.add_argument("--record", default=None, metavar="DIR", help="write each vehicle's true state to DIR/<id>.csv")
    parser.add_argument("--wind", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                        help="mean wind, m/s NED")
    parser.add_argument("--gusts", type=float, default=0.0, metavar="SIGMA", help="gust standard deviation, m/s")
    parser.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="position noise, m")
    parser.add_argument("--refuse-arm", default="", metavar="IDS", help="comma-separated vehicle ids that refuse to arm")
    parser.add_argument("--drop-link", default=[], action="append", metavar="ID=T",
                        help="vehicle ID drops off the link at sim time T s (repeatable)")
    parser.add_argument("--duration", type=float, default=None, metavar="T", help="stop after T sim seconds")


def _autopilots(text: str) -> str | dict[str, str]:
    from gcs_tau.core.errors import InputError

    if "=" not in text:
        if text not in ("ardupilot", "px4"):
            raise InputError(f"--autopilot: expected ardupilot, px4 or ID=AP,..., got {text!r}")
        return text
    out = {}
    for part in text.split(","):
        vid, _, ap = part.partition("=")
        if ap not in ("ardupilot", "px4"):
            raise InputError(f"--autopilot: {part!r}: expected ID=ardupilot or ID=px4")
        out[vid.strip()] = ap
    return out


def build_spawns(args: argparse.Namespace) -> list[VehicleSpawn]:
    """The spawn list of the command line (applies --refuse-arm and --drop-link)."""
    import dataclasses

    from gcs_tau.core.errors import InputError
    from gcs_tau.sim import default_spawns, spawns_for_plan

    aps = _autopilots(args.autopilot)
    if args.plan:
        from gcs_tau.planning.planfile import load_plan

        spawns = spawns_for_plan(load_plan(args.plan), aps)
    else:
        if isinstance(aps, dict):
            raise InputError("--autopilot ID=AP needs --plan; use ardupilot or px4 with --vehicles")
        spawns = default_spawns(args.vehicles, aps)
    names = {s.name for s in spawns}
    refuse = {x.strip() for x in args.refuse_arm.split(",") if x.strip()}
    drops: dict[str, float] = {}
    for item in args.drop_link:
        vid, _, t = item.partition("=")
        try:
            drops[vid] = float(t)
        except ValueError:
            raise InputError(f"--drop-link: expected ID=SECONDS, got {item!r}") from None
    for vid in refuse | set(drops):
        if vid not in names:
            raise InputError(f"no vehicle {vid!r}; vehicles: {', '.join(sorted(names))}")
    return [dataclasses.replace(s, refuse_arm=s.name in refuse, drop_link_at=drops.get(s.name)) for s in spawns]


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from gcs_tau.core.errors import InputError
    from gcs_tau.sim import SimConfig, SimEngine

    spawns = build_spawns(args)
    try:
        cfg = SimConfig(speedup=args.speedup, loss=args.loss, latency_ms=args.latency, seed=args.seed,
                        signing_key=args.signing_key, record_dir=args.record, base_port=args.base_port,
                        out_base_port=args.out_base_port, wind=tuple(args.wind), gust_sigma=args.gusts,
                        pos_noise=args.noise)
    except ValueError as err:
        raise InputError(str(err)) from None
    try:
        engine = SimEngine(spawns, cfg)
    except OSError as err:
        raise InputError(f"--base-port {args.base_port}: cannot bind ({err})") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        for v in engine.vehicles:
            print(f"{v.name} sysid={v.sysid} {v.autopilot} {v.connection} {v.mavsdk_url}", flush=True)
        print(f"# {len(spawns)} vehicle(s), speedup {cfg.speedup:g}; the GCS speaks first on udpout "
              "(send a HEARTBEAT); Ctrl-C stops", file=sys.stderr, flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            engine.run(stop.is_set, duration=args.duration)
    finally:
        engine.close()
    return 0
