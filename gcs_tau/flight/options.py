"""The settings of one flight (:class:`FlyOptions`), validated, and the limits derived from the plan."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from gcs_tau.core.errors import InputError, quoted
from gcs_tau.flight import setpoints as sp
from gcs_tau.mavlink.connection import validate_connection

ABORT_ACTIONS = ("hold", "land", "rtl")
MAX_WAIT_READY_S = 3600.0
"""Longest --wait-ready (s): an hour on the pad is past any boot."""
END_ACTIONS = ("hold", "land")


@dataclass(frozen=True)
class FlyOptions:
    """Settings of one flight. Durations in vehicle seconds unless marked wall.

    rate: setpoint rate (Hz, 1-50). abort_action: hold|land|rtl. end_action: hold|land.
    speedup: vehicle time / wall time (1 for real vehicles; the simulator's speedup).
    start_tolerance: max horizontal distance (m) of a vehicle from its plan start before
    takeoff. hold_tolerance: every vehicle within this distance (m) of its start before
    the synchronised start (None: half the tracking limit, :func:`hold_limit`). min_battery: percent (0 disables the check). link_timeout:
    abort when a vehicle has been silent this long. max_tracking_error: m, abort above
    it (None: the mission's ``tracking_tolerance``, :func:`tracking_limit`). climb_timeout:
    arm + climb + hold must be done within it. start_delay: epoch this far after every
    vehicle holds. settle_time: keep streaming the goal this long after the arrival
    time. end_timeout: wait for landing this long. connect_timeout: wall s. ack_timeout: how
    long a vehicle may take to answer a command (a retry waits at least twice the link's round
    trip in wall s, :meth:`gcs_tau.flight.session.Session.ack_timeout`). command_attempts,
    abort_attempts: sends of a command in all before it counts as unanswered (8: a command
    judged by the vehicle's state then fails at 20 % loss only when 8 sends in a row are
    lost, 3e-6; with 5, 3e-4 per command and vehicle, and a 5-vehicle flight in about 200
    aborted at takeoff; 8 sends of 1 s still fit ArduCopter's 10 s auto-disarm).
    yaw: ``hold`` (each vehicle keeps its heading), ``track`` or a heading in degrees.
    wait_ready: wait this long for every vehicle to be ready (GPS fix, EKF origin, position
    estimate, armable) before the checks; 0: only for the data the checks read.
    forward: pymavlink URLs every vehicle's MAVLink is relayed to (:mod:`gcs_tau.mavlink.forward`).
    """

    rate: float = sp.DEFAULT_RATE_HZ
    abort_action: str = "hold"
    end_action: str = "hold"
    speedup: float = 1.0
    start_tolerance: float = 2.0
    hold_tolerance: float | None = None
    hold_settle: float = 1.0
    min_battery: float = 30.0
    link_timeout: float = 2.0
    max_tracking_error: float | None = None
    climb_timeout: float = 90.0
    start_delay: float = 3.0
    settle_time: float = 2.0
    end_timeout: float = 60.0
    connect_timeout: float = 15.0
    ack_timeout: float = 1.0
    command_attempts: int = 8
    abort_attempts: int = 8
    yaw: str = "hold"
    wait_ready: float = 120.0
    forward: tuple[str, ...] = ()
    follow_vehicle_clock: bool = False
    """Let the mission clock follow the vehicles' clock when it falls behind (the simulated
    fleet, whose one clock pauses when its process is starved; real vehicles keep real
    time and each its own clock, so False for them)."""
    min_wall_timeout: float = 0.5
    """wall s: floor of every vehicle-time timeout, so that a stalled simulator at a high
    speedup is not mistaken for link loss."""

    def validate(self) -> FlyOptions:
        """Self, or ``InputError`` naming the bad option (every number finite and in range)."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", "float | None", "int") and value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise InputError(f"--{f.name.replace('_', '-')}: expected a finite number, got {quoted(value)}")
            elif f.type == "str" and not isinstance(value, str):
                raise InputError(f"--{f.name.replace('_', '-')}: expected text, got {quoted(value)}")
        try:
            sp.check_rate(self.rate)
        except ValueError as err:
            raise InputError(f"--rate: {err}") from None
        if self.abort_action not in ABORT_ACTIONS:
            raise InputError(f"--abort: expected one of {', '.join(ABORT_ACTIONS)}, got {quoted(self.abort_action)}")
        if self.end_action not in END_ACTIONS:
            raise InputError(f"--end: expected one of {', '.join(END_ACTIONS)}, got {quoted(self.end_action)}")
        if not self.speedup > 0:
            raise InputError(f"--speedup: expected a positive number, got {self.speedup!r}")
        for name in ("start_tolerance", "hold_tolerance", "link_timeout", "climb_timeout", "ack_timeout"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise InputError(f"--{name.replace('_', '-')}: expected a positive number, got {getattr(self, name)!r}")
        for url in self.forward:
            validate_connection(url, where="--forward")
        if not 0 <= self.wait_ready <= MAX_WAIT_READY_S:
            raise InputError(f"--wait-ready: expected seconds 0-{MAX_WAIT_READY_S:g}, got {self.wait_ready!r}")
        if not 0 <= self.min_battery <= 100:
            raise InputError(f"--min-battery: expected a percentage 0-100, got {self.min_battery!r}")
        if self.max_tracking_error is not None and not self.max_tracking_error > 0:
            raise InputError(f"--max-tracking-error: expected a positive distance, got {self.max_tracking_error!r}")
        if self.yaw not in ("hold", "track"):
            try:
                heading = float(self.yaw)
            except ValueError:
                heading = math.nan
            if not math.isfinite(heading):
                raise InputError(f"--yaw: expected hold, track or a heading in degrees, got {quoted(self.yaw)}")
        return self


def tracking_limit(opts: FlyOptions, tracking_tolerance: float) -> float:
    """The tracking-error abort limit (m) of a flight: ``--max-tracking-error`` when given, else
    the mission's ``tracking_tolerance`` (the plan keeps every pair ``safe_distance + 2 *
    tracking_tolerance`` apart, so vehicles within it of their plans keep ``safe_distance``)."""
    if opts.max_tracking_error is not None:
        return float(opts.max_tracking_error)
    return float(tracking_tolerance)


def hold_limit(opts: FlyOptions, tracking_tolerance: float) -> float:
    """How close (m) every vehicle must hold to its start before the synchronised start:
    ``hold_tolerance`` when given, else half the tracking limit (:func:`tracking_limit`), so
    that each vehicle starts with at least half the error the monitor aborts on in hand (a
    stack whose estimate wanders more needs a mission with a larger ``tracking_tolerance``)."""
    if opts.hold_tolerance is not None:
        return float(opts.hold_tolerance)
    return 0.5 * tracking_limit(opts, tracking_tolerance)
