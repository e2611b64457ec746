"""``gcs-tau sim``: run a simulated ArduPilot/PX4 fleet on UDP loopback until Ctrl-C, SIGTERM or SIGHUP (exit 0).

Each vehicle is its own MAVLink 2 endpoint with its own system id; one line per vehicle
gives its id, sysid, autopilot and the connection strings to use (pymavlink and MAVSDK).
The GCS speaks first on ``udpout:`` (any packet registers it); with ``--out-base-port``
the vehicles also speak first to ``127.0.0.1:Q+i`` for a GCS listening with ``udpin:``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs_tau.sim import VehicleSpawn

NAME = "sim"
HELP = "run a simulated fleet of ArduPilot/PX4 vehicles (MAVLink 2 over UDP loopback)"


MAX_SPEEDUP = 100.0
"""The fastest the simulated fleet runs (sim time / wall time)."""
MAX_LATENCY_MS = 10_000.0
"""The longest simulated one-way latency."""
MIN_RADIO_BAUD = 1200
MAX_RADIO_BAUD = 2_000_000
"""The serial bauds a simulated radio may have (SiK's lowest 1200 to a fast router's 2 Mbaud)."""
MAX_RADIO_BUFFER = 1_000_000
"""The largest buffer (bytes) a simulated radio's end may have."""


