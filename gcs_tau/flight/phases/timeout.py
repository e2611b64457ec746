"""How long a vehicle goes on following gcs-tau's last setpoint once gcs-tau falls silent (killed,
crashed, its link lost): at most :data:`LOSS_STOP_S` during the flight, the vehicle's own value put
back at the end.

Each autopilot names the parameter
(:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.setpoint_timeout_param`). ArduCopter 4.6 in
GUIDED moves its target on with the last setpoint's velocity *and acceleration* every loop until
``GUID_TIMEOUT`` (3 s by default) passed without a new one: with ``fly`` SIGKILLed 1.2 s into a climb
(0.8 m/s, 1.2 m/s^2 up) a real ArduCopter SITL reached 5 m/s and stopped 13.8 m higher, above the
geofence; another, on a descending leg, 1.2 m above the ground (docs/simulator.md, "Real stacks
without a ground station"). PX4 leaves OFFBOARD ``COM_OF_LOSS_T`` (1 s) after the last setpoint.
"""

from __future__ import annotations

from collections.abc import Mapping

from gcs_tau.flight.session import Session
from gcs_tau.flight.vehicle import ConnectedVehicle, ReadyVehicle
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.params import ParamClient, ParamRequest

LOSS_STOP_S = 1.0
"""s (vehicle time): the longest a vehicle follows the last setpoint after gcs-tau fell silent: PX4's
``COM_OF_LOSS_T`` default, four setpoint periods at the slowest rate ArduCopter is streamed
(:attr:`~gcs_tau.mavlink.autopilots.base.AutopilotType.min_setpoint_hz`, 4 Hz). Followed for 1 s, a
setpoint at the mission's limits moves its target ``vmax + amax / 2`` m on; for 3 s, ``3 vmax + 4.5 amax``."""
PARAM_TIMEOUT, PARAM_ATTEMPTS = 1.5, 4
"""Wall s a read or write waits for its PARAM_VALUE before it is sent again (a radio shared by many
vehicles holds an answer up to ~1 s in its queue), and how many times it is sent."""
WAIT = (PARAM_ATTEMPTS + 1) * PARAM_TIMEOUT
"""Wall s the reads, then the writes, are waited for at most."""


def bound_setpoint_timeouts(s: Session, vehicles: Mapping[str, ReadyVehicle]) -> None:
    """Before arming: read every vehicle's setpoint timeout and set it to :data:`LOSS_STOP_S` where it
    is longer, remembering its own value for :func:`restore_setpoint_timeouts` (``s.timeouts_set``).
    Event ``setpoint timeout`` per vehicle (``param``, ``was`` and ``now`` s; ``error`` when unread or
    not written: the vehicle then keeps its own, said on the console)."""
    clients = {vid: ParamClient(v.link) for vid, v in vehicles.items()}
    try:
        params = {vid: v.ap.setpoint_timeout_param for vid, v in vehicles.items()}
        reads = {vid: c.read(params[vid], timeout=PARAM_TIMEOUT, attempts=PARAM_ATTEMPTS) for vid, c in clients.items()}
        _wait(s, clients, WAIT)
        types = {vid: req.answered_type or mavlink.MAV_PARAM_TYPE_REAL32 for vid, req in reads.items()}
        writes: dict[str, ParamRequest] = {}
        for vid, req in reads.items():
            if req.value is not None and req.value > LOSS_STOP_S:
                writes[vid] = clients[vid].write(params[vid], LOSS_STOP_S, types[vid], timeout=PARAM_TIMEOUT, attempts=PARAM_ATTEMPTS)
        _wait(s, clients, WAIT)
        changed: dict[tuple[str, float], list[str]] = {}
        kept: list[str] = []
        for vid, req in reads.items():
            w = writes.get(vid)
            if req.value is None:
                s.event("setpoint timeout", vid, param=params[vid], error="no PARAM_VALUE")
                kept.append(f"{vid} ({params[vid]} not read)")
            elif w is None:
                s.event("setpoint timeout", vid, param=params[vid], was=req.value, now=req.value)
            elif w.ok:
                s.timeouts_set[vid] = (params[vid], req.value, types[vid])
                s.event("setpoint timeout", vid, param=params[vid], was=req.value, now=LOSS_STOP_S)
                changed.setdefault((params[vid], req.value), []).append(vid)
            else:
                s.event("setpoint timeout", vid, param=params[vid], was=req.value, now=w.value, error="not written")
                kept.append(f"{vid} ({params[vid]} {req.value:g} s: not written)")
        for (name, was), vids in changed.items():
            s.console.line(f"  {name} {was:g} -> {LOSS_STOP_S:g} s for the flight (put back at its end): {_named(vids)}")
        if kept:
            s.console.line(f"  if gcs-tau falls silent these follow the last setpoint for their own timeout: {', '.join(kept)}")
    finally:
        for c in clients.values():
            c.close()


def restore_setpoint_timeouts(s: Session, vehicles: Mapping[str, ConnectedVehicle], timeout: float) -> None:
    """At the end: every timeout :func:`bound_setpoint_timeouts` changed put back, answers awaited up to
    ``timeout`` wall s; event ``setpoint timeout restored`` per vehicle (``ok``). Never raises for a
    vehicle that does not answer."""
    todo = {vid: t for vid, t in s.timeouts_set.items() if vid in vehicles}
    if not todo:
        return
    clients = {vid: ParamClient(vehicles[vid].link) for vid in todo}
    try:
        writes = {vid: clients[vid].write(name, value, ptype, timeout=PARAM_TIMEOUT, attempts=PARAM_ATTEMPTS)
                  for vid, (name, value, ptype) in todo.items()}
        _wait(s, clients, timeout)
        for vid, w in writes.items():
            s.event("setpoint timeout restored", vid, param=todo[vid][0], value=todo[vid][1], ok=w.ok)
    finally:
        for c in clients.values():
            c.close()
    s.timeouts_set.clear()


def _named(vids: list[str]) -> str:
    return ", ".join(vids) if len(vids) <= 8 else f"{len(vids)} vehicles ({', '.join(vids[:3])}, ...)"


def _wait(s: Session, clients: Mapping[str, ParamClient], timeout: float) -> None:
    s.hub.wait_until(lambda: all(c.all_done() for c in clients.values()), timeout)
