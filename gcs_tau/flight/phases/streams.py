"""The telemetry a flight asks for: the streams the monitor reads at its rates
(:data:`~gcs_tau.mavlink.link.STREAM_RATES_HZ`), the autopilot's other default streams on the
link turned down (:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.quiet_streams`), and,
at the end, what was set put back to the autopilot's defaults where it says so
(:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.restores_defaults`)."""

from __future__ import annotations

from collections.abc import Mapping

from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import ConnectedVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.dialect import message_id
from gcs_tau.mavlink.link import STREAM_RATES_HZ

RESTORE_TIMEOUT = 5.0
"""Wall s the end waits for the acknowledgements of the restored streams (then the links close anyway)."""


def stream_requests(s: Session, vid: str, v: ConnectedVehicle) -> tuple[list[PendingCommand], dict[str, PendingCommand]]:
    """SET_MESSAGE_INTERVAL for the monitor's streams and (by name) the autopilot's quieted ones of
    vehicle ``vid``; remembers them in ``s.streams_set`` when its autopilot puts its defaults back."""
    ap = AUTOPILOTS.get(v.autopilot) if v.autopilot is not None else None
    quiet = {name: hz for name, hz in (ap.quiet_streams if ap is not None else {}).items() if name not in STREAM_RATES_HZ}
    kw = s.command_options()
    # the autopilot's unread streams first (one SET_MESSAGE_INTERVAL at a time: each waits for its ACK): PX4's
    # offboard link sends ~27 kB/s by default, ODOMETRY and HIGHRES_IMU alone 11 kB/s, which floods a router
    # (MAVProxy) or a slow link that the ACKs of the later requests must come back through
    quieted = {name: v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in quiet.items()}
    wanted = [v.link.request_message_interval(message_id(name), hz, **kw) for name, hz in STREAM_RATES_HZ.items()]
    if ap is not None and ap.restores_defaults:
        s.streams_set[vid] = [*STREAM_RATES_HZ, *quiet]
    return wanted, quieted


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