def add_radio_arguments(add: Callable[..., Any], prefix: str = "--") -> None:
    """The radio and calibration options (``--radio BAUD`` ... for ``gcs-tau sim``; with ``prefix``
    ``--sim-`` the same options of ``fly --sim``), None when not given (:func:`radio_options`)."""
    from gcs_tau.commands._values import integer, real
    from gcs_tau.sim.radio import DEFAULT_BAUD, DEFAULT_BUFFER, MIN_BUFFER

    add(f"{prefix}radio", type=integer(MIN_RADIO_BAUD, MAX_RADIO_BAUD), default=None, metavar="BAUD",
        help=f"a half-duplex telemetry radio of this serial baud between the GCS and the fleet (SiK default {DEFAULT_BAUD}): "
             "BAUD/10 B/s both ways together, one radio for the fleet with the shared port, else one per vehicle")
    add(f"{prefix}radio-buffer", type=integer(MIN_BUFFER, MAX_RADIO_BUFFER), default=None, metavar="BYTES",
        help=f"bytes each end of the radio queues before it drops packets (default {DEFAULT_BUFFER}, a SiK radio's serial buffer)")
    add(f"{prefix}radio-latency", type=real(0.0, MAX_LATENCY_MS), default=None, metavar="MS",
        help="ms the radio adds to every packet after its airtime (vehicle time; default 0)")
    add(f"{prefix}radio-loss", type=real(0.0, below=1.0), default=None, metavar="FRACTION",
        help="fraction of the packets on the radio's air that are lost (default 0)")
    add(f"{prefix}calibrated", action="store_true", default=None,
        help="each personality as the real stack was measured: ArduCopter 4.6 SITL / PX4 1.15 SIH boot sequence, "
             "estimate wander, setpoint lag, drag, takeoff delay (docs/simulator.md)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gcs_tau.commands._values import PORT, SEED, integer, real

    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--vehicles", type=integer(1, 250), metavar="N", help="N vehicles in a row at the default location (1-250)")
    src.add_argument("--plan", metavar="PLAN.json", help="one vehicle per plan vehicle, on the ground below its start")
    parser.add_argument("--autopilot", default="ardupilot", help="ardupilot | px4 | ID=AP,ID=AP,... (default ardupilot)")
    parser.add_argument("--base-port", type=integer(0, 65535), default=0, metavar="P", help="vehicle i binds port P+i (default: free ports)")
    parser.add_argument("--out-base-port", type=PORT, default=None, metavar="Q",
                        help="vehicle i also sends to 127.0.0.1:Q+i (for a GCS using udpin)")
    parser.add_argument("--shared-port", action="store_true",
                        help="every vehicle on one UDP port (P, else a free one; sending to Q), distinct sysids: a WiFi swarm on one link")
    parser.add_argument("--speedup", type=real(above=0.0, high=MAX_SPEEDUP), default=1.0, metavar="S",
                        help=f"sim time runs S x wall time (at most {MAX_SPEEDUP:g})")
    parser.add_argument("--loss", type=real(0.0, below=1.0), default=0.0, metavar="FRACTION", help="packet loss, both directions")
    parser.add_argument("--latency", type=real(0.0, MAX_LATENCY_MS), default=0.0, metavar="MS", help="one-way latency (wall ms)")
    parser.add_argument("--seed", type=SEED, default=0, help="seed of loss, noise and gusts")
    parser.add_argument("--signing-key", default=None, metavar="KEY", help="MAVLink 2 signing passphrase (at least 8 characters)")
    parser.add_argument("--record", default=None, metavar="DIR", help="write each vehicle's true state to DIR/<id>.csv")
    parser.add_argument("--wind", type=real(-100.0, 100.0), nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                        help="mean wind, m/s NED")
    parser.add_argument("--gusts", type=real(0.0, 100.0), default=0.0, metavar="SIGMA", help="gust standard deviation, m/s")
    parser.add_argument("--noise", type=real(0.0, 100.0), default=0.0, metavar="SIGMA", help="position noise, m")
    parser.add_argument("--refuse-arm", default="", metavar="IDS", help="comma-separated vehicle ids that refuse to arm")
    parser.add_argument("--drop-link", default=[], action="append", metavar="ID=T",
                        help="vehicle ID drops off the link at sim time T s (repeatable)")
    parser.add_argument("--duration", type=real(above=0.0), default=None, metavar="T", help="stop after T sim seconds")
    add_radio_arguments(parser.add_argument)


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
    import math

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
            drops[vid] = math.nan
        if not (math.isfinite(drops[vid]) and drops[vid] >= 0.0):
            raise InputError(f"--drop-link: expected ID=SECONDS (a finite time >= 0), got {item!r}")
    for vid in refuse | set(drops):
        if vid not in names:
            raise InputError(f"no vehicle {vid!r}; vehicles: {', '.join(sorted(names))}")
    return [dataclasses.replace(s, refuse_arm=s.name in refuse, drop_link_at=drops.get(s.name)) for s in spawns]


def run(args: argparse.Namespace) -> int:
    import threading

    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import check_output_dir
    from gcs_tau.flight.interrupt import operator_signals
    from gcs_tau.mavlink.signing import signing_key_bytes
    from gcs_tau.sim import SimConfig, SimEngine

    if args.signing_key is not None:
        signing_key_bytes(args.signing_key)  # an empty or too weak passphrase is refused, not flown unsigned
    if args.record is not None:
        check_output_dir(args.record, "--record")
    radio = radio_options(args)
    spawns = build_spawns(args)
    last_port = max(args.base_port, args.out_base_port or 0) + (0 if args.shared_port else len(spawns) - 1)
    if (args.base_port or args.out_base_port) and last_port > 65535:
        raise InputError(f"--base-port/--out-base-port: {len(spawns)} vehicles need ports up to {last_port}, beyond 65535")
    try:
        cfg = SimConfig(speedup=args.speedup, loss=args.loss, latency_ms=args.latency, seed=args.seed,
                        signing_key=args.signing_key, record_dir=args.record, base_port=args.base_port,
                        out_base_port=args.out_base_port, wind=tuple(args.wind), gust_sigma=args.gusts,
                        pos_noise=args.noise, shared_port=args.shared_port, **radio)
    except ValueError as err:
        raise InputError(str(err)) from None
    try:
        engine = SimEngine(spawns, cfg)
    except ValueError as err:
        raise InputError(str(err)) from None
    except (OSError, OverflowError) as err:
        raise InputError(f"--base-port {args.base_port}: cannot bind ({err})") from None
    stop = threading.Event()
    # Ctrl-C, SIGTERM, SIGHUP (SIGINT even when inherited ignored) end the run loop: sockets closed, record written
    with operator_signals(lambda _signum: stop.set()):
        try:
            for v in engine.vehicles:
                print(f"{v.name} sysid={v.sysid} {v.autopilot} {v.connection} {v.mavsdk_url}", flush=True)
            shared = " on one shared port (one connection, tell them apart by sysid)" if cfg.shared_port else ""
            print(f"# {len(spawns)} vehicle(s){shared}, speedup {cfg.speedup:g}{', calibrated' if cfg.calibrated else ''}; "
                  "the GCS speaks first on udpout (send a HEARTBEAT); Ctrl-C, SIGTERM or SIGHUP stops", file=sys.stderr, flush=True)
            if cfg.radio_baud is not None:
                print(f"# {radio_line(cfg, len(engine.radios))}", file=sys.stderr, flush=True)
            with contextlib.suppress(KeyboardInterrupt):
                engine.run(stop.is_set, duration=args.duration)
        finally:
            try:
                from gcs_tau.sim.radio import figures_line

                for url, fig in engine.radio_stats().items():
                    print(f"# radio {url}: {figures_line(fig)}", file=sys.stderr, flush=True)
            finally:
                engine.close()
    return 0


def radio_options(args: argparse.Namespace, prefix: str = "") -> dict[str, Any]:
    """``--radio --radio-buffer --radio-latency --radio-loss --calibrated`` (``prefix`` ``sim_``: the
    ``fly --sim-...`` ones) as :class:`gcs_tau.sim.SimConfig` keywords; ``InputError`` for a radio option
    without ``--radio`` (there would be no radio to apply it to)."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.sim.radio import DEFAULT_BUFFER

    def get(name: str) -> Any:
        return getattr(args, prefix + name, None)

    flag = "--" + prefix.replace("_", "-")
    if get("radio") is None:
        given = [f"{flag}radio-{k}" for k in ("buffer", "latency", "loss") if get(f"radio_{k}") is not None]
        if given:
            raise InputError(f"{', '.join(given)}: only with {flag}radio BAUD (there is no radio without it)")
    buffer, latency, loss = get("radio_buffer"), get("radio_latency"), get("radio_loss")
    return {"calibrated": bool(get("calibrated")), "radio_baud": get("radio"),
            "radio_buffer": DEFAULT_BUFFER if buffer is None else buffer,
            "radio_latency_ms": 0.0 if latency is None else latency, "radio_loss": 0.0 if loss is None else loss}


def radio_line(cfg: Any, count: int) -> str:
    """What the radio of ``cfg`` (a :class:`gcs_tau.sim.SimConfig`) is, in one line."""
    which = "one radio for the fleet" if cfg.shared_port else f"one radio per vehicle ({count})"
    return (f"{which}: {cfg.radio_baud} baud = {cfg.radio_baud / 10:g} B/s both ways together, half duplex, "
            f"{cfg.radio_buffer}-byte buffer each end, latency {cfg.radio_latency_ms:g} ms, loss {cfg.radio_loss:g}"
            + (f" (at speedup {cfg.speedup:g} it runs {cfg.speedup:g}x faster, as the fleet's clock)" if cfg.speedup != 1 else ""))
