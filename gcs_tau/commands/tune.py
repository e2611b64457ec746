"""``gcs-tau tune --profile NAME (--connect ID=URL ... | --fleet FLEET.yaml)``: write a documented
parameter profile (:mod:`gcs_tau.flight.vehicle_setup`) to vehicles, printing every change.

Nothing is written unless every vehicle answers, runs the profile's autopilot and has the
parameter the profile requires (``px4-sih``: ``SIH_KDV``, only PX4 SIH has it); then each
parameter's old and new value is printed. Exit 0 when every vehicle echoed every new value,
1 otherwise, 2 for bad input. The values stay on the vehicle (PX4 saves them) until changed
again, e.g. with ``--profile px4-defaults``.
"""

from __future__ import annotations

import argparse
import sys

NAME = "tune"
HELP = "write a documented parameter profile to vehicles (px4-sih: PX4 SIH's estimator noise and tighter position gains; px4-defaults)"

CONNECT_TIMEOUT = 15.0
"""Wall s to wait for every vehicle's HEARTBEAT."""
PARAM_TIMEOUT = 10.0
"""Wall s to wait for the answers of one round of reads or writes."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gcs_tau.flight.vehicle_setup import PROFILES

    p.add_argument("--profile", required=True, choices=sorted(PROFILES), help="; ".join(f"{k}: {v.summary}" for k, v in PROFILES.items()))
    g = p.add_argument_group("vehicles (exactly one of)")
    g.add_argument("--connect", action="append", metavar="ID=URL", help="connection of one vehicle, pymavlink style; repeat per vehicle")
    g.add_argument("--fleet", metavar="FLEET.yaml", help="fleet file: vehicle id -> connection")
    p.add_argument("--dry-run", action="store_true", help="read and print the current values, write nothing")


def run(args: argparse.Namespace) -> int:
    from gcs_tau.core.errors import InputError
    from gcs_tau.flight.fleetfile import load_fleet, parse_connect_args
    from gcs_tau.flight.vehicle_setup import PROFILES, drag_per_mass
    from gcs_tau.mavlink.hub import LinkHub
    from gcs_tau.mavlink.link import LinkError, VehicleLink
    from gcs_tau.mavlink.params import ParamClient

    if bool(args.connect) == bool(args.fleet):
        raise InputError("which vehicles? give exactly one of --connect ID=URL ... or --fleet FLEET.yaml")
    fleet = parse_connect_args(args.connect) if args.connect else load_fleet(args.fleet)
    profile = PROFILES[args.profile]
    links: dict[str, VehicleLink] = {}
    hub = LinkHub([])
    try:
        for vid, e in fleet.items():
            try:
                links[vid] = VehicleLink(vid, e.connect, sysid=e.sysid, autopilot=e.autopilot, baud=e.baud)
            except LinkError as err:
                print(f"gcs-tau tune: {err}", file=sys.stderr)
                return 1
            hub.links.append(links[vid])
        hub.wait_until(lambda: all(link.state.heartbeats > 0 for link in links.values()), CONNECT_TIMEOUT)
        problems = [f"{vid}: no HEARTBEAT within {CONNECT_TIMEOUT:g} s" for vid, link in links.items() if link.state.heartbeats == 0]
        problems += [f"{vid}: {link.state.autopilot or 'unknown autopilot'}, the profile {profile.name} is for {profile.autopilot}"
                     for vid, link in links.items() if link.state.heartbeats and link.state.autopilot != profile.autopilot]
        if problems:
            print("gcs-tau tune: nothing written: " + "; ".join(problems), file=sys.stderr)
            return 1
        clients = {vid: ParamClient(link) for vid, link in links.items()}
        names = list(dict.fromkeys([*profile.params, *([profile.requires] if profile.requires else []), *(profile.drag or ())]))
        for c in clients.values():
            for name in names:
                c.read(name)
        hub.wait_until(lambda: all(c.all_done() for c in clients.values()), PARAM_TIMEOUT)
        missing = [f"{vid}: no {n}" for vid, c in clients.items() for n in names if c.pending[n].value is None]
        if missing:
            hint = f" ({profile.requires} is what a {profile.name} vehicle has)" if profile.requires else ""
            print("gcs-tau tune: nothing written: " + "; ".join(missing) + hint, file=sys.stderr)
            return 1
        old = {vid: {n: c.pending[n].value for n in profile.params} for vid, c in clients.items()}
        if not args.dry_run:
            for c in clients.values():
                for name, value in profile.params.items():
                    c.write(name, value)
            hub.wait_until(lambda: all(c.all_done() for c in clients.values()), PARAM_TIMEOUT)
        ok = True
        print(f"profile {profile.name}: {profile.summary}" + (" (dry run: nothing written)" if args.dry_run else ""))
        for vid, c in clients.items():
            for name, value in profile.params.items():
                if args.dry_run:
                    print(f"  {vid:<8} {name:<18} {old[vid][name]:g} (profile: {value:g})")
                    continue
                req = c.pending[name]
                good = req.ok
                ok &= good
                print(f"  {vid:<8} {name:<18} {old[vid][name]:g} -> {value:g}" + ("" if good else f"  NOT SET (vehicle says {req.value})"))
        if profile.drag is not None:
            drags = {vid: drag_per_mass(*(c.pending[n].value for n in profile.drag)) for vid, c in clients.items()}
            given = " ".join(f"--drag-feed-forward {vid}={d:g}" for vid, d in drags.items() if d is not None)
            if given:
                print(f"airframe drag ({' / '.join(profile.drag)}): fly these vehicles with {given}")
        return 0 if ok else 1
    finally:
        hub.close()
