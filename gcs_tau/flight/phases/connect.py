"""Connect: open every link, wait for the HEARTBEATs (:func:`connect`); check signing, request the
telemetry, wait until every vehicle is ready (:func:`set_up`, :mod:`gcs_tau.flight.phases.ready`)."""

from __future__ import annotations

import time
from collections.abc import Mapping

from gcs_tau.flight.options import ACK_TIMEOUT, COMMAND_ATTEMPTS, CONNECT_TIMEOUT
from gcs_tau.flight.phases.ready import wait_ready
from gcs_tau.flight.phases.streams import log_quieted, stream_requests
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.vehicle import ConnectedVehicle, PlannedVehicle
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.forward import ForwardRelay
from gcs_tau.mavlink.link import LinkError, VehicleLink

SIGNING_REMEDY = "to fly: set up signing on the vehicle with the same passphrase (--signing-key)"
"""What helps when a vehicle's signing does not match ours."""
SILENT_REMEDY = "to fly: check the vehicle is powered, the connect: string in the fleet file (address, port, who speaks first)"
"""What helps when nothing is heard on a vehicle's link."""
CONNECT_PER_TIMEOUT = 10
"""Vehicles on one link that :data:`CONNECT_TIMEOUT` is for: a link of more waits longer for their HEARTBEATs
(a slow radio shared by 50 drops most of what they stream at boot until each is heard and turned down)."""
SIGNING_GRACE = 2.0
"""Wall s after opening the links: a vehicle whose only traffic fails the signature check by then is not waited for."""


def signing_diagnosis(vid: str, link: VehicleLink) -> str | None:
    """Why signed traffic of ``vid`` is not accepted (wrong key, unsigned vehicle), or None.
    Only meaningful on a link with signing on."""
    c = link.signing_counts
    if c["good"] > 0 and link.state.heartbeats > 0:
        return None
    if c["bad_signature"] > 0:
        return f"{vid}: its packets fail the signature check ({c['bad_signature']} rejected, 0 accepted): wrong signing key; {SIGNING_REMEDY}"
    if c["unsigned"] > 0:
        return f"{vid}: sends unsigned MAVLink ({c['unsigned']} packets rejected, 0 signed): signing is not set up on the vehicle; {SIGNING_REMEDY}"
    return None


def silent(vid: str, link: VehicleLink, timeout: float = CONNECT_TIMEOUT) -> str:
    """Why ``vid`` is not connected: no HEARTBEAT on its link within ``timeout`` s; on a shared link, from its sysid,
    naming the system ids that were seen there."""
    if not link.port.shared:
        return f"{vid}: no HEARTBEAT on {link.url} within {timeout:g} s; {SILENT_REMEDY}"
    seen = sorted(link.port.seen_sysids)
    there = f"sysids seen there: {', '.join(map(str, seen))}" if seen else "no vehicle seen there"
    return f"{vid}: no HEARTBEAT from sysid {link.state.sysid} on the shared link {link.url} within {timeout:g} s ({there}); to fly: give it its sysid in the fleet file, or its own link"


