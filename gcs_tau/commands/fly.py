"""``gcs-tau fly MISSION.yaml|PLAN.json (--connect ID=URL ... | --fleet FLEET.yaml | --sim)``.

A mission is planned first (the same options as ``gcs-tau plan``); a plan file is
flown as it is. Nothing flies unless the plan verifies and was not edited. The flight
log goes to ``--log DIR`` (default ``flights/<mission>-<UTC time>``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs_tau.commands._signals import interruptible

if TYPE_CHECKING:
    from gcs_tau.flight.flight import FlightResult
    from gcs_tau.flight.options import FlyOptions
    from gcs_tau.mavlink.modes import Autopilot
    from gcs_tau.planning.planfile import Plan
    from gcs_tau.planning.verify import Verdict
    from gcs_tau.view.feed import LiveFeed
    from gcs_tau.view.process import LiveViewProcess

NAME = "fly"
HELP = "fly a mission or plan with a fleet over MAVLink (--connect, --fleet or the simulated fleet --sim)"

SIM_DEFAULT_SPEEDUP = 5.0
"""--speedup for --sim when not given: the README's 5-UAV flight (about a minute of
vehicle time) then takes about 15 s."""


def add_connection_arguments(p: argparse.ArgumentParser) -> None:
    """The vehicle-connection and flight options shared by ``fly`` and ``replay``."""
    from gcs_tau.commands._values import SEED, real
    from gcs_tau.commands.sim import MAX_LATENCY_MS, MAX_SPEEDUP, add_radio_arguments
    from gcs_tau.flight.options import ABORT_ACTIONS, END_ACTIONS, MAX_WAIT_READY_S
    from gcs_tau.flight.rate import LADDER_HZ
    from gcs_tau.flight.setpoints import MAX_RATE_HZ, MIN_RATE_HZ

    g = p.add_argument_group("vehicles (exactly one of)")
    g.add_argument("--connect", action="append", metavar="ID=URL",
                   help="connection of one plan vehicle, pymavlink style (udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600); repeat per vehicle")
    g.add_argument("--fleet", metavar="FLEET.yaml", help="fleet file: vehicle id -> connection (and optional autopilot, sysid, baud)")
    g.add_argument("--sim", action="store_true", help="start the built-in simulated fleet (one vehicle below each plan start) and fly against it")
    f = p.add_argument_group("flight")
    f.add_argument("--rate", type=real(MIN_RATE_HZ, MAX_RATE_HZ), default=None, metavar="HZ",
                   help=f"setpoint rate, {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz (default: chosen from the plan, the lowest of "
                        f"{', '.join(f'{r:g}' for r in LADDER_HZ)} Hz at which each autopilot stays within 20 %% of the tracking "
                        "tolerance between setpoints; printed before the flight)")
    f.add_argument("--autopilot", action="append", metavar="[ID=]ardupilot|px4",
                   help="autopilot of vehicles whose HEARTBEAT does not tell; with --sim, the simulated personality (default ardupilot); repeatable")
    f.add_argument("--drag-feed-forward", action="append", metavar="[ID=]PER_S",
                   help="feed an airframe's linear drag per unit mass (1/s) forward in its acceleration setpoints "
                        "(PX4 SIH: printed by gcs-tau tune --profile px4-sih); default none; repeatable")
    f.add_argument("--abort", dest="abort_action", choices=ABORT_ACTIONS, default=None, help="what every vehicle does on abort (default hold)")
    f.add_argument("--end", dest="end_action", choices=END_ACTIONS, default=None, help="what every vehicle does after arriving (default hold)")
    f.add_argument("--signing-key", metavar="PASSPHRASE", help="MAVLink 2 signing passphrase, at least 8 characters (SHA-256, as MAVProxy/QGC); every link signed, unsigned vehicles refused")
    f.add_argument("--signing-key-file", metavar="PATH", help="read the signing passphrase from a file (first line) instead of the command line")
    f.add_argument("--log", metavar="DIR", help="flight log folder (default flights/<mission>-<UTC time>)")
    f.add_argument("--yes", "-y", action="store_true", help="do not ask for confirmation before arming")
    f.add_argument("--speedup", type=real(above=0.0, high=MAX_SPEEDUP), default=None, metavar="S",
                   help=f"--sim only: run the simulated vehicles and the mission clock S times faster than real time (default {SIM_DEFAULT_SPEEDUP:g})")
    f.add_argument("--min-battery", type=real(0.0, 100.0), default=None, metavar="PCT", help="pre-flight battery minimum in percent (default 30; 0 disables)")
    f.add_argument("--start-tolerance", type=real(above=0.0), default=None, metavar="M", help="max horizontal distance from the plan start before takeoff (default 2 m)")
    f.add_argument("--link-timeout", type=real(above=0.0), default=None, metavar="S", help="abort when a vehicle is silent this long (default 2 s)")
    f.add_argument("--max-tracking-error", type=real(above=0.0), default=None, metavar="M",
                   help="abort above this tracking error (default: the mission's tracking_tolerance, the margin its plan keeps)")
    f.add_argument("--climb-timeout", type=real(above=0.0), default=None, metavar="S",
                   help="abort when arming, the climb and the hold at the starts take longer (default 90 s)")
    f.add_argument("--start-delay", type=real(0.0), default=None, metavar="S",
                   help="hold at the starts this long once every vehicle holds, then start the mission (default 3 s)")
    f.add_argument("--yaw", default=None, metavar="hold|track|DEG", help="heading during the flight: hold (default), track, or degrees from north")
    f.add_argument("--link-capacity", action="append", metavar="[LINK=]B/S",
                   help="bytes per second a link carries, both directions together (every link, or the link of connection LINK); "
                        "default: a serial link's baud / 10, else unlimited. A flight needing more than 80 %% is refused")
    f.add_argument("--playback", choices=("stream", "onboard"), default=None,
                   help="how the plan reaches every vehicle: stream setpoints (default), or onboard: upload it to ArduPilot's "
                        "Lua player over MAVLink FTP (needs SCR_ENABLE 1; PX4 stays streamed); default: each vehicle's playback: in the fleet file")
    f.add_argument("--on-link-loss", choices=("continue", "hold", "land"), default=None,
                   help="--playback onboard: what a player that hears no ground station for 3 s (or --link-timeout) does: "
                        "continue its certified plan to the end (default), hold, or land; the ground station does not abort the fleet for it")
    f.add_argument("--forward", action="append", metavar="URL",
                   help="relay every vehicle's MAVLink to URL (pymavlink style, e.g. udpout:127.0.0.1:14550 for QGroundControl), "
                        "like mavproxy.py --out but one way: what the tools send is dropped; repeatable")
    f.add_argument("--wait-ready", type=real(0.0, MAX_WAIT_READY_S), default=None, metavar="S",
                   help="wait up to S seconds for every vehicle to be ready (GPS fix, EKF origin and home, position estimate, "
                        "armable) before the pre-flight checks (default 120; 0: check at once)")
    f.add_argument("--view", metavar="[HOST:]PORT", default=None,
                   help="serve a read-only live page of the flight there (the page of gcs-tau view; HOST default 127.0.0.1, "
                        "port 0 picks a free one); bound to an address other than loopback it needs the token printed on the console")
    s = p.add_argument_group("simulated fleet (--sim)")
    s.add_argument("--sim-loss", type=real(0.0, below=1.0), default=None, metavar="FRACTION", help="packet loss of the simulated links (default 0)")
    s.add_argument("--sim-latency", type=real(0.0, MAX_LATENCY_MS), default=None, metavar="MS", help="one-way latency of the simulated links (default 0)")
    s.add_argument("--sim-seed", type=SEED, default=None, metavar="N", help="seed of the simulated fleet (default 0)")
    s.add_argument("--sim-shared-port", action="store_true", default=None,
                   help="every simulated vehicle on one UDP port (distinct sysids, as a WiFi swarm): the flight shares one link")
    add_radio_arguments(s.add_argument, "--sim-")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="MISSION.yaml|PLAN.json", help="a mission (planned first) or a plan file")
    from gcs_tau.commands._planner_options import add_planner_arguments

    add_planner_arguments(p)
    add_connection_arguments(p)


# ----------------------------------------------------------------------------- helpers


OPTION_KEYS = ("rate", "abort_action", "end_action", "speedup", "min_battery", "start_tolerance", "link_timeout", "max_tracking_error", "yaw",
               "wait_ready", "climb_timeout", "start_delay", "playback", "on_link_loss")


def flight_options(args: argparse.Namespace, defaults: dict[str, Any] | None = None) -> FlyOptions:
    """FlyOptions from the command line; options not given come from ``defaults`` (a
    replayed flight's options) and then from FlyOptions' own defaults."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.options import FlyOptions

    kw: dict[str, Any] = {}
    for key in OPTION_KEYS:
        val = getattr(args, key, None)
        if val is None and defaults and defaults.get(key) is not None:
            val = defaults[key]
        if val is not None:
            kw[key] = val
    if not args.sim:
        if getattr(args, "speedup", None) is not None:
            raise InputError("--speedup: only with --sim (real vehicles fly in real time)")
        kw.pop("speedup", None)
    elif "speedup" not in kw:
        kw["speedup"] = SIM_DEFAULT_SPEEDUP
    if "yaw" in kw:
        kw["yaw"] = str(kw["yaw"])
    kw["forward"] = tuple(getattr(args, "forward", None) or ())
    return FlyOptions(**kw)


def signing_key(args: argparse.Namespace) -> str | None:
    """The signing passphrase from --signing-key or --signing-key-file (None without either);
    ``InputError`` for an empty or too weak one (it is never silently flown unsigned)."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import read_text_file
    from gcs_tau.mavlink.signing import signing_key_bytes

    if args.signing_key is not None and args.signing_key_file is not None:
        raise InputError("--signing-key and --signing-key-file: give one of them")
    if args.signing_key_file is not None:
        lines = read_text_file(args.signing_key_file, "signing key", 4096).splitlines()
        key = lines[0].strip() if lines else ""
        where = f"--signing-key-file {args.signing_key_file}"
    elif args.signing_key is not None:
        key, where = args.signing_key, "--signing-key"
    else:
        return None
    try:
        signing_key_bytes(key)
    except InputError as err:
        raise InputError(f"{where}: {str(err).removeprefix('signing key: ')}") from None
    return key


SIM_RADIO_KEYS = ("sim_radio", "sim_radio_buffer", "sim_radio_latency", "sim_radio_loss", "sim_calibrated")
"""The ``fly --sim-radio ... --sim-calibrated`` options (``gcs_tau.commands.sim.add_radio_arguments``)."""


def sim_options(args: argparse.Namespace) -> dict[str, Any]:
    """``--sim-loss --sim-latency --sim-seed --sim-shared-port --sim-radio ... --sim-calibrated`` as keyword
    arguments of :func:`fly_sim` (``InputError`` when given without ``--sim``: they would be ignored)."""
    from gcs_tau.commands.sim import radio_options
    from gcs_tau.core.errors import InputError

    given = {k: getattr(args, k, None) for k in ("sim_loss", "sim_latency", "sim_seed", "sim_shared_port", *SIM_RADIO_KEYS)}
    if not args.sim:
        extra = [f"--{k.replace('_', '-')}" for k, v in given.items() if v is not None]
        if extra:
            raise InputError(f"{', '.join(extra)}: only with --sim (the simulated fleet)")
    return {"sim_loss": given["sim_loss"] or 0.0, "sim_latency_ms": given["sim_latency"] or 0.0, "sim_seed": given["sim_seed"] or 0,
            "sim_shared_port": bool(given["sim_shared_port"]), "sim_config": radio_options(args, "sim_")}


def check_flight_arguments(args: argparse.Namespace, option_defaults: dict[str, Any] | None = None) -> FlyOptions:
    """Every flight option checked before any work (planning, connecting): ``InputError`` naming the
    bad one; the flight's options (built once, :func:`run_flight` takes them)."""
    from gcs_tau.core.errors import InputError
    from gcs_tau.core.fileio import check_output_dir
    from gcs_tau.flight.fleetfile import (
        check_autopilot_names,
        load_fleet,
        parse_connect_args,
        parse_drag_args,
        parse_link_capacity_args,
    )
    from gcs_tau.flight.log import refuse_existing_log

    check_vehicle_choice(args)
    opts = flight_options(args, option_defaults)
    signing_key(args)
    sim_options(args)
    check_autopilot_names(args.autopilot)
    parse_drag_args(getattr(args, "drag_feed_forward", None), None)
    parse_link_capacity_args(getattr(args, "link_capacity", None))
    if args.sim and getattr(args, "drag_feed_forward", None):
        raise InputError("--drag-feed-forward: not with --sim (the simulated vehicles have no airframe drag to feed forward)")
    if args.connect:
        parse_connect_args(args.connect)
    if args.fleet:
        load_fleet(args.fleet)
    if args.log:
        refuse_existing_log(check_output_dir(args.log, "--log"))
    if getattr(args, "view", None) is not None:
        from gcs_tau.view.server import parse_bind

        parse_bind(args.view, "--view")
    return opts


def refusal(args: argparse.Namespace, err: Exception, *, command: str, source: str, mission: str | None) -> int:
    """Report a flight refused before anything connected (exit 1), leaving its log folder."""
    from gcs_tau.flight.flight import log_refusal
    from gcs_tau.flight.log import default_log_dir

    print(f"gcs-tau {command}: refused: {err}", file=sys.stderr)
    name = mission or Path(source).stem
    log_dir = Path(args.log) if args.log else default_log_dir("flights", name)
    result = log_refusal(log_dir, mission=mission, reason=str(err), extra={"command": command, "input": source})
    print(f"flight log: {result.log_dir}", file=sys.stderr)
    return result.exit_code


def confirm_on_terminal(yes: bool) -> Callable[[str], bool] | None:
    """None with ``--yes``; else a y/N prompt on the terminal (refusing when stdin is not one)."""
    from gcs_tau.core.errors import InputError

    if yes:
        return None
    if not sys.stdin.isatty():
        raise InputError("not a terminal, cannot ask for confirmation before arming: pass --yes")

    def ask(text: str) -> bool:
        print(text, file=sys.stderr)
        return input("type yes to arm: ").strip().lower() in ("y", "yes")

    return ask


def check_vehicle_choice(args: argparse.Namespace) -> None:
    """Exactly one of --connect, --fleet, --sim (``InputError`` otherwise)."""
    from gcs_tau.core.errors import InputError

    chosen = [name for name, given in (("--connect", bool(args.connect)), ("--fleet", bool(args.fleet)), ("--sim", args.sim)) if given]
    if len(chosen) != 1:
        raise InputError("which vehicles? give exactly one of --connect ID=URL ..., --fleet FLEET.yaml or --sim" +
                         (f" (got {', '.join(chosen)})" if chosen else ""))


def run_flight(plan: Plan, plan_text: str, verdict: Verdict, args: argparse.Namespace, opts: FlyOptions, *,
               command: str = "fly", extra: dict[str, Any] | None = None) -> int:
    """Connect (or start the simulated fleet), fly, print the summary; the exit code."""
    from gcs_tau.commands.report import format_summary
    from gcs_tau.flight.fleetfile import parse_autopilot_args, parse_link_capacity_args
    from gcs_tau.flight.log import default_log_dir

    check_vehicle_choice(args)
    ids = list(plan.trajectories)
    autopilots = parse_autopilot_args(args.autopilot, ids)
    key = signing_key(args)
    log_dir = Path(args.log) if args.log else default_log_dir("flights", plan.mission.name)
    args.log = str(log_dir)  # [issue 26 hook] the folder a later signal finds (commands/_signals.py), never a second one
    confirm = confirm_on_terminal(args.yes)
    extra = {"command": command, **(extra or {})}
    caps = parse_link_capacity_args(getattr(args, "link_capacity", None))
    view = start_view(getattr(args, "view", None), plan, opts)
    try:
        result = _fly(plan, plan_text, verdict, args, opts, log_dir, autopilots, key, confirm, extra, caps,
                      view.feed if view is not None else None)
    finally:
        if view is not None:
            stop_view(view)
    try:
        print(format_summary(result.summary))
        print(f"flight log: {result.log_dir}", flush=True)
    except OSError:  # nobody reads our output any more (| tee gone with the Ctrl-C): the log has it all
        from gcs_tau.commands._stdio import detach_stdout

        detach_stdout()
    return result.exit_code


def start_view(where: str | None, plan: Plan, opts: FlyOptions) -> LiveViewProcess | None:
    """``--view [HOST:]PORT``: the live view's own process, serving, its address printed on the console
    (stderr); None without ``--view``. ``InputError`` when it cannot listen there or does not start."""
    if where is None:
        return None
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.options import FlightLimits
    from gcs_tau.view.process import LiveViewProcess
    from gcs_tau.view.server import parse_bind

    host, port = parse_bind(where, "--view")
    t_end = max([plan.mission.arrival_time] + [tr.t_end for tr in plan.trajectories.values()])
    limits = FlightLimits.of(opts, float(plan.mission.tracking_tolerance))
    try:
        view = LiveViewProcess(plan, (-float(opts.start_delay), float(t_end)), limits.tracking, host, port)
    except OSError as err:
        raise InputError(f"--view {where}: cannot listen there: {err.strerror or err}") from None
    except RuntimeError as err:
        raise InputError(f"--view {where}: {err}") from None
    print(f"live view (read-only) at {view.url}", file=sys.stderr, flush=True)
    if view.token:
        print(f"live view token: {view.token} (every request needs it; it is in the address above)", file=sys.stderr, flush=True)
    return view


def stop_view(view: LiveViewProcess) -> None:
    """End the live view's process; print what the view cost the flight's process (stderr)."""
    import contextlib
    import time

    cost = view.stop()
    with contextlib.suppress(OSError):  # nobody reads our output any more
        print(cost.line(time.monotonic() - view.started), file=sys.stderr, flush=True)


def _fly(plan: Plan, plan_text: str, verdict: Verdict, args: argparse.Namespace, opts: FlyOptions, log_dir: Path,
         autopilots: dict[str, Autopilot], key: str | None, confirm: Callable[[str], bool] | None, extra: dict[str, Any],
         caps: dict[str | None, float], live: LiveFeed | None) -> FlightResult:
    """The flight itself, on the simulated fleet or the vehicles of --connect/--fleet."""
    from gcs_tau.flight.fleetfile import (
        apply_link_capacity,
        load_fleet,
        match_fleet,
        parse_connect_args,
        parse_drag_args,
    )
    from gcs_tau.flight.flight import fly
    from gcs_tau.flight.simflight import fly_sim
    from gcs_tau.mavlink.signing import signing_key_bytes

    ids = list(plan.trajectories)
    if args.sim:
        return fly_sim(plan, opts, log_dir, autopilots=autopilots, signing_key=key, **sim_options(args), link_capacity=caps,
                       confirm=confirm, plan_text=plan_text, verdict=verdict, extra=extra, observer=live)
    else:
        if args.connect:
            fleet = parse_connect_args(args.connect)
            source = "--connect"
        else:
            fleet = load_fleet(args.fleet)
            source = str(args.fleet)
        match_fleet(fleet, ids, source)
        fleet = {v: (replace(e, autopilot=autopilots[v]) if v in autopilots else e) for v, e in fleet.items()}
        drags = parse_drag_args(getattr(args, "drag_feed_forward", None), ids)
        fleet = {v: (replace(e, drag=drags[v]) if v in drags else e) for v, e in fleet.items()}
        fleet = apply_link_capacity(fleet, caps)
        return fly(plan, fleet, opts, log_dir, signing_key=signing_key_bytes(key) if key else None, confirm=confirm,
                   plan_text=plan_text, verdict=verdict, extra=extra, observer=live)


def load_flyable(path: str, args: argparse.Namespace | None = None, *, allow_mission: bool = True) -> tuple[Plan, str, Verdict]:
    """(plan, plan file text, verdict) for a mission (planned now) or a plan file.

    Refuses (``FlightRefused``) a plan that does not verify or whose hashes show an
    edit after planning; ``InputError`` for files that are not a mission or a plan.
    A mission is planned with the progress bar of ``gcs-tau plan`` on a terminal."""
    from gcs_tau.commands._planner_options import PlanProgress, planner_overrides
    from gcs_tau.planning.flyable import prepare_plan

    overrides = planner_overrides(args) if (args is not None and allow_mission) else None
    if overrides is None or Path(path).suffix.lower() not in (".yaml", ".yml") or not sys.stderr.isatty():
        return prepare_plan(path, overrides, allow_mission=allow_mission)
    from gcs_tau.core.missionfile import load_mission

    bar = PlanProgress(load_mission(path), overrides["iterations"], enabled=True)
    try:
        return prepare_plan(path, {**overrides, "progress": bar}, allow_mission=allow_mission)
    finally:
        bar.close()


@interruptible("fly", "input")  # [issue 26 hook] SIGINT/SIGTERM/SIGHUP: abort, or a refusal log before arming
def run(args: argparse.Namespace) -> int:
    from gcs_tau.planning.flyable import FlightRefused

    opts = check_flight_arguments(args)  # bad options fail before any planning
    try:
        plan, text, verdict = load_flyable(args.input, args)
    except FlightRefused as err:
        return refusal(args, err, command="fly", source=args.input, mission=err.mission)
    return run_flight(plan, text, verdict, args, opts)
