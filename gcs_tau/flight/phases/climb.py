"""Arm and climb: GUIDED (ArduPilot), arm every vehicle (one refuses: nobody takes off), take off
to the start altitudes, then stream the starts (PX4: OFFBOARD once it streams) until every vehicle holds."""

from __future__ import annotations

import gc
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from gcs_tau.core.errors import FlightAborted
from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.monitor import Sample
from gcs_tau.flight.options import HOLD_SETTLE
from gcs_tau.flight.phases.climbwatch import ClimbWatch
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.vehicle import ReadyVehicle
from gcs_tau.flight.wording import arming_failure, mode_not_shown, mode_refused, offboard_refused, takeoff_refused
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.dialect import mavlink

CLIMBED_WITHIN = 1.0
"""m: a vehicle this close to its start altitude gets its start as setpoints."""
SHOWN_WITHIN = 3.0
"""Vehicle s an accepted mode change or arming has to show in the HEARTBEAT (see :func:`wait_shown`)."""
SHOWN_HEARTBEATS = 2
"""HEARTBEATs received after it (and after :data:`SHOWN_WITHIN`) that do not show it before it counts as not done."""
SHOWN_WITHIN_MAX = 6.0
"""Vehicle s: the longest :func:`wait_shown` waits for those HEARTBEATs (armed vehicles disarm after 10 s on the ground)."""
ARM_RETRIES = 5
"""Arming answered MAV_RESULT_TEMPORARILY_REJECTED ("retrying later should work", MAVLink) is
tried again this many times, :data:`ARM_RETRY_WAIT` apart: PX4 1.15 SIH, ready for seconds,
at times answers one arming so (measured, in a fleet booted a minute before), and after a
landing it refused for more than 4 s ("Preflight Fail: horizontal velocity unstable"). Not
more: the vehicles already armed disarm themselves after 10 s on the ground (ArduCopter
DISARM_DELAY, PX4 COM_DISARM_PRFLT)."""
ARM_RETRY_WAIT = 1.0
"""Vehicle s between arming retries."""


def wait_shown(s: Session, vehicles: Sequence[ReadyVehicle], shown: Callable[[ReadyVehicle], bool]) -> None:
    """Pump the links until an accepted change shows in the HEARTBEAT of every one of ``vehicles``
    (``shown(vehicle)``), or after :data:`SHOWN_WITHIN` vehicle s each vehicle not showing it sent
    :data:`SHOWN_HEARTBEATS` HEARTBEATs since, or :data:`SHOWN_WITHIN_MAX` passed. A change is
    judged by HEARTBEATs received, not by their absence: on a lossy link (20 % loss measured in a
    test) the three HEARTBEATs of 3 s, the one at the change included, can all be lost."""
    base = {v.id: v.link.state.heartbeats for v in vehicles}
    clock = s.vehicle_clock()
    start = clock()

    def judged() -> bool:
        if all(shown(v) for v in vehicles):
            return True
        return clock() - start >= SHOWN_WITHIN and all(
            shown(v) or v.link.state.heartbeats - base[v.id] >= SHOWN_HEARTBEATS for v in vehicles)

    s.wait(judged, SHOWN_WITHIN_MAX)


def may_be_armed(armed_shown: bool, arming: PendingCommand) -> bool:
    """Whether a vehicle sent ``arming`` may be armed, so that a refused flight disarms it (a disarmed vehicle
    accepts a disarm, ArduPilot and PX4 alike): its last HEARTBEAT shows it armed (``armed_shown``), it accepted
    the arming (its HEARTBEAT showing it may be on its way), or no COMMAND_ACK answered it (a try may still be on
    its way, and a vehicle acts on it when it arrives). Not one that refused the arming and shows itself disarmed."""
    return armed_shown or arming.accepted or not arming.acknowledged