def connect(s: Session, planned: Mapping[str, PlannedVehicle]) -> dict[str, ConnectedVehicle]:
    """Open every link and wait for every vehicle's HEARTBEAT (``Refused`` when a link
    cannot be opened or a vehicle stays silent, naming a signing mismatch when that is why)."""
    s.phase = "connect"
    if s.opts.forward:
        try:
            s.forward = ForwardRelay(s.opts.forward)
        except LinkError as err:
            raise Refused(str(err)) from None
        s.event("forward", say=f"relaying every vehicle's MAVLink to {', '.join(s.opts.forward)} (one way)", outputs=list(s.opts.forward))
    opened: dict[str, float] = {}
    for v in planned.values():
        try:
            link = s.open_link(v)
        except LinkError as err:
            raise Refused(str(err)) from None
        if s.forward is not None:
            s.forward.attach(link)
        opened[v.id] = time.monotonic()
        s.event("link opened", v.id, connection=v.entry.connect)
    links = s.links
    signed = s.signing_key is not None

    def diagnosis(vid: str) -> str | None:
        return signing_diagnosis(vid, links[vid]) if signed else None

    t_open = time.monotonic()
    early = s.streams.scale < 1.0  # a slow link shared by many: each vehicle's streams turned down as soon as it is heard

    def quiet_the_heard() -> None:
        for vid, link in links.items():
            if link.state.heartbeats > 0 and vid not in s.stream_commands:
                s.stream_commands[vid] = stream_requests(s, vid, ConnectedVehicle(planned[vid], link, link.state.autopilot, opened[vid]))

    def connected() -> bool:
        missing = [vid for vid, link in links.items() if link.state.heartbeats == 0]
        if not missing:
            return True
        # signed traffic we cannot accept: known after a couple of seconds, no need to wait longer
        return time.monotonic() - t_open >= SIGNING_GRACE and all(diagnosis(vid) for vid in missing)

    timeout = CONNECT_TIMEOUT * max(1.0, max(len(p.links) for p in s.ports.values()) / CONNECT_PER_TIMEOUT)
    s.hub.wait_until(connected, timeout, on_step=quiet_the_heard if early else None)
    missing = [vid for vid, link in links.items() if link.state.heartbeats == 0]
    if missing:
        detail = "; ".join(diagnosis(m) or silent(m, links[m], timeout) for m in missing)
        raise Refused(f"no heartbeat: {detail}")
    out = {vid: ConnectedVehicle(v, links[vid], links[vid].state.autopilot, opened[vid]) for vid, v in planned.items()}
    for vid, c in out.items():
        st = c.link.state
        s.event("connected", vid, say=f"  {vid}: sysid {st.sysid}, {st.autopilot or 'unknown autopilot'}, mode {st.mode}, {'armed' if st.armed else 'disarmed'}",
                sysid=st.sysid, compid=st.compid, autopilot=st.autopilot, heartbeat_autopilot=st.heartbeat_autopilot,
                mode=st.mode, signed=st.heartbeat_signed)
    return out


def set_up(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    """The connected vehicles' signing confirmed (``Refused`` otherwise), their telemetry
    requested, and every vehicle awaited until it is ready (:func:`wait_ready`, up to
    ``--wait-ready`` s; what is still missing then fails the checks)."""
    if s.signing_key is not None:
        bad = [d for d in (signing_diagnosis(vid, v.link) for vid, v in vehicles.items()) if d]
        if bad:
            raise Refused("signing: " + "; ".join(bad))
    _request_telemetry(s, vehicles)
    wait_ready(s, vehicles)


def _request_telemetry(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    """Telemetry streams at the rates the flight needs, home and EKF origin (``Refused`` when
    a signed link gets no acknowledgement at all: the vehicle does not accept the key)."""
    cmds: list[tuple[str, PendingCommand]] = []
    quiet: dict[str, dict[str, PendingCommand]] = {}
    kw = s.command_options()
    for vid, v in vehicles.items():
        early = s.stream_commands.pop(vid, None)
        wanted, quiet[vid] = early if early is not None else stream_requests(s, vid, v)
        cmds.extend((vid, c) for c in wanted)
        for name in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
            cmds.append((vid, v.link.request_message(message_id(name), **kw)))
    per_link = max(1, (len(cmds) + sum(map(len, quiet.values()))) // max(1, len(vehicles)))
    s.hub.wait_commands([c for _, c in cmds] + [c for q in quiet.values() for c in q.values()],
                        timeout=ACK_TIMEOUT * COMMAND_ATTEMPTS * per_link + 1.0)
    for vid, q in quiet.items():
        log_quieted(s, vid, q)
    for vid, c in cmds:
        if not c.accepted:
            s.event("command", vid, command=c.name, result=c.describe(), param1=c.params[0] if c.params else None)
    unanswered = sorted({vid for vid, c in cmds if c.result is None})
    if unanswered and s.signing_key is not None:
        raise Refused("signing: " + "; ".join(f"{vid}: no COMMAND_ACK to signed commands ({COMMAND_ATTEMPTS} tries each): the vehicle does not accept this key?; {SIGNING_REMEDY}" for vid in unanswered))
