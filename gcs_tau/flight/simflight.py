"""A flight against the built-in simulated fleet (``gcs-tau fly --sim``): start the fleet below the plan, fly, stop it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs_tau.flight.fleetfile import FleetEntry, apply_link_capacity
from gcs_tau.flight.flight import FlightResult, fly
from gcs_tau.flight.log import SUMMARY, write_summary
from gcs_tau.flight.options import FlyOptions
from gcs_tau.mavlink.traffic import BITS_PER_BYTE
from gcs_tau.planning.planfile import Plan

if TYPE_CHECKING:
    from gcs_tau.sim import SimFleet, VehicleSpawn


def fly_sim(
    plan: Plan,
    opts: FlyOptions,
    log_dir: str | Path,
    *,
    autopilots: Mapping[str, str] | None = None,
    spawns: Sequence[VehicleSpawn] | None = None,
    signing_key: str | None = None,
    sim_loss: float = 0.0,
    sim_latency_ms: float = 0.0,
    sim_seed: int = 0,
    sim_shared_port: bool = False,
    sim_config: Mapping[str, Any] | None = None,
    link_capacity: Mapping[str | None, float] | None = None,
    extra: Mapping[str, Any] | None = None,
    **kw: Any,
) -> FlightResult:
    """Start the simulated fleet for ``plan``, fly it, stop the fleet (speedup ``opts.speedup``).

    ``spawns`` the simulated vehicles (default :func:`gcs_tau.sim.spawns_for_plan`: one on the ground
    below each plan start, its home and EKF origin there; ``autopilots`` ``{id: ardupilot|px4}``,
    default ardupilot); ``sim_shared_port``: every vehicle on one UDP port (the GCS then flies them
through one shared link, each by its sysid); ``sim_config`` further :class:`gcs_tau.sim.SimConfig` keywords
(``calibrated``, ``radio_baud``, ``radio_buffer``, ``radio_latency_ms``, ``radio_loss``: with a radio each link's
capacity is its wall B/s, ``speedup x baud / 10``, and its figures go into the summary's ``sim.radio``);
``link_capacity`` the ``--link-capacity`` values
(:func:`gcs_tau.flight.fleetfile.parse_link_capacity_args`); with ``signing_key`` (the GCS passphrase) the vehicles sign with it too. The
    simulator records each vehicle's true state in ``LOG_DIR/sim``; its clock is lock-stepped to the setpoint stream
    (:mod:`gcs_tau.flight.lockstep`: it never runs ahead of a GCS starved on a loaded machine; behind a radio each
    setpoint is acted on after its mark by the time it waited for the radio's channel), except with ``playback``
    onboard (its players stream nothing to wait for; the GCS judges them on their own clocks). ``kw`` go to
    :class:`gcs_tau.flight.flight.Flight`; ``extra`` into the summary (with a ``sim`` entry)."""
    from gcs_tau.mavlink.autopilots import Autopilot, autopilot_type
    from gcs_tau.mavlink.signing import signing_key_bytes
    from gcs_tau.sim import SimFleet, spawns_for_plan

    autopilots = dict(autopilots or {})
    chosen = list(spawns) if spawns is not None else list(spawns_for_plan(plan))
    chosen = [replace(s, autopilot=autopilots[s.name]) if s.name in autopilots else s for s in chosen]
    log_dir = Path(log_dir)
    config = dict(sim_config or {})
    baud = config.get("radio_baud")
    lockstep = opts.playback != "onboard"  # the players on board stream nothing to wait for
    with SimFleet(chosen, speedup=opts.speedup, loss=sim_loss, latency_ms=sim_latency_ms, seed=sim_seed,
                  signing_key=signing_key, record_dir=str(log_dir / "sim"), shared_port=sim_shared_port, lockstep=lockstep,
                  **config) as fleet:
        kinds: dict[str, Autopilot] = {sp.name: autopilot_type(sp.autopilot).name for sp in chosen}
        capacity = None if baud is None else opts.speedup * baud / BITS_PER_BYTE  # the radio, at the fleet's speedup
        entries = {info.name: FleetEntry(info.name, info.connection, kinds.get(info.name), info.sysid, capacity=capacity)
                   for info in fleet.vehicles}
        entries = apply_link_capacity(entries, link_capacity or {})
        summary_extra = dict(extra or {})
        summary_extra["sim"] = {"speedup": opts.speedup, "loss": sim_loss, "latency_ms": sim_latency_ms, "seed": sim_seed, "shared_port": sim_shared_port,
                                **config, "spawns": [asdict(s) for s in chosen], "signing": signing_key is not None}
        result = fly(plan, entries, opts, log_dir, signing_key=signing_key_bytes(signing_key) if signing_key else None,
                     extra=summary_extra, follow_vehicle_clock=True, lockstep=lockstep, **kw)
        if baud is not None:
            add_radio_figures(result, fleet)
        return result


def add_radio_figures(result: FlightResult, fleet: SimFleet) -> None:
    """The simulated radios' figures (:meth:`gcs_tau.sim.engine.SimEngine.radio_stats`) into the flight's
    summary as ``sim.radio`` (in memory and ``summary.json``); a fleet that no longer answers leaves it as it was."""
    try:
        radio = fleet.stats().get("radio") or {}
    except (RuntimeError, TimeoutError, ValueError):
        return
    sim = result.summary.get("sim")
    if not isinstance(sim, dict):
        return
    sim["radio"] = radio
    if (result.log_dir / SUMMARY).exists():
        write_summary(result.log_dir, result.summary)
