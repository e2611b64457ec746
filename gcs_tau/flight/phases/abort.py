"""Abort: the abort action to every armed vehicle (disarm when it never took off), retried until acknowledged."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Mapping

from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.options import ABORT_ATTEMPTS
from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import AbortOutcome, ConnectedVehicle, ReadyVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS, Autopilot
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.link import VehicleLink

CONFIRM_GRACE = 3.0
"""Vehicle s, after the commands' retries, to see each vehicle in its abort mode."""


def abort(
    s: Session,
    reason: str,
    connected: Mapping[str, ConnectedVehicle],
    ready: Mapping[str, ReadyVehicle],
    loop: FlightLoop | None,
) -> dict[str, AbortOutcome]:
    """Command the abort action to every connected vehicle that is armed or was armed by us
    (a vehicle that never took off is disarmed), keep streaming ticks to the others until
    each vehicle acknowledged and is seen in its mode (or its retries ran out), and return
    what happened to each. Ctrl-C is ignored meanwhile (it would leave vehicles unsure)."""
    s.console.done()
    s.event("abort", reason=reason, say=f"ABORT: {reason}")
    restore = None
    if threading.current_thread() is threading.main_thread():
        restore = signal.signal(signal.SIGINT, lambda *_: s.console.line("abort in progress: every vehicle is being commanded, please wait"))
    try:
        return _abort(s, connected, ready, loop)
    finally:
        if restore is not None:
            signal.signal(signal.SIGINT, restore)


def _confirmed(link: VehicleLink, autopilot: Autopilot, act: str) -> bool:
    if act == "disarm":
        return not link.state.armed
    return link.in_mode(AUTOPILOTS[autopilot].action_mode(act))


def _abort(s: Session, connected: Mapping[str, ConnectedVehicle], ready: Mapping[str, ReadyVehicle],
           loop: FlightLoop | None) -> dict[str, AbortOutcome]:
    if loop is not None:
        loop.watch(modes=False, tracking=False)
    action = s.opts.abort_action
    kw = s.command_options(ABORT_ATTEMPTS)
    out: dict[str, AbortOutcome] = {}
    cmds: dict[str, tuple[str, Autopilot, PendingCommand]] = {}
    for vid, c in connected.items():
        r = ready.get(vid)
        ap = r.autopilot if r is not None else c.autopilot
        if c.link.closed or ap is None:
            continue
        took_off = r is not None and r.took_off
        if not (c.link.state.armed or took_off or (r is not None and r.armed_by_us)):
            out[vid] = AbortOutcome("none")
            continue
        if not took_off:
            cmds[vid] = ("disarm", ap, c.link.disarm(**kw))
        else:
            cmds[vid] = (action, ap, c.link.set_mode(AUTOPILOTS[ap].action_mode(action), **kw))
    for vid, (act, _, _) in cmds.items():
        s.event("abort command", vid, action=act)
    budget = s.ack_wait(ABORT_ATTEMPTS)
    t0 = time.monotonic()

    def done() -> bool:
        for vid, (act, ap, cmd) in cmds.items():
            if cmd.done or _confirmed(connected[vid].link, ap, act):
                s.delivery.stop(vid)
        return all(cmd.done for _, _, cmd in cmds.values()) and all(
            _confirmed(connected[vid].link, ap, act) or not cmd.accepted for vid, (act, ap, cmd) in cmds.items())

    while not done() and time.monotonic() - t0 < budget + s.wall(CONFIRM_GRACE):
        s.delivery.tick(time.monotonic())  # the others keep their setpoints meanwhile
        s.delivery.pump(s.hub)
    for vid in connected:
        s.delivery.stop(vid)
    for vid, (act, ap, cmd) in cmds.items():
        link = connected[vid].link
        o = out[vid] = AbortOutcome(act, cmd, _confirmed(link, ap, act), link.state.mode)
        s.event("abort result", vid, say=f"  {vid}: {act}: {cmd.describe()}, {'confirmed' if o.confirmed else 'NOT confirmed'} (mode {o.mode})",
                **o.record())
    return out
