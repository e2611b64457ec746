"""The refusal and abort messages of the flight phases (pure): each names the vehicle, what failed
in the user's words, the figure against its limit and what to do. One line each; a message's
beginning is stable (tests, docs and scripts match on it). The checks', monitor's, hold's and link
budget's messages are built next to their judgement (:mod:`.checks`, :mod:`.monitor`,
:mod:`.holdwatch`, :mod:`.budget`)."""

from __future__ import annotations

from gcs_tau.mavlink.autopilots.base import AutopilotType
from gcs_tau.mavlink.command import PendingCommand

SLOW_LINK_REMEDY = ("a faster or less lossy link, fewer vehicles per link, a lower setpoint rate (--rate), "
                    "or the link's measured --link-capacity so that the budget refuses a link this slow")
"""What helps when commands take too many tries to be answered."""
REFUSED_REMEDY = "fix what the vehicle reports (its messages are in the log), then fly again"
"""What helps when a vehicle refuses a command."""


def tries(cmd: PendingCommand) -> str:
    """``2 of 3 tries`` (the tries sent against the most the link sends)."""
    return f"{cmd.attempts} of {cmd.attempts_max} {'try' if cmd.attempts_max == 1 else 'tries'}"


def answer(cmd: PendingCommand) -> str:
    """How the vehicle answered ``cmd``, in words, with its tries: ``denied after 1 try`` /
    ``no answer (COMMAND_ACK) to 3 of 3 tries, 1.5 s each`` / ``done (no COMMAND_ACK; the vehicle shows it)``."""
    words = {"waiting": f"still unanswered after {tries(cmd)}",
             "shown": f"done (the vehicle shows it; no COMMAND_ACK to {tries(cmd)})",
             "unanswered": f"no answer (COMMAND_ACK) to {tries(cmd)}, {cmd.timeout:g} s each"}
    return words.get(cmd.outcome, f"{cmd.outcome} after {cmd.attempts} {'try' if cmd.attempts == 1 else 'tries'}")


def _remedy(cmd: PendingCommand) -> str:
    return SLOW_LINK_REMEDY if cmd.result is None else REFUSED_REMEDY


def mode_refused(vid: str, mode: str, cmd: PendingCommand) -> str:
    """A mode change before arming the vehicle did not accept."""
    return f"{vid}: mode change to {mode} {answer(cmd)}; to fly: {_remedy(cmd)}"


def mode_not_shown(vid: str, mode: str, now: str, waited: float) -> str:
    """A mode change accepted but not shown in the HEARTBEAT within ``waited`` vehicle s."""
    return (f"{vid}: mode change to {mode} accepted but still in {now} after {waited:.1f} s; "
            f"to fly: {REFUSED_REMEDY}")


def arming_failure(vid: str, cmd: PendingCommand, *, armed: bool, statustext: str | None, waited: float,
                   ap: AutopilotType | None) -> str:
    """Why ``vid`` is not armed ``waited`` vehicle s after arming was first sent: it refused (or
    never answered), or it accepted and then disarmed itself on the ground, armed too long while
    the arming of the fleet took its tries (``ap``'s auto disarm, e.g. ArduCopter DISARM_DELAY)."""
    said = f" (it said: {statustext})" if statustext else ""
    if cmd.accepted and not armed:
        limit = ap.auto_disarm() if ap is not None else "its auto disarm, 10 s by default"
        longer = f", or a longer {ap.auto_disarm_param}" if ap is not None else ""
        return (f"{vid}: arming was accepted but the vehicle disarmed itself on the ground (auto disarm: armed too long "
                f"before takeoff, which waits for the slowest arming of the fleet; {waited:.1f} s since arming was sent, "
                f"arming took {tries(cmd)}, limit {limit}){said}; to fly: {SLOW_LINK_REMEDY}{longer}")
    return f"{vid}: arming {answer(cmd)}{said}; to fly: {_remedy(cmd)}"


def takeoff_refused(vid: str, cmd: PendingCommand, altitude: float) -> str:
    """A takeoff to ``altitude`` (m AMSL) the vehicle did not accept."""
    return f"{vid}: takeoff to {altitude:.1f} m AMSL {answer(cmd)}; to fly: {_remedy(cmd)}"


def offboard_refused(vid: str, mode: str, cmd: PendingCommand, streamed: float | None) -> str:
    """The switch to the mode that follows setpoints (``mode``) refused after ``streamed`` vehicle s
    of setpoints (None: entered before arming)."""
    figure = f" after {streamed:.1f} s of setpoints" if streamed is not None else ""
    return (f"{vid}: switch to {mode} (following the plan's setpoints) {answer(cmd)}{figure}; "
            f"to fly: {_remedy(cmd)}")


def end_not_performed(vid: str, action: str, mode: str, cmd: PendingCommand, now: str) -> str:
    """The end action's mode change not shown (``now`` the mode the vehicle shows)."""
    return (f"{vid}: end action {action} (mode {mode}) {answer(cmd)}, the vehicle is in {now}; "
            f"take control of it (the pilot's radio or another ground station) and bring it down")


def left_mode(mode: str, now: str) -> str:
    """A vehicle that left the mode that follows setpoints during the flight (the monitor puts its id first)."""
    return (f"left {mode} (now {now}): it no longer follows the plan (its pilot, a failsafe or its autopilot "
            f"switched it; {mode} required); read its messages in the log before flying again")


def disarmed_in_flight(now: str) -> str:
    """A vehicle that took off and is no longer armed (the monitor puts its id first)."""
    return (f"disarmed in flight (now {now}; armed required until the end): a crash, a failsafe or its pilot; "
            f"inspect the vehicle and read its messages in the log before flying again")


def landing_timeout(timeout: float, airborne: dict[str, str]) -> str:
    """The landing not seen within ``timeout`` vehicle s; ``airborne`` the vehicles still armed and
    not on the ground, with the mode each shows."""
    who = ", ".join(f"{vid} (mode {mode})" for vid, mode in airborne.items())
    return (f"timeout: landing not done within {timeout:g} s: still armed in the air: {who}; "
            f"watch them land, or take control of them (the pilot's radio or another ground station)")
