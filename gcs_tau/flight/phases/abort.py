"""Abort: the abort action to every armed vehicle (disarm when it never took off), retried until acknowledged."""

from __future__ import annotations

import time
from collections.abc import Mapping

from gcs_tau.flight.interrupt import hold_signals
from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.options import ACTION_MODE
from gcs_tau.flight.session import Session
from gcs_tau.flight.stream import pump_until_tick
from gcs_tau.flight.vehicle import AbortOutcome, ConnectedVehicle, ReadyVehicle
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.modes import Autopilot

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
    what happened to each. Ctrl-C, SIGTERM and SIGHUP are only said meanwhile (they would leave vehicles unsure)."""
    s.console.done()
    s.event("abort", reason=reason, say=f"ABORT: {reason}")
    # [issue 26 hook] Ctrl-C, SIGTERM, SIGHUP only said meanwhile
    with hold_signals(lambda label: s.console.line(f"{label}: abort in progress, not cut short: every vehicle is being commanded, please wait")):
        return _abort(s, connected, ready, loop)


def _confirmed(link: VehicleLink, autopilot: Autopilot, act: str) -> bool:
    if act == "disarm":
        return not link.state.armed
    return link.in_mode(ACTION_MODE[act][autopilot])


def _abort(s: Session, connected: Mapping[str, ConnectedVehicle], ready: Mapping[str, ReadyVehicle],
           loop: FlightLoop | None) -> dict[str, AbortOutcome]:
    if loop is not None:
        loop.watch_modes = loop.watch_tracking = False
    action = s.opts.abort_action
    kw = s.command_options(s.opts.abort_attempts)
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
            cmds[vid] = (action, ap, c.link.set_mode(ACTION_MODE[action][ap], **kw))
    for vid, (act, _, _) in cmds.items():
        s.event("abort command", vid, action=act)
    budget = s.ack_wait(s.opts.abort_attempts)
    t0 = time.monotonic()

    def stop_streaming(vid: str) -> None:
        r = ready.get(vid)
        if r is not None:
            r.stream.streaming = False

    def done() -> bool:
        for vid, (act, ap, cmd) in cmds.items():
            if cmd.done or _confirmed(connected[vid].link, ap, act):
                stop_streaming(vid)
        return all(cmd.done for _, _, cmd in cmds.values()) and all(
            _confirmed(connected[vid].link, ap, act) or not cmd.accepted for vid, (act, ap, cmd) in cmds.items())

    sched = loop.sched if loop is not None else None
    while not done() and time.monotonic() - t0 < budget + s.wall(CONFIRM_GRACE):
        if sched is not None:
            due = sched.due(time.monotonic())
            if due is not None:
                s.send_tick(*due)
        pump_until_tick(s.hub, sched)
    for vid in connected:
        stop_streaming(vid)
    for vid, (act, ap, cmd) in cmds.items():
        link = connected[vid].link
        o = out[vid] = AbortOutcome(act, cmd, _confirmed(link, ap, act), link.state.mode)
        s.event("abort result", vid, say=f"  {vid}: {act}: {cmd.describe()}, {'confirmed' if o.confirmed else 'NOT confirmed'} (mode {o.mode})",
                **o.record())
    return out
