"""The settings of one flight a user gives (:class:`FlyOptions`, validated when built), the constants
nobody sets, and the limits resolved once from the plan (:class:`FlightLimits`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs_tau.core.errors import InputError, quoted
from gcs_tau.flight import setpoints as sp
from gcs_tau.mavlink.connection import validate_connection

ABORT_ACTIONS = ("hold", "land", "rtl")
END_ACTIONS = ("hold", "land")
PLAYBACKS = ("stream", "onboard")
LINK_LOSS_POLICIES = ("continue", "hold", "land")
"""What an on-board player does when it hears no GCS (docs/onboard.md)."""
LINK_LOSS_MIN = 3.0
"""Vehicle s: the shortest silence an on-board player takes for a lost link (three GCS HEARTBEATs)."""
"""How a plan reaches a vehicle: streamed setpoints, or played on board (docs/onboard.md)."""
MAX_WAIT_READY_S = 3600.0
"""Longest --wait-ready (s): an hour on the pad is past any boot."""

HOLD_SETTLE = 1.0
"""Vehicle s every vehicle must stay within the hold limit of its start before the epoch is fixed (one settled estimate)."""
SETTLE_TIME = 2.0
"""Vehicle s the goal is streamed after the arrival time, so a vehicle a little late still gets there before the end action."""
END_TIMEOUT = 60.0
"""Vehicle s to wait for every vehicle to land (end action land): a 30 m descent at PX4's/ArduPilot's 1 m/s default, twice."""
CONNECT_TIMEOUT = 15.0
"""Wall s for every vehicle's first HEARTBEAT (a radio link's first packets included)."""
ACK_TIMEOUT = 1.0
"""Vehicle s a vehicle may take to answer a command before it is sent again (at least twice the link's round trip)."""
COMMAND_ATTEMPTS = 8
"""Sends of a command before it counts as unanswered: 8 lost in a row at 20 % loss is 3e-6 (docs/user-guide.md section 5)."""
ABORT_ATTEMPTS = 8
"""Sends of an abort or end command, as :data:`COMMAND_ATTEMPTS`."""
MIN_WALL_TIMEOUT = 0.5
"""Wall s floor of every vehicle-time timeout: a stalled simulator at a high speedup is not link loss."""


def _number(name: str, value: object, *, positive: bool = False, low: float | None = None, high: float | None = None,
            what: str = "a finite number") -> float:
    """``value`` as a float, or ``InputError`` naming ``--name``."""
    flag = f"--{name.replace('_', '-')}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{flag}: expected a finite number, got {quoted(value)}")
    v = float(value)
    if (positive and not v > 0) or (low is not None and v < low) or (high is not None and v > high):
        raise InputError(f"{flag}: expected {what}, got {value!r}")
    return v