def arm_and_take_off(s: Session, vehicles: Mapping[str, ReadyVehicle]) -> None:
    """ArduPilot to GUIDED, arm all, take off to the start altitudes.

    ``Refused`` when a mode change or an arming is refused (every vehicle disarmed again:
    nobody takes off); ``FlightAborted`` when a takeoff is refused."""
    s.phase = "arm"
    # long-lived objects (modules, plan, setpoint tables) out of the collector's way while nothing streams
    # yet: a full collection blocks ~0.1 s (several times that on a loaded machine), a gap a PX4 vehicle
    # in OFFBOARD may take for a lost stream (COM_OF_LOSS_T 1 s: 0.25 wall s at speedup 4)
    gc.collect()
    gc.freeze()
    kw = s.command_options()
    clock = s.vehicle_clock()
    # the mode an autopilot must be in before arming (ArduPilot: GUIDED, it takes off with NAV_TAKEOFF there only)
    guided = [(v, v.ap.arming_mode, v.link.set_mode(v.ap.arming_mode, **kw)) for v in vehicles.values() if v.ap.arming_mode is not None]
    s.hub.wait_commands([c for _, _, c in guided], timeout=s.ack_wait())
    refused = [mode_refused(v.id, m, c) for v, m, c in guided if not c.accepted]
    if not refused and guided:
        want = {v.id: m for v, m, _ in guided}
        shown_from = clock()
        wait_shown(s, [v for v, _, _ in guided], lambda v: v.link.in_mode(want[v.id]))
        refused = [mode_not_shown(v.id, m, v.link.state.mode, clock() - shown_from) for v, m, _ in guided if not v.link.in_mode(m)]
    if refused:
        raise Refused("mode change refused, nothing armed: " + "; ".join(refused))
    arm_sent = clock()
    arms = [(v, v.link.arm(**kw)) for v in vehicles.values()]
    for v, _ in arms:
        v.armed_by_us = True
    s.event("arm", say="arming every vehicle")
    s.hub.wait_commands([c for _, c in arms], timeout=s.ack_wait())
    for _ in range(ARM_RETRIES):
        busy = [i for i, (_, c) in enumerate(arms) if c.done and c.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
        if not busy:
            break
        ids = [arms[i][0].id for i in busy]
        s.event("arm retry", say=f"arming temporarily rejected by {', '.join(ids)}: trying again in {ARM_RETRY_WAIT:g} s", vehicles=ids)
        s.wait(lambda: False, ARM_RETRY_WAIT)
        for i in busy:
            arms[i] = (arms[i][0], arms[i][0].link.arm(**kw))
        s.hub.wait_commands([arms[i][1] for i in busy], timeout=s.ack_wait())
    wait_shown(s, [v for v, c in arms if c.accepted], lambda v: v.link.state.armed)
    bad = [(v, c) for v, c in arms if not (c.accepted and v.link.state.armed)]
    if bad:
        waited = clock() - arm_sent
        why = "; ".join(arming_failure(v.id, c, armed=v.link.state.armed, waited=waited, ap=v.ap,
                                       statustext=v.link.state.statustexts[-1] if v.link.state.statustexts else None) for v, c in bad)
        s.event("arm refused", say=f"arming refused: {why}; disarming every vehicle, none takes off", detail=why)
        disarms = [v.link.disarm(by_state=v.link.state.armed, **kw) for v, c in arms if may_be_armed(v.link.state.armed, c)]
        s.hub.wait_commands(disarms, timeout=s.ack_wait())
        s.wait(lambda: not any(v.link.state.armed for v in vehicles.values()), SHOWN_WITHIN)
        for v in vehicles.values():
            v.armed_by_us = v.link.state.armed
        raise Refused(f"arming refused, no vehicle took off: {why}")
    s.event("armed", say="every vehicle armed")
    # take off vertically to the start altitude
    s.phase = "climb"
    takeoffs = []
    for v in vehicles.values():
        takeoffs.append((v, v.link.takeoff(v.takeoff_alt, **kw)))
        v.took_off = True
    s.event("takeoff", say="taking off to the start altitudes", targets={v.id: v.takeoff_alt for v, _ in takeoffs})
    s.hub.wait_commands([c for _, c in takeoffs], timeout=s.ack_wait())
    bad_takeoffs = [takeoff_refused(v.id, c, v.takeoff_alt) for v, c in takeoffs if not c.accepted]
    if bad_takeoffs:
        raise FlightAborted("takeoff refused: " + "; ".join(bad_takeoffs))


def climb_to_start(loop: FlightLoop) -> None:
    """Stream each vehicle's start once it is near the start altitude (PX4: OFFBOARD after
    a second of it) until every vehicle follows setpoints and holds within the hold limit (``Session.limits.hold``)
    of its start for :data:`gcs_tau.flight.options.HOLD_SETTLE`; ``FlightAborted`` as soon as a vehicle will not hold
    (:mod:`gcs_tau.flight.holdwatch`), or after ``climb_timeout``."""
    s = loop.s
    vehicles = loop.vehicles
    kw = s.command_options()
    offboard_cmds: dict[str, PendingCommand] = {}
    streaming_since: dict[str, float] = {}
    clock = s.vehicle_clock()  # vehicle s: a PX4 stream and the hold are timed as the vehicles see them
    watch = ClimbWatch(s, vehicles, clock())  # [issue 26 hook] a hold that cannot pass is called early, explained

    def climbed(v: ReadyVehicle) -> bool:
        p = v.link.state.position
        return p is not None and abs(p.alt - v.takeoff_alt) <= CLIMBED_WITHIN

    def holding() -> bool:
        now = clock()
        for v in vehicles.values():
            if not s.delivery.delivering(v.id) and climbed(v):
                s.delivery.hold_start(v.id)
                streaming_since[v.id] = now
                s.event("holding start", v.id)
            lead = v.ap.stream_before_offboard
            if (lead is not None and s.delivery.delivering(v.id) and not v.offboard and v.id not in offboard_cmds
                    and now - streaming_since[v.id] >= lead):
                offboard_cmds[v.id] = v.link.set_mode(v.ap.offboard_mode, **kw)
            if lead is None and s.delivery.delivering(v.id):  # in its offboard mode since before arming
                v.offboard = v.offboard or v.link.in_mode(v.ap.offboard_mode)
            cmd = offboard_cmds.get(v.id)
            if cmd is not None and v.link.in_mode(v.ap.offboard_mode):
                v.offboard = True
            if cmd is not None and cmd.done and not cmd.accepted:
                raise FlightAborted(offboard_refused(v.id, v.ap.offboard_mode, cmd, now - streaming_since[v.id] if v.id in streaming_since else None))
        watch.check(now)  # FlightAborted: a vehicle will not hold, or the climb timed out (explained)
        return all(v.offboard and _near_start(s.telemetry[v.id].latest, v, s.limits.hold) for v in vehicles.values())

    settled_since: float | None = None

    def settled() -> bool:
        nonlocal settled_since
        if holding():
            if settled_since is None:
                settled_since = clock()
            return clock() - settled_since >= HOLD_SETTLE
        settled_since = None
        return False

    loop.run(settled, s.opts.climb_timeout, "climb to the start points and hold there")
    s.event("all holding", say=f"every vehicle holds within {s.limits.hold:g} m of its start", within_m=s.limits.hold)


def _near_start(latest: Sample | None, v: ReadyVehicle, tolerance: float) -> bool:
    """True when the vehicle's latest position is within ``tolerance`` (m) of its start."""
    return latest is not None and float(np.linalg.norm(latest.pos - v.plan.start)) <= tolerance
