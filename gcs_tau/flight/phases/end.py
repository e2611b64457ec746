"""The end: every vehicle switched to the end action's mode (hold or land), landing awaited."""

from __future__ import annotations

from gcs_tau.core.errors import FlightAborted
from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.options import ABORT_ATTEMPTS, END_TIMEOUT
from gcs_tau.flight.wording import end_not_performed, landing_timeout
from gcs_tau.mavlink.dialect import mavlink

SWITCH_TIMEOUT = 10.0
"""Vehicle s for every vehicle to acknowledge and show the end action's mode."""


def end(loop: FlightLoop) -> None:
    """Command the end action, stop streaming to each vehicle once it switched, wait for
    the modes (``FlightAborted`` naming those not switched) and, for ``land``, the landing."""
    s = loop.s
    vehicles = loop.vehicles
    s.phase = "end"
    action = s.opts.end_action
    modes = {vid: v.ap.action_mode(action) for vid, v in vehicles.items()}
    loop.after_tick()  # a command to every vehicle (tens of ms at 200 vehicles) delays no tick
    cmds = {vid: v.link.set_mode(modes[vid], **s.command_options(ABORT_ATTEMPTS)) for vid, v in vehicles.items()}
    loop.watch(modes=False)
    s.event("end", say=f"end action: {action}", action=action)

    def switched() -> bool:
        for vid, v in vehicles.items():
            if s.delivery.delivering(vid) and (v.link.in_mode(modes[vid]) or cmds[vid].done):
                s.delivery.stop(vid)
        return all(c.done for c in cmds.values()) and all(v.link.in_mode(modes[vid]) for vid, v in vehicles.items())

    try:
        loop.run(switched, SWITCH_TIMEOUT, f"end action {action}")
    except FlightAborted as err:
        if not err.reason.startswith("timeout"):
            raise
    for vid in vehicles:
        s.delivery.stop(vid)
    for vid, v in vehicles.items():
        s.event("end action", vid, command=cmds[vid].describe(), mode=v.link.state.mode)
    bad = [end_not_performed(vid, action, modes[vid], cmds[vid], v.link.state.mode) for vid, v in vehicles.items() if not v.link.in_mode(modes[vid])]
    if bad:
        raise FlightAborted("end action not performed: " + "; ".join(bad))
    if action == "land":
        s.phase = "landing"
        def airborne() -> dict[str, str]:
            return {vid: v.link.state.mode for vid, v in vehicles.items()
                    if v.link.state.armed and v.link.state.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND}

        try:
            loop.run(lambda: not airborne(), END_TIMEOUT, "landing")
        except FlightAborted as err:
            if not err.reason.startswith("timeout"):
                raise
            raise FlightAborted(landing_timeout(END_TIMEOUT, airborne())) from None
        s.event("landed", say="every vehicle landed")
