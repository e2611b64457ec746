"""One MAVLink command on its way: sent, retried, acknowledged or seen to take effect.

A :class:`PendingCommand` is the state of one COMMAND_LONG that a
:class:`~gcs_tau.mavlink.link.VehicleLink` sends and retries; the link matches the
vehicle's COMMAND_ACK to it and judges it by the vehicle's state where an ACK can be
lost. Times are seconds of ``time.monotonic()``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from gcs_tau.mavlink.dialect import enum_name, mavlink

MAV_RESULT_NAMES = {
    mavlink.MAV_RESULT_ACCEPTED: "accepted",
    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mavlink.MAV_RESULT_DENIED: "denied",
    mavlink.MAV_RESULT_UNSUPPORTED: "unsupported",
    mavlink.MAV_RESULT_FAILED: "failed",
    mavlink.MAV_RESULT_IN_PROGRESS: "in progress",
    6: "cancelled",
}


@dataclass
class PendingCommand:
    """A COMMAND_LONG waiting for its COMMAND_ACK (retried with ``confirmation`` + 1).

    ``effect`` (optional) tells from the vehicle's state whether the command has taken effect
    (the mode shown, armed, climbing). Over a lossy link the ACK of a command that worked can
    be lost, and its retry then refused by a vehicle already doing it (ArduPilot refuses a
    second NAV_TAKEOFF once in the air): the command is judged by the vehicle's state, not
    only by its ACK. It counts as done (``by_state``) as soon as the effect shows; a refusal
    of a *retry* is final only if the effect has not shown one more ``timeout`` later.
    """

    command: int
    params: tuple[float, ...]
    timeout: float
    attempts_max: int
    attempts: int = 0
    sent_at: float = 0.0
    result: int | None = None
    progress: int | None = None
    done: bool = False
    effect: Callable[[], bool] | None = None
    by_state: bool = False
    refused: int | None = None
    """The result of a refused retry, held until the effect shows or the grace ends."""

    @property
    def accepted(self) -> bool:
        return self.done and self.result == mavlink.MAV_RESULT_ACCEPTED

    @property
    def acknowledged(self) -> bool:
        """True when a COMMAND_ACK decided it (not the vehicle's state, not a timeout)."""
        return self.done and self.result is not None and not self.by_state

    def took_effect(self) -> bool:
        """The vehicle's state shows the command's effect (False without an ``effect``)."""
        return self.effect is not None and bool(self.effect())

    @property
    def name(self) -> str:
        return enum_name("MAV_CMD", self.command)

    @property
    def outcome(self) -> str:
        """``waiting`` (not done), ``shown`` (done by the vehicle's state, no COMMAND_ACK), ``unanswered``
        (no COMMAND_ACK to any try), or the MAV_RESULT in words (``accepted``, ``denied``, ...)."""
        if not self.done:
            return "waiting"
        if self.by_state:
            return "shown"
        return "unanswered" if self.result is None else MAV_RESULT_NAMES.get(self.result, str(self.result))

    def describe(self) -> str:
        """``MAV_CMD_X: accepted`` / ``...: denied`` / ``...: no COMMAND_ACK after N tries`` (the log's words)."""
        words = {"waiting": f"waiting ({self.attempts} sent)",
                 "shown": f"done (the vehicle shows it; no COMMAND_ACK to {self.attempts} tries)",
                 "unanswered": f"no COMMAND_ACK after {self.attempts} tries"}
        return f"{self.name}: {words.get(self.outcome, self.outcome)}"
