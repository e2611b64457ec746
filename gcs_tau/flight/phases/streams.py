"""The telemetry a flight asks for: the streams the checks read at their rates
(:meth:`gcs_tau.flight.streamrates.TelemetryPlan.checks`) from the connection, those of the flight
(:meth:`~gcs_tau.flight.streamrates.TelemetryPlan.flight`) from arming on (:func:`enter_flight`), the
autopilot's other default streams on the link turned down
(:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.quiet_streams`), and, at the end, what was set
put back to the autopilot's defaults where it says so
(:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.restores_defaults`)."""

from __future__ import annotations

from collections.abc import Mapping

from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import ConnectedVehicle, ReadyVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.dialect import message_id

FASTEST_BY_DEFAULT = ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
"""The streams set first on a slow shared link (what an autopilot streams fastest before it is asked)."""
RESTORE_TIMEOUT = 5.0
"""Wall s the end waits for the acknowledgements of the restored streams (then the links close anyway)."""


def stream_requests(s: Session, vid: str, v: ConnectedVehicle) -> tuple[list[PendingCommand], dict[str, PendingCommand]]:
    """SET_MESSAGE_INTERVAL for the checks' streams and (by name) the autopilot's quieted ones of
    vehicle ``vid``; remembers them in ``s.streams_set`` when its autopilot puts its defaults back."""
    ap = AUTOPILOTS.get(v.autopilot) if v.autopilot is not None else None
    checks = s.streams.checks
    off = dict.fromkeys(s.streams.quiet, 0.0)  # a scaled flight's (slow shared link): put back at the end on every autopilot
    quiet = {name: hz for name, hz in {**(ap.quiet_streams if ap is not None else {}), **off}.items() if name not in checks}
    kw = s.command_options()
    # the autopilot's unread streams first (one SET_MESSAGE_INTERVAL at a time: each waits for its ACK): PX4's
    # offboard link sends ~27 kB/s by default, ODOMETRY and HIGHRES_IMU alone 11 kB/s, which floods a router
    # (MAVProxy) or a slow link that the ACKs of the later requests must come back through
    if off:  # a scaled flight: the streams autopilots send fastest by default first (ATTITUDE 4-50 Hz, the positions)
        checks = {name: checks[name] for name in sorted(checks, key=lambda n: n not in FASTEST_BY_DEFAULT)}
        wanted = [v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in checks.items()]
        quieted = {name: v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in quiet.items()}
    else:
        quieted = {name: v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in quiet.items()}
        wanted = [v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in checks.items()]
    if ap is not None and ap.restores_defaults:
        s.streams_set[vid] = [*checks, *quiet]
    elif off:
        s.streams_set[vid] = list(off)
    return wanted, quieted


def enter_flight(s: Session, vehicles: Mapping[str, ReadyVehicle]) -> None:
    """Before arming: every vehicle's streams at their flight rates
    (:meth:`gcs_tau.flight.streamrates.TelemetryPlan.changed`), acknowledgements awaited
    (:meth:`Session.ack_wait`); event ``flight streams`` with the rates and what was not accepted (a
    vehicle that refuses keeps streaming faster: more bytes, nothing else). A stream the checks do not ask
    for (a flight logging attitude and thrust: VFR_HUD, ATTITUDE_TARGET) joins those put back at the end."""
    changed = s.streams.changed()
    if not changed:
        return
    kw = s.command_options()
    cmds = {vid: {name: v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in changed.items()}
            for vid, v in vehicles.items()}
    for names in s.streams_set.values():  # those put back at the end: also a stream only the flight asks for (VFR_HUD)
        names.extend(n for n in changed if n not in names and n not in s.streams.checks)
    s.hub.wait_commands([c for cs in cmds.values() for c in cs.values()], timeout=s.ack_wait() * len(changed))
    refused = {vid: {n: c.describe() for n, c in cs.items() if not c.accepted} for vid, cs in cmds.items()}
    s.event("flight streams", rates_hz=changed, not_accepted={vid: r for vid, r in refused.items() if r})


def log_quieted(s: Session, vid: str, quieted: Mapping[str, PendingCommand]) -> None:
    """Event ``streams quieted``: which of the autopilot's default streams were turned down, which refused."""
    if quieted:
        s.event("streams quieted", vid, accepted=[n for n, c in quieted.items() if c.accepted],
                not_accepted={n: c.describe() for n, c in quieted.items() if not c.accepted})


def restore_streams(s: Session, vehicles: Mapping[str, ConnectedVehicle]) -> None:
    """Every stream the flight set back at the autopilot's default (interval 0), acknowledgements
    awaited up to :data:`RESTORE_TIMEOUT`; event ``streams restored`` per vehicle. Never raises
    for a vehicle that does not answer."""
    cmds: dict[str, dict[str, PendingCommand]] = {}
    for vid, names in s.streams_set.items():
        v = vehicles.get(vid)
        if v is None or not names:
            continue
        kw = s.command_options(1)
        cmds[vid] = {name: v.link.default_message_interval(message_id(name), **kw) for name in names}
    if not cmds:
        return
    s.hub.wait_commands([c for cs in cmds.values() for c in cs.values()], timeout=RESTORE_TIMEOUT)
    for vid, cs in cmds.items():
        s.event("streams restored", vid, accepted=[n for n, c in cs.items() if c.accepted],
                not_accepted={n: c.describe() for n, c in cs.items() if not c.accepted})
    s.streams_set.clear()
