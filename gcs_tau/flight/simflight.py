"""A flight against the built-in simulated fleet (``gcs-tau fly --sim``): start the fleet below the plan, fly, stop it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.flight import FlightResult, fly
from gcs_tau.flight.options import FlyOptions
from gcs_tau.planning.planfile import Plan


def fly_sim(
    plan: Plan,
    opts: FlyOptions,
    log_dir: str | Path,
    *,
    autopilots: Mapping[str, str] | None = None,
    signing_key: str | None = None,
    sim_signing_key: str | bool | None = True,
    spawn_changes: Mapping[str, Mapping[str, Any]] | None = None,
    sim_loss: float = 0.0,
    sim_latency_ms: float = 0.0,
    sim_seed: int = 0,
    extra: Mapping[str, Any] | None = None,
    **kw: Any,
) -> FlightResult:
    """Start the simulated fleet for ``plan`` (one vehicle on the ground below each plan
    start, with its own home and EKF origin there; speedup ``opts.speedup``), fly it,
    stop the fleet. ``autopilots`` ``{id: ardupilot|px4}`` (default ardupilot);
    ``signing_key`` the GCS passphrase; ``sim_signing_key`` the vehicles' passphrase
    (True: the same as the GCS's; None/False: the vehicles do not sign);
    ``spawn_changes`` ``{id: {field: value}}`` overrides VehicleSpawn fields (fault
    injection in tests: ``refuse_arm``, ``drop_link_at`` in sim seconds...). The
    simulator records each vehicle's true state in ``LOG_DIR/sim``. ``kw`` go to
    :class:`gcs_tau.flight.flight.Flight`; ``extra`` into the summary (with a ``sim`` entry)."""
    from gcs_tau.mavlink.signing import signing_key_bytes
    from gcs_tau.sim import SimFleet, spawns_for_plan

    autopilots = dict(autopilots or {})
    changed = []
    for s in spawns_for_plan(plan):
        ch = dict((spawn_changes or {}).get(s.name, {}))
        if s.name in autopilots:
            ch.setdefault("autopilot", autopilots[s.name])
        changed.append(replace(s, **ch) if ch else s)
    vehicle_key = signing_key if sim_signing_key is True else (sim_signing_key or None)
    log_dir = Path(log_dir)
    with SimFleet(changed, speedup=opts.speedup, loss=sim_loss, latency_ms=sim_latency_ms, seed=sim_seed,
                  signing_key=vehicle_key, record_dir=str(log_dir / "sim")) as fleet:
        entries = {info.name: FleetEntry(info.name, info.connection, None, info.sysid) for info in fleet.vehicles}
        summary_extra = dict(extra or {})
        summary_extra["sim"] = {"speedup": opts.speedup, "loss": sim_loss, "latency_ms": sim_latency_ms, "seed": sim_seed,
                                "spawns": [asdict(s) for s in changed], "signing": vehicle_key is not None}
        return fly(plan, entries, opts, log_dir, signing_key=signing_key_bytes(signing_key) if signing_key else None,
                   extra=summary_extra, follow_vehicle_clock=True, **kw)
