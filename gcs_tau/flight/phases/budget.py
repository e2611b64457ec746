"""The link budget, before any link is opened: what each link will carry (:mod:`gcs_tau.flight.budget`),
refused when a link needs more than its capacity allows."""

from __future__ import annotations

from collections.abc import Mapping

from gcs_tau.flight.budget import link_capacity, predict, refusal
from gcs_tau.flight.fleetfile import shared_links
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.vehicle import PlannedVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS, AutopilotType


def check_link_budget(s: Session, planned: Mapping[str, PlannedVehicle],
                      autopilots: Mapping[str, AutopilotType | None] | None = None) -> None:
    """Predict every link's need at the flight's setpoint rate and its in-flight telemetry, log it (event ``link budget``) and
    keep it for the summary; ``Refused`` naming need, capacity and a rate that would fit when a link
    needs more than :data:`gcs_tau.flight.budget.HEADROOM` of its capacity. ``autopilots`` those the
    HEARTBEATs told (default: the fleet entries', None where not given)."""
    entries = {vid: v.entry for vid, v in planned.items()}
    links = {url: [e.id for e in es] for url, es in shared_links(entries).items()}
    caps = {url: link_capacity(url, es[0].baud, next((e.capacity for e in es if e.capacity is not None), None))
            for url, es in shared_links(entries).items()}
    aps = dict(autopilots) if autopilots is not None else {
        vid: AUTOPILOTS[e.autopilot] if e.autopilot is not None else None for vid, e in entries.items()}
    s.budget = predict(links, caps, rate_hz=s.streamer.grid.rate, signed=s.signing_key is not None, speedup=s.opts.speedup,
                       autopilots=aps, streams=s.streams.flight)
    s.event("link budget", links={n.link: n.record() for n in s.budget})
    reason = refusal(s.budget)
    if reason is not None:
        raise Refused(reason)