@dataclass(frozen=True)
class FlyOptions:
    """What a user sets for one flight (``gcs-tau fly`` flags; ``InputError`` naming the flag when
    built with a bad value). Durations in vehicle seconds.

    rate: setpoint rate (Hz, 1-50; None: chosen from the plan, :func:`gcs_tau.flight.rate.choose_rate`). abort_action: hold|land|rtl. end_action: hold|land. speedup:
    vehicle time / wall time (1 for real vehicles, ``--sim``'s speedup). start_tolerance: m, largest
    horizontal distance from the plan start before takeoff. min_battery: percent (0: no check).
    link_timeout: abort when a vehicle is silent this long. max_tracking_error: m, the abort limit
    (None: the mission's ``tracking_tolerance``, :class:`FlightLimits`). climb_timeout: arm, climb and
    hold within it. start_delay: the epoch this long after every vehicle holds. yaw: ``hold``,
    ``track`` or degrees from north. wait_ready: wait this long for every vehicle to be ready (0: only
    for the data the checks read). forward: pymavlink URLs every vehicle's MAVLink is relayed to.
    playback: ``stream`` or ``onboard`` for every vehicle (None: each as its fleet entry says;
    ``onboard`` plays the plan on board ArduPilot vehicles, PX4 ones stay streamed). on_link_loss:
    what an on-board player does once it heard no GCS for ``max(LINK_LOSS_MIN, link_timeout)`` s:
    ``continue`` (fly the certified plan to its end and hold), ``hold``, ``land``. attitude_rate: Hz
    (vehicle time, 0-50) of ATTITUDE, VFR_HUD and ATTITUDE_TARGET from arming on, into the ``.tlog``s, for a
    study of attitude and thrust (0, the default: ATTITUDE at 1 Hz, the others not asked for;
    :mod:`gcs_tau.flight.streamrates`).
    """

    rate: float | None = None
    abort_action: str = "hold"
    end_action: str = "hold"
    speedup: float = 1.0
    start_tolerance: float = 2.0
    min_battery: float = 30.0
    link_timeout: float = 2.0
    max_tracking_error: float | None = None
    climb_timeout: float = 90.0
    start_delay: float = 3.0
    yaw: str = "hold"
    wait_ready: float = 120.0
    forward: tuple[str, ...] = ()
    playback: str | None = None
    on_link_loss: str = "continue"
    attitude_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.rate is not None:
            _number("rate", self.rate, low=sp.MIN_RATE_HZ, high=sp.MAX_RATE_HZ,
                    what=f"a rate within {sp.MIN_RATE_HZ:g}-{sp.MAX_RATE_HZ:g} Hz")
        if self.abort_action not in ABORT_ACTIONS:
            raise InputError(f"--abort: expected one of {', '.join(ABORT_ACTIONS)}, got {quoted(self.abort_action)}")
        if self.end_action not in END_ACTIONS:
            raise InputError(f"--end: expected one of {', '.join(END_ACTIONS)}, got {quoted(self.end_action)}")
        for name in ("speedup", "start_tolerance", "link_timeout", "climb_timeout"):
            _number(name, getattr(self, name), positive=True, what="a positive number")
        _number("start_delay", self.start_delay, low=0.0, what="seconds >= 0")
        _number("min_battery", self.min_battery, low=0.0, high=100.0, what="a percentage 0-100")
        _number("wait_ready", self.wait_ready, low=0.0, high=MAX_WAIT_READY_S, what=f"seconds 0-{MAX_WAIT_READY_S:g}")
        _number("attitude_rate", self.attitude_rate, low=0.0, high=sp.MAX_RATE_HZ, what=f"a rate 0-{sp.MAX_RATE_HZ:g} Hz")
        if self.max_tracking_error is not None:
            _number("max_tracking_error", self.max_tracking_error, positive=True, what="a positive distance")
        if not isinstance(self.yaw, str):
            raise InputError(f"--yaw: expected text, got {quoted(self.yaw)}")
        if self.yaw not in ("hold", "track"):
            try:
                heading = float(self.yaw)
            except ValueError:
                heading = math.nan
            if not math.isfinite(heading):
                raise InputError(f"--yaw: expected hold, track or a heading in degrees, got {quoted(self.yaw)}")
        if self.on_link_loss not in LINK_LOSS_POLICIES:
            raise InputError(f"--on-link-loss: expected one of {', '.join(LINK_LOSS_POLICIES)}, got {quoted(self.on_link_loss)}")
        if self.playback not in (None, *PLAYBACKS):
            raise InputError(f"--playback: expected one of {', '.join(PLAYBACKS)}, got {quoted(self.playback)}")
        for url in self.forward:
            validate_connection(url, where="--forward")


@dataclass(frozen=True)
class FlightLimits:
    """The distance limits of one flight, resolved once (m): ``tracking`` the tracking error the
    monitor aborts above (``--max-tracking-error``, else the mission's ``tracking_tolerance``: the
    plan keeps every pair ``safe_distance + 2 * tracking_tolerance`` apart), ``hold`` how close every
    vehicle holds to its start before the synchronised start (half of ``tracking``)."""

    tracking: float
    hold: float
    tracking_from: str = "the mission's tracking_tolerance"
    """Where ``tracking`` comes from, as messages name it."""

    @classmethod
    def of(cls, opts: FlyOptions, tracking_tolerance: float) -> FlightLimits:
        if opts.max_tracking_error is not None:
            return cls(float(opts.max_tracking_error), 0.5 * float(opts.max_tracking_error), "--max-tracking-error")
        return cls(float(tracking_tolerance), 0.5 * float(tracking_tolerance))
