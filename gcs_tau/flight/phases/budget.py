"""The link budget, before any link is opened: what each link will carry (:mod:`gcs_tau.flight.budget`),
refused when a link needs more than its capacity allows."""

from __future__ import annotations

from collections.abc import Collection, Mapping

from gcs_tau.flight.budget import HEADROOM, LinkNeed, link_capacity, predict, refusal
from gcs_tau.flight.fleetfile import shared_links
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.streamrates import MIN_SCALE, TelemetryPlan
from gcs_tau.flight.vehicle import PlannedVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS, AutopilotType

TELEMETRY_SHARE = 0.5
"""Of a link's capacity, what telemetry scaled to fit it aims at (:func:`check_link_budget`): the rest carries the
on-board uploads (50 players of 19.6 kB on one 57600-baud radio), the commands and their acknowledgements."""


def check_link_budget(s: Session, planned: Mapping[str, PlannedVehicle],
                      autopilots: Mapping[str, AutopilotType | None] | None = None, on_board: Collection[str] = ()) -> None:
    """Predict every link's need at the flight's setpoint rate and its in-flight telemetry, log it (event ``link budget``) and
    keep it for the summary; ``Refused`` naming need, capacity and a rate that would fit when a link
    needs more than :data:`gcs_tau.flight.budget.HEADROOM` of its capacity. ``autopilots`` those the
    HEARTBEATs told (default: the fleet entries', None where not given); ``on_board`` the vehicles asked to
    play on board: no setpoints counted for those that are (or may be, autopilot not known yet) ArduPilot."""
    entries = {vid: v.entry for vid, v in planned.items()}
    links = {url: [e.id for e in es] for url, es in shared_links(entries).items()}
    caps = {url: link_capacity(url, es[0].baud, next((e.capacity for e in es if e.capacity is not None), None))
            for url, es in shared_links(entries).items()}
    aps = dict(autopilots) if autopilots is not None else {
        vid: AUTOPILOTS[e.autopilot] if e.autopilot is not None else None for vid, e in entries.items()}
    playing = {vid for vid in on_board if (ap := aps.get(vid)) is None or ap.name == "ardupilot"}
    rate, signed = s.streamer.grid.rate, s.signing_key is not None

    def needs(plan: TelemetryPlan, checks: bool = False) -> list[LinkNeed]:
        """The links' need in flight, or (``checks``) before arming: the checks' streams, no setpoints."""
        return predict(links, caps, rate_hz=0.0 if checks else rate, signed=signed, speedup=s.opts.speedup, autopilots=aps,
                       streams=plan.checks if checks else plan.flight, on_board=() if checks else playing, quiet=plan.quiet)

    def fits(plan: TelemetryPlan, share: float) -> bool:
        """Every link's need in flight and before arming within ``share`` of its capacity."""
        return all(n.capacity is None or n.total <= share * n.capacity for n in [*needs(plan), *needs(plan, checks=True)])

    nominal = s.streams.nominal()
    s.budget = needs(nominal if s.streams.scale >= 1.0 else s.streams)  # once scaled (streams requested at once), kept
    over = [n for n in needs(nominal) if not n.fits]
    if over and all(set(n.vehicles) <= playing for n in over) and fits(nominal.scaled(MIN_SCALE), HEADROOM):
        # the largest share of the nominal rates (to 1 %) at which every link keeps TELEMETRY_SHARE for it, the rest for the
        # uploads, commands and their answers; the lowest rates when even they need more (within the HEADROOM as any flight)
        lo, hi = MIN_SCALE, 1.0 if fits(nominal.scaled(MIN_SCALE), TELEMETRY_SHARE) else MIN_SCALE
        while hi - lo > 0.01:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fits(nominal.scaled(mid), TELEMETRY_SHARE) else (lo, mid)
        said = s.streams.scale < 1.0
        s.streams = nominal.scaled(lo)
        s.budget = needs(s.streams)
        s.event("telemetry scaled", say=None if said else f"  telemetry at {lo:.0%} of its rates to fit {', '.join(n.link for n in over)} (every vehicle "
                                        f"there plays on board; {', '.join(s.streams.quiet)} off): in flight "
                                        + ", ".join(f"{k} {hz:.2g} Hz" for k, hz in s.streams.flight.items()), **s.streams.record())
    s.event("link budget", links={n.link: n.record() for n in s.budget})
    reason = refusal(s.budget)
    if reason is not None:
        raise Refused(reason)
