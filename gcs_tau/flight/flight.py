"""Flying a verified plan over MAVLink: checks, arm and climb, synchronised start,
setpoint streaming on one mission clock, live monitoring, abort, end, flight log.

The pure parts (no I/O, unit-tested) come first: :class:`MissionClock`,
:class:`TickScheduler`, :func:`preflight_checks`, :func:`assess` (the live monitor),
:func:`timing_stats`. :class:`Flight` wires them to the links (:mod:`gcs_tau.mavlink.link`)
and the log (:mod:`gcs_tau.flight.log`); :func:`fly` and :func:`fly_sim` are the
entry points the CLI and the fleet tests use.

Clocks. Everything the vehicles do is expressed in *vehicle time* (seconds as the
vehicle's own clock counts them). For real vehicles that is the wall clock; against
the simulated fleet with ``speedup`` S the vehicles' time runs S times faster, so the
mission clock does too: ``mission_time = (monotonic() - epoch) * S``. Setpoint ticks
are at mission times ``k / rate`` exactly (no accumulated sleep drift); a tick that is
missed is skipped, never sent late in a burst. Only COMMAND_ACK waits are in wall
seconds (they measure the link, not the vehicle).

Sequence of :meth:`Flight.run` (issue 5): verify -> connect (heartbeat, autopilot,
SET_MESSAGE_INTERVAL, home and EKF origin) -> pre-flight checks of every vehicle
-> confirmation -> ArduPilot to GUIDED, arm all (one refuses: disarm all, nobody takes
off) -> NAV_TAKEOFF to the start altitude -> position setpoints at the start (PX4:
streaming first, then OFFBOARD) -> every vehicle within ``hold_tolerance`` of its start
-> epoch ``start_delay`` ahead -> stream the plan -> end action. Any abort condition
sends the abort action to every armed vehicle, retried until acknowledged.
"""

from __future__ import annotations

import gc
import json
import math
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from gcs_tau import __version__
from gcs_tau.core import geo
from gcs_tau.core.errors import FlightAborted, InputError
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.log import FlightLog, Track, compute_summary
from gcs_tau.mavlink.dialect import mavlink, message_id
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import STREAM_RATES_HZ, LinkError, PendingCommand, VehicleLink
from gcs_tau.mavlink.messages import local_ned_message, type_mask
from gcs_tau.mavlink.modes import HOLD_MODE, LAND_MODE, OFFBOARD_MODE, RTL_MODE
from gcs_tau.mavlink.state import VehicleState

Array = NDArray[np.float64]

ABORT_ACTIONS = ("hold", "land", "rtl")
END_ACTIONS = ("hold", "land")
ACTION_MODE = {"hold": HOLD_MODE, "land": LAND_MODE, "rtl": RTL_MODE}


# =========================================================================== options


@dataclass(frozen=True)
class FlyOptions:
    """Settings of one flight. Durations in vehicle seconds unless marked wall.

    rate: setpoint rate (Hz, 1-50). abort_action: hold|land|rtl. end_action: hold|land.
    speedup: vehicle time / wall time (1 for real vehicles; the simulator's speedup).
    start_tolerance: max horizontal distance (m) of a vehicle from its plan start before
    takeoff. hold_tolerance: every vehicle within this distance (m) of its start before
    the synchronised start. min_battery: percent (0 disables the check). link_timeout:
    abort when a vehicle has been silent this long. max_tracking_error: m, abort above
    it (None: derived from the plan, :func:`default_tracking_limit`). climb_timeout:
    arm + climb + hold must be done within it. start_delay: epoch this far after every
    vehicle holds. settle_time: keep streaming the goal this long after the arrival
    time. end_timeout: wait for landing this long. connect_timeout, ack_timeout: wall s.
    yaw: ``hold`` (each vehicle keeps its heading), ``track`` or a heading in degrees.
    """

    rate: float = sp.DEFAULT_RATE_HZ
    abort_action: str = "hold"
    end_action: str = "hold"
    speedup: float = 1.0
    start_tolerance: float = 2.0
    hold_tolerance: float = 0.5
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
    command_attempts: int = 3
    abort_attempts: int = 5
    yaw: str = "hold"
    follow_vehicle_clock: bool = False
    """Let the mission clock follow the vehicles' clock when it falls behind (the simulated
    fleet, whose one clock pauses when its process is starved; real vehicles keep real
    time and each its own clock, so False for them)."""
    min_wall_timeout: float = 0.5
    """wall s: floor of every vehicle-time timeout, so that a stalled simulator at a high
    speedup is not mistaken for link loss."""

    def validate(self) -> FlyOptions:
        """Self, or ``InputError`` naming the bad option."""
        try:
            sp.check_rate(self.rate)
        except ValueError as err:
            raise InputError(f"--rate: {err}") from None
        if self.abort_action not in ABORT_ACTIONS:
            raise InputError(f"--abort: expected one of {', '.join(ABORT_ACTIONS)}, got {self.abort_action!r}")
        if self.end_action not in END_ACTIONS:
            raise InputError(f"--end: expected one of {', '.join(END_ACTIONS)}, got {self.end_action!r}")
        if not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise InputError(f"--speedup: expected a positive number, got {self.speedup!r}")
        for name in ("start_tolerance", "hold_tolerance", "link_timeout", "climb_timeout", "ack_timeout"):
            if not getattr(self, name) > 0:
                raise InputError(f"--{name.replace('_', '-')}: expected a positive number, got {getattr(self, name)!r}")
        if not 0 <= self.min_battery <= 100:
            raise InputError(f"--min-battery: expected a percentage 0-100, got {self.min_battery!r}")
        if self.max_tracking_error is not None and not self.max_tracking_error > 0:
            raise InputError(f"--max-tracking-error: expected a positive distance, got {self.max_tracking_error!r}")
        if self.yaw not in ("hold", "track"):
            try:
                float(self.yaw)
            except ValueError:
                raise InputError(f"--yaw: expected hold, track or a heading in degrees, got {self.yaw!r}") from None
        return self


def default_tracking_limit(plan_min_separation: float, safe_distance: float) -> float:
    """Tracking-error abort limit (m) implied by the plan.

    If every vehicle stays within ``e`` of its plan, two vehicles are never closer than
    ``plan_min_separation - 2 e``; keeping that >= ``safe_distance`` gives
    ``e = (plan_min_separation - safe_distance) / 2``, clipped to [0.5, 2.0] m.
    """
    return float(np.clip((plan_min_separation - safe_distance) / 2.0, 0.5, 2.0))


# =========================================================================== clocks


class MissionClock:
    """Mission time from the monotonic clock: ``(wall - epoch) * speedup`` (s).

    The epoch is provisional until :meth:`fix` is called (the synchronised start)."""

    def __init__(self, speedup: float = 1.0, now: Callable[[], float] = time.monotonic) -> None:
        self.speedup = float(speedup)
        self.now = now
        self.epoch = now()
        self.fixed = False

    def mission_time(self, wall: float | None = None) -> float:
        """Mission time (s) at monotonic time ``wall`` (default now)."""
        return ((self.now() if wall is None else wall) - self.epoch) * self.speedup

    def wall_at(self, t: float) -> float:
        """Monotonic time at which mission time is ``t``."""
        return self.epoch + t / self.speedup

    def wall_span(self, seconds: float) -> float:
        """Wall seconds for ``seconds`` of vehicle time."""
        return seconds / self.speedup

    def fix(self, epoch: float) -> None:
        """Set the final epoch (monotonic s)."""
        self.epoch = float(epoch)
        self.fixed = True


class TickScheduler:
    """Setpoint ticks at mission times ``k / rate`` on a :class:`MissionClock`.

    :meth:`due` returns the tick to send now, or None. When the caller wakes up late
    past several ticks, only the latest one is returned (``skipped`` counts the rest):
    setpoints are never sent in bursts, and the tick grid never drifts because it is
    computed from the epoch, not accumulated from sleeps.
    """

    def __init__(self, clock: MissionClock, rate: float) -> None:
        self.clock = clock
        self.rate = float(rate)
        self.next_k = math.ceil(clock.mission_time() * self.rate - 1e-9)
        self.skipped = 0

    def deadline(self, k: int | None = None) -> float:
        """Monotonic time of tick ``k`` (default the next one)."""
        return self.clock.wall_at((self.next_k if k is None else k) / self.rate)

    def due(self, wall: float) -> tuple[int, float] | None:
        """``(k, deadline)`` of the tick to send at monotonic time ``wall``, or None."""
        if wall < self.deadline():
            return None
        k = max(self.next_k, math.floor(self.clock.mission_time(wall) * self.rate + 1e-9))
        self.skipped += k - self.next_k
        self.next_k = k + 1
        return k, self.deadline(k)

    def shift_epoch(self, ticks: int) -> None:
        """Move the epoch later by a whole number of ticks (the grid stays where it is)."""
        self.clock.epoch += ticks / (self.rate * self.clock.speedup)
        self.next_k -= ticks


class VehicleClockMap:
    """Maps a vehicle's boot clock (``time_boot_ms``) to the GCS monotonic clock.

    A telemetry message stamped ``boot_s`` on the vehicle arrives at ``rx`` (monotonic s)
    after a variable link and GCS delay. The map's ``offset`` is the smallest
    ``rx - boot_s / speedup`` over the last ``window`` vehicle seconds (the least-delayed
    message), so ``sample_time(boot_s) = boot_s / speedup + offset`` is the message's
    time on the GCS clock without the receive jitter, and a vehicle clock that falls
    behind (a stalled simulator, a drifting crystal) is followed within one window. A
    vehicle reboot (boot time going backwards) resets the map.
    """

    def __init__(self, speedup: float = 1.0, window: float = 0.5) -> None:
        self.speedup = float(speedup)
        self.window = float(window) / self.speedup
        self.offset: float | None = None
        self._recent: deque[tuple[float, float]] = deque()
        self._last_boot = -math.inf

    def update(self, boot_s: float, rx: float) -> float:
        """Add one message; return its time on the GCS monotonic clock."""
        cand = rx - boot_s / self.speedup
        if boot_s < self._last_boot:
            self._recent.clear()
        self._last_boot = boot_s
        while self._recent and self._recent[0][0] < rx - self.window:
            self._recent.popleft()
        while self._recent and self._recent[-1][1] >= cand:  # monotonic deque: the front is the window's minimum
            self._recent.pop()
        self._recent.append((rx, cand))
        self.offset = self._recent[0][1]
        return boot_s / self.speedup + self.offset


# =========================================================================== checks


@dataclass(frozen=True)
class CheckResult:
    """One pre-flight check of one vehicle."""

    vehicle: str
    check: str
    ok: bool
    detail: str


def up_component(p: Array, frame: str) -> float:
    """Height (m, up) of a mission-frame point."""
    return float(p[2]) if frame == "enu" else -float(p[2])


def preflight_checks(
    vehicle: str,
    state: VehicleState,
    *,
    start: Array,
    frame: str,
    position: Array | None,
    rx_age: float,
    opts: FlyOptions,
    forced_autopilot: str | None = None,
) -> list[CheckResult]:
    """Every pre-flight check of one vehicle (pure: reads ``state`` only).

    ``start`` (3,) the plan start and ``position`` (3,) the vehicle's position, both in
    the mission frame (None when unknown). ``rx_age`` vehicle seconds since the last
    message. Checks: link alive, autopilot known (and agreeing with ``--autopilot``),
    position estimate good (3D GPS fix, EKF origin set, position streaming, GPS healthy
    when reported), battery >= ``opts.min_battery``, not armed, horizontally within
    ``opts.start_tolerance`` of the start, and the start at least 1 m above the vehicle.
    """
    out: list[CheckResult] = []

    def add(check: str, ok: bool, detail: str) -> None:
        out.append(CheckResult(vehicle, check, bool(ok), detail))

    add("link", rx_age <= opts.link_timeout, f"last message {rx_age:.1f} s ago" if math.isfinite(rx_age) else "no message received")
    ap = state.autopilot
    if ap is None:
        add("autopilot", False, f"HEARTBEAT autopilot={state.heartbeat_autopilot} is neither ArduPilot nor PX4; pass --autopilot {vehicle}=ardupilot|px4")
    elif forced_autopilot is not None and forced_autopilot != ap and state.heartbeat_autopilot is not None and state.heartbeat_autopilot in (3, 12):
        add("autopilot", False, f"HEARTBEAT says {ap} but --autopilot says {forced_autopilot}")
    else:
        add("autopilot", True, ap)
    problems = []
    if state.gps_fix_type is None:
        problems.append("no GPS_RAW_INT")
    elif state.gps_fix_type < 3:
        problems.append(f"GPS fix type {state.gps_fix_type} (< 3D)")
    if state.origin is None:
        problems.append("EKF origin not set (no GPS_GLOBAL_ORIGIN)")
    if state.position is None:
        problems.append("no GLOBAL_POSITION_INT")
    gps_bit = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    if state.sensors_present & gps_bit and state.sensors_enabled & gps_bit and not state.sensors_health & gps_bit:
        problems.append("SYS_STATUS reports GPS unhealthy")
    add("position estimate", not problems, "; ".join(problems) or f"3D fix, {state.gps_satellites if state.gps_satellites is not None else '?'} satellites, EKF origin set")
    if opts.min_battery <= 0:
        add("battery", True, "check disabled (--min-battery 0)")
    elif state.battery_remaining is None or state.battery_remaining < 0:
        add("battery", False, "battery level unknown (SYS_STATUS/BATTERY_STATUS report -1); pass --min-battery 0 to fly without it")
    else:
        add("battery", state.battery_remaining >= opts.min_battery, f"{state.battery_remaining}% (minimum {opts.min_battery:g}%)")
    add("not armed", not state.armed, "armed already (by someone else?)" if state.armed else "disarmed")
    if position is None:
        add("at start", False, "position unknown")
    else:
        d = float(np.hypot(*(np.asarray(position)[:2] - np.asarray(start)[:2])))
        add("at start", d <= opts.start_tolerance, f"{d:.2f} m horizontally from its plan start (tolerance {opts.start_tolerance:g} m)")
        climb = up_component(np.asarray(start), frame) - up_component(np.asarray(position), frame)
        add("start above", climb >= 1.0, f"climb of {climb:.2f} m to the start" + ("" if climb >= 1.0 else " (the start must be at least 1 m above the vehicle)"))
    return out


# =========================================================================== monitor


@dataclass(frozen=True)
class Sample:
    """Latest telemetry of one vehicle: ``t`` mission time (s), ``pos``/``vel`` (3,) mission frame."""

    t: float
    pos: Array
    vel: Array


@dataclass(frozen=True)
class Assessment:
    """What the live monitor sees at mission time ``t``."""

    t: float
    errors: dict[str, float]
    worst: tuple[str, float] | None
    min_sep: tuple[float, tuple[str, str]] | None
    on_track: int
    abort: str | None


def predicted(samples: Mapping[str, Sample], t: float, horizon: float = 0.5) -> dict[str, Array]:
    """Each vehicle's position extrapolated with its velocity to mission time ``t``
    (at most ``horizon`` s ahead of its sample)."""
    return {v: s.pos + s.vel * float(np.clip(t - s.t, 0.0, horizon)) for v, s in samples.items()}


def closest_pair(positions: Mapping[str, Array]) -> tuple[float, tuple[str, str]] | None:
    """Smallest pairwise distance (m) and the pair, over ``{id: (3,)}``; None for < 2."""
    ids = sorted(positions)
    if len(ids) < 2:
        return None
    p = np.stack([positions[i] for i in ids])
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    d[np.diag_indices(len(ids))] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    a, b = sorted((ids[i], ids[j]))
    return float(d[i, j]), (a, b)


def assess(
    t: float,
    samples: Mapping[str, Sample],
    plan_positions: Callable[[str, float], Array] | None,
    *,
    silent_for: Mapping[str, float],
    mode_problems: Mapping[str, str],
    safe_distance: float,
    max_tracking_error: float,
    link_timeout: float,
) -> Assessment:
    """The live monitor (pure). ``plan_positions(id, t)`` -> (3,) during the mission (None
    before it: no tracking error then). ``silent_for`` vehicle seconds since each
    vehicle's last message; ``mode_problems`` vehicles that left their mode. Abort
    reasons in order: link loss, mode, separation, tracking error."""
    errors: dict[str, float] = {}
    if plan_positions is not None:
        for v, s in samples.items():
            if s.t >= 0.0:
                errors[v] = float(np.linalg.norm(s.pos - plan_positions(v, s.t)))
    worst = max(errors.items(), key=lambda kv: kv[1]) if errors else None
    sep = closest_pair(predicted(samples, t))
    on_track = sum(1 for e in errors.values() if e <= 0.5 * max_tracking_error)
    abort = None
    lost = sorted(v for v, age in silent_for.items() if age > link_timeout)
    if lost:
        abort = "link lost: " + ", ".join(f"{v} silent for {silent_for[v]:.1f} s" for v in lost) + f" (timeout {link_timeout:g} s)"
    elif mode_problems:
        abort = "; ".join(f"{v} {why}" for v, why in sorted(mode_problems.items()))
    elif sep is not None and sep[0] < safe_distance:
        abort = f"separation {sep[0]:.2f} m between {sep[1][0]} and {sep[1][1]} below safe_distance {safe_distance:g} m"
    elif worst is not None and worst[1] > max_tracking_error:
        abort = f"tracking error of {worst[0]} is {worst[1]:.2f} m (limit {max_tracking_error:g} m)"
    return Assessment(t, errors, worst, sep, on_track, abort)


def timing_stats(deadlines: Array, sent: Array, period: float) -> dict[str, float]:
    """Setpoint timing of one stream (all wall seconds in, milliseconds out).

    ``deadlines`` (n,) when each setpoint was due, ``sent`` (n,) when it was sent,
    ``period`` the nominal wall period. Jitter is ``|sent[i+1] - sent[i] - period|``
    over consecutive ticks; lateness is ``sent - deadline``."""
    d = np.asarray(deadlines, float)
    s = np.asarray(sent, float)
    out = {"count": int(len(s))}
    if len(s) == 0:
        return out
    late = (s - d) * 1e3
    out.update(late_p50_ms=float(np.percentile(late, 50)), late_p99_ms=float(np.percentile(late, 99)), late_max_ms=float(late.max()))
    if len(s) >= 2:
        consecutive = np.isclose(np.diff(d), period, rtol=1e-6, atol=1e-9)
        jit = np.abs(np.diff(s) - period)[consecutive] * 1e3
        if jit.size:
            out.update(jitter_p50_ms=float(np.percentile(jit, 50)), jitter_p99_ms=float(np.percentile(jit, 99)), jitter_max_ms=float(jit.max()))
    return out


# =========================================================================== display


class Console:
    """Progress display and event lines on a text stream (stderr by default).

    On a terminal the status line is redrawn in place; otherwise a status line is
    printed every ``every`` wall seconds."""

    def __init__(self, stream: TextIO | None = None, every: float = 2.0, quiet: bool = False) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self.quiet = quiet
        self._last = -math.inf
        self._live = False

    def line(self, text: str) -> None:
        if self.quiet:
            return
        if self._live:
            self.stream.write("\r\033[K")
            self._live = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def status(self, text: str, force: bool = False) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if self.tty:
            if force or now - self._last >= 0.2:
                self.stream.write("\r\033[K" + text)
                self.stream.flush()
                self._live = True
                self._last = now
        elif force or now - self._last >= self.every:
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last = now

    def done(self) -> None:
        if self._live:
            self.stream.write("\n")
            self.stream.flush()
            self._live = False


# =========================================================================== flight


@dataclass
class StreamTarget:
    """One vehicle's setpoint stream, as :func:`send_setpoints` uses it.

    ``table`` the plan's setpoints (row ``k`` = tick ``k``, mission time ``k / rate``),
    ``hold`` one row holding the start; ``mask`` the type_mask; ``streaming`` whether to
    send; ``deadlines``/``sent`` (monotonic s) and ``sp_rows`` record what was sent."""

    link: VehicleLink
    table: sp.VehicleSetpoints
    hold: sp.VehicleSetpoints
    mask: int
    streaming: bool = True
    deadlines: list[float] = field(default_factory=list)
    sent: list[float] = field(default_factory=list)
    sp_rows: list[tuple[Any, ...]] = field(default_factory=list)


def send_setpoints(targets: Any, k: int, deadline: float, *, mission: bool, boot_ms: int) -> None:
    """Send tick ``k`` (due at monotonic ``deadline``) to every streaming target: row ``k``
    of its plan table during the mission, its hold row before. Records the send time."""
    boot_ms &= 0x7FFFFFFF
    for v in targets:
        if not v.streaming or v.link is None or v.link.closed:
            continue
        table, i = (v.table, min(int(k), len(v.table) - 1)) if mission else (v.hold, 0)
        sysid, compid = v.link.target
        v.link.send(local_ned_message(table, i, time_boot_ms=boot_ms, target_system=sysid, target_component=compid, mask=v.mask))
        sent = time.monotonic()
        v.deadlines.append(deadline)
        v.sent.append(sent)
        v.sp_rows.append((deadline, sent, mission, i))


def pump_until_tick(hub: LinkHub, sched: TickScheduler | None, longest: float = 0.01) -> None:
    """Handle link traffic until the next tick is due (at most ``longest`` wall s)."""
    if sched is None:
        hub.pump(longest)
        return
    deadline = sched.deadline()
    hub.pump(max(0.0, min(longest, deadline - time.monotonic())), stop_at=deadline)


@dataclass
class FlightResult:
    """Outcome of :func:`fly`: ``status`` completed|aborted|refused|crashed, the exit code,
    the log folder and the summary written to it."""

    status: str
    exit_code: int
    log_dir: Path
    summary: dict[str, Any]
    reason: str | None = None


@dataclass
class _Vehicle:
    id: str
    entry: FleetEntry
    traj: Any
    start: Array
    goal: Array
    link: VehicleLink | None = None
    autopilot: str | None = None
    vframe: sp.VehicleFrame | None = None
    stream: sp.SetpointStream | None = None
    table: sp.VehicleSetpoints | None = None
    hold_stream: sp.SetpointStream | None = None
    hold: sp.VehicleSetpoints | None = None
    target_alt: float = math.nan
    mask: int = 0
    streaming: bool = False
    stream_since: float | None = None
    offboard: bool = False
    armed_by_us: bool = False
    took_off: bool = False
    latest: Sample | None = None
    clockmap: VehicleClockMap = field(default_factory=VehicleClockMap)
    track_rows: list[tuple[Any, ...]] = field(default_factory=list)
    track_t: list[float] = field(default_factory=list)
    """mission time of each written track row (fixed when written: the epoch may move later)"""
    track_written: int = 0
    sp_rows: list[tuple[Any, ...]] = field(default_factory=list)
    sp_written: int = 0
    deadlines: list[float] = field(default_factory=list)
    sent: list[float] = field(default_factory=list)
    yaw: float = 0.0
    abort: dict[str, Any] | None = None


class Flight:
    """One flight of ``plan`` with ``fleet`` (``{id: FleetEntry}``) logged to ``log_dir``.

    ``confirm(text) -> bool`` is asked after the checks (None: no prompt, like ``--yes``).
    """

    def __init__(
        self,
        plan: Any,
        fleet: Mapping[str, FleetEntry],
        opts: FlyOptions,
        log_dir: str | Path,
        *,
        signing_key: bytes | None = None,
        confirm: Callable[[str], bool] | None = None,
        console: Console | None = None,
        plan_text: str | None = None,
        verdict: Any = None,
        extra: Mapping[str, Any] | None = None,
    ) -> None:
        self.plan = plan
        self.mission = plan.mission
        self.opts = opts.validate()
        self.log_dir = Path(log_dir)
        self.signing_key = signing_key
        self.confirm = confirm
        self.console = console or Console()
        self.plan_text = plan_text
        self.verdict = verdict
        self.extra = dict(extra or {})
        ids = list(plan.trajectories)
        self.vehicles = {
            v: _Vehicle(v, fleet[v], plan.trajectories[v], np.asarray(plan.trajectories[v].start, float), np.asarray(plan.trajectories[v].goal, float))
            for v in ids
        }
        self.clock = MissionClock(self.opts.speedup)
        for v in self.vehicles.values():
            v.clockmap = VehicleClockMap(self.opts.speedup)
        self.sched: TickScheduler | None = None
        self.hub = LinkHub([])
        self.log: FlightLog | None = None
        self.phase = "init"
        self.status = "running"
        self.reason: str | None = None
        self.checks: list[CheckResult] = []
        self.events_seen: list[str] = []
        self.t_end = float(max(tr.t_end for tr in plan.trajectories.values()))
        self.arrival_time = float(self.mission.arrival_time)
        plan_sep = None
        if verdict is not None and getattr(verdict, "min_separation", None) is not None:
            plan_sep = float(verdict.min_separation.value)
        self.plan_min_separation = plan_sep
        if self.opts.max_tracking_error is not None:
            self.tracking_limit = float(self.opts.max_tracking_error)
        elif plan_sep is not None:
            self.tracking_limit = default_tracking_limit(plan_sep, float(self.mission.safe_distance))
        else:
            self.tracking_limit = 1.0
        self.last_assessment: Assessment | None = None
        self._started_unix = time.time()
        self._ref_offset: float | None = None
        self.clock_lag = 0.0
        """Vehicle seconds the mission clock was held back to follow the vehicles' clock."""
        self.started = False
        """True once the synchronised start's epoch is set (the flown figures need it)."""
        self._monitor_modes = False
        self._monitor_tracking = False
        self._last_flush = time.monotonic()
        self._boot = time.monotonic()

    # ------------------------------------------------------------------ helpers

    def wall(self, vehicle_seconds: float) -> float:
        """Wall seconds of a vehicle-time duration, with the :attr:`FlyOptions.min_wall_timeout` floor."""
        return max(self.clock.wall_span(vehicle_seconds), self.opts.min_wall_timeout)

    def event(self, name: str, vehicle: str | None = None, say: str | None = None, **detail: Any) -> None:
        if self.log is not None:
            self.log.mission_time = self.clock.mission_time() if self.clock.fixed else None
            self.log.event(name, vehicle, **detail)
        self.events_seen.append(name)
        if say:
            self.console.line(say)

    def _abort(self, reason: str) -> None:
        raise FlightAborted(reason)

    # ------------------------------------------------------------------ run

    def run(self) -> FlightResult:
        """Fly; always leaves the log folder complete. Never raises FlightAborted."""
        if (self.log_dir / "summary.json").exists():
            raise InputError(f"--log {self.log_dir}: the folder already holds a flight log; choose a new folder")
        self.log = FlightLog(self.log_dir, list(self.vehicles))
        if self.plan_text is not None:
            self.log.write_plan_text(self.plan_text)
        self.log.write_summary(self._summary())
        self.event("start", say=f"gcs-tau fly: mission {self.mission.name!r}, {len(self.vehicles)} vehicles, log {self.log_dir}",
                   mission=self.mission.name, options=asdict(self.opts), version=__version__, **self.extra)
        crashed: BaseException | None = None
        try:
            self._connect()
            self._preflight()
            self._arm_and_climb()
            self._mission()
            self._end()
            self.status = "completed"
        except FlightAborted as err:
            self._do_abort(err.reason)
        except KeyboardInterrupt:
            self._do_abort("operator interrupt (Ctrl-C)")
        except _Refused as err:
            self.status = "refused"
            self.reason = str(err)
            self.event("refused", reason=self.reason, say=f"refused: {self.reason}")
        except Exception as err:  # a bug or an I/O failure: still abort cleanly, then re-raise
            crashed = err
            try:
                self._do_abort(f"internal error: {type(err).__name__}: {err}")
            finally:
                self.status = "crashed"
        finally:
            self.console.done()
            try:
                self._flush_rows(final=True)
                summary = self._summary()
                self.log.write_summary(summary)
                self.event("log closed", status=self.status)
            finally:
                gc.unfreeze()
                self.log.close()
                self.hub.close()
        if crashed is not None:
            raise crashed
        code = 0 if self.status == "completed" else 1
        return FlightResult(self.status, code, self.log_dir, summary, self.reason)

    # ------------------------------------------------------------------ connect

    def _connect(self) -> None:
        self.phase = "connect"
        hb = max(0.05, 1.0 / self.opts.speedup)
        for v in self.vehicles.values():
            try:
                link = VehicleLink(v.id, v.entry.connect, sysid=v.entry.sysid, autopilot=v.entry.autopilot,  # type: ignore[arg-type]
                                   signing_key=self.signing_key, tlog=self.log.tlog_path(v.id), heartbeat_period=hb, baud=v.entry.baud)
            except LinkError as err:
                raise _Refused(str(err)) from None
            link.handlers.append(self._on_message)
            v.link = link
            self.hub.links.append(link)
            self.event("link opened", v.id, connection=v.entry.connect)
        t_open = time.monotonic()

        def connected() -> bool:
            missing = [v for v in self.vehicles.values() if v.link.state.heartbeats == 0]
            if not missing:
                return True
            # signed traffic we cannot accept: known after a couple of seconds, no need to wait longer
            return time.monotonic() - t_open >= 2.0 and all(self._signing_diagnosis(v) for v in missing)

        self.hub.wait_until(connected, self.opts.connect_timeout)
        ok = all(v.link.state.heartbeats > 0 for v in self.vehicles.values())
        if not ok:
            missing = [v.id for v in self.vehicles.values() if v.link.state.heartbeats == 0]
            detail = "; ".join(self._signing_diagnosis(self.vehicles[m]) or f"{m}: no HEARTBEAT on {self.vehicles[m].entry.connect} within {self.opts.connect_timeout:g} s" for m in missing)
            raise _Refused(f"no heartbeat: {detail}")
        for v in self.vehicles.values():
            st = v.link.state
            v.autopilot = st.autopilot
            self.event("connected", v.id, say=f"  {v.id}: sysid {st.sysid}, {st.autopilot or 'unknown autopilot'}, mode {st.mode}, {'armed' if st.armed else 'disarmed'}",
                       sysid=st.sysid, compid=st.compid, autopilot=st.autopilot, heartbeat_autopilot=st.heartbeat_autopilot,
                       mode=st.mode, signed=st.heartbeat_signed)
        if self.signing_key is not None:
            bad = [d for d in (self._signing_diagnosis(v) for v in self.vehicles.values()) if d]
            if bad:
                raise _Refused("signing: " + "; ".join(bad))
        # telemetry streams at the rates the flight needs, home and EKF origin
        cmds: list[tuple[str, PendingCommand]] = []
        for v in self.vehicles.values():
            for name, hz in STREAM_RATES_HZ.items():
                cmds.append((v.id, v.link.request_message_interval(message_id(name), hz, timeout=self.opts.ack_timeout, attempts=self.opts.command_attempts)))
            for name in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
                cmds.append((v.id, v.link.request_message(message_id(name), timeout=self.opts.ack_timeout, attempts=self.opts.command_attempts)))
        per_link = max(1, len(cmds) // max(1, len(self.vehicles)))
        self.hub.wait_commands([c for _, c in cmds], timeout=self.opts.ack_timeout * self.opts.command_attempts * per_link + 1.0)
        for vid, c in cmds:
            if not c.accepted:
                self.event("command", vid, command=c.name, result=c.describe(), param1=c.params[0] if c.params else None)
        unanswered = sorted({vid for vid, c in cmds if c.result is None})
        if unanswered and self.signing_key is not None:
            raise _Refused("signing: " + "; ".join(f"{vid}: no COMMAND_ACK to signed commands (the vehicle does not accept this key?)" for vid in unanswered))
        # wait for the data the checks need (re-requesting home/origin once a second)
        def have_all() -> bool:
            return all(self._data_ready(v.link.state) for v in self.vehicles.values())

        deadline = time.monotonic() + max(self.wall(10.0), 3.0)
        next_req = time.monotonic() + self.wall(1.0)
        while not have_all() and time.monotonic() < deadline:
            self.hub.pump(0.02)
            if time.monotonic() >= next_req:
                next_req = time.monotonic() + self.wall(1.0)
                for v in self.vehicles.values():
                    st = v.link.state
                    if st.home is None:
                        v.link.request_message(message_id("HOME_POSITION"), attempts=1)
                    if st.origin is None:
                        v.link.request_message(message_id("GPS_GLOBAL_ORIGIN"), attempts=1)
        for v in self.vehicles.values():
            st = v.link.state
            self.event("vehicle data", v.id, home=asdict(st.home) if st.home else None, ekf_origin=asdict(st.origin) if st.origin else None,
                       gps_fix=st.gps_fix_type, battery=st.battery_remaining)

    @staticmethod
    def _data_ready(st: VehicleState) -> bool:
        return (st.position is not None and st.origin is not None and st.home is not None and st.gps_fix_type is not None
                and st.battery_remaining is not None)

    def _signing_diagnosis(self, v: _Vehicle) -> str | None:
        if self.signing_key is None or v.link is None:
            return None
        c = v.link.signing_counts
        if c["good"] > 0 and v.link.state.heartbeats > 0:
            return None
        if c["bad_signature"] > 0:
            return f"{v.id}: its packets fail the signature check ({c['bad_signature']} rejected): wrong signing key"
        if c["unsigned"] > 0:
            return f"{v.id}: sends unsigned MAVLink ({c['unsigned']} packets rejected): signing is not set up on the vehicle"
        return None

    # ------------------------------------------------------------------ telemetry

    def _mission_pos(self, v: _Vehicle, lat: float, lon: float, alt: float) -> Array:
        o = self.mission.origin
        return geo.geodetic_to_local(lat, lon, alt, (o.lat, o.lon, o.alt), self.mission.frame)

    def _on_message(self, link: VehicleLink, msg: Any) -> None:
        mtype = msg.get_type()
        v = self.vehicles[link.name]
        if mtype in ("ATTITUDE", "LOCAL_POSITION_NED", "SYSTEM_TIME"):
            v.clockmap.update(msg.time_boot_ms * 1e-3, link.state.last_rx)
            return
        if mtype != "GLOBAL_POSITION_INT" or self.mission.origin is None:
            return
        p = link.state.position
        pos = np.asarray(self._mission_pos(v, p.lat, p.lon, p.alt), float)
        ned_v = np.array([p.vn, p.ve, p.vd])
        vel = v.vframe.vec_from_local_ned(ned_v) if v.vframe is not None else (geo.ned_to_enu(ned_v) if self.mission.frame == "enu" else ned_v)
        wall = v.clockmap.update(p.time_boot_s, p.rx)
        t = self.clock.mission_time(wall)
        v.latest = Sample(t, pos, np.asarray(vel, float))
        st = link.state
        v.track_rows.append((wall, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], st.mode, 1 if st.armed else 0))

    def _flush_rows(self, final: bool = False) -> None:
        """Write buffered track/setpoint rows once their mission times are final."""
        if self.log is None:
            return
        if final and not self.clock.fixed:
            self.clock.fix(time.monotonic())  # no synchronised start: mission time 0 = end of the flight
        if not self.clock.fixed:
            return
        rate = self.opts.rate
        for v in self.vehicles.values():
            for row in v.track_rows[v.track_written:]:
                t = self.clock.mission_time(row[0])
                v.track_t.append(t)
                self.log.track(v.id, (t,) + row[1:])
            v.track_written = len(v.track_rows)
            for row in v.sp_rows[v.sp_written:]:
                deadline, sent = row[0], row[1]
                t = self.clock.mission_time(deadline)
                self.log.setpoint(v.id, (int(round(t * rate)), t, self.clock.mission_time(sent), (sent - deadline) * 1e3) + self._sp_values(v, row[2], row[3]))
            v.sp_written = len(v.sp_rows)
        self.log.flush()

    # ------------------------------------------------------------------ checks

    def _preflight(self) -> None:
        self.phase = "checks"
        if self.mission.origin is None:
            raise _Refused("the mission has no origin (lat, lon, alt): it can be planned but not flown; add origin: to the mission")
        o = self.mission.origin
        for v in self.vehicles.values():
            st = v.link.state
            if st.origin is not None:
                v.vframe = sp.VehicleFrame.build(self.mission.frame, (o.lat, o.lon, o.alt), (st.origin.lat, st.origin.lon, st.origin.alt))
        self.checks = self._run_checks()
        failed = [c for c in self.checks if not c.ok]
        for c in self.checks:
            self.event("check", c.vehicle, check=c.check, ok=c.ok, detail=c.detail)
        self.console.line(self._checks_table())
        if failed:
            raise _Refused("pre-flight checks failed, nothing armed: " + "; ".join(f"{c.vehicle}: {c.check}: {c.detail}" for c in failed))
        self.event("checks passed", say="pre-flight checks passed for every vehicle")
        for v in self.vehicles.values():
            v.autopilot = v.link.require_autopilot()
            self._prepare_setpoints(v)
        if self.confirm is not None:
            text = (f"Arm and fly {len(self.vehicles)} vehicles ({', '.join(self.vehicles)}), arrival at t = {self.arrival_time:g} s, "
                    f"abort action {self.opts.abort_action}, end action {self.opts.end_action}?")
            if not self.confirm(text):
                raise _Refused("not confirmed by the operator")
            self.event("confirmed")
            # the operator took time: read what arrived meanwhile and check again
            self.hub.wait_until(lambda: False, self.wall(1.0))
            again = [c for c in self._run_checks() if not c.ok]
            if again:
                raise _Refused("pre-flight checks failed after the confirmation, nothing armed: " + "; ".join(f"{c.vehicle}: {c.check}: {c.detail}" for c in again))

    def _run_checks(self) -> list[CheckResult]:
        out: list[CheckResult] = []
        for v in self.vehicles.values():
            st = v.link.state
            pos = None
            if st.position is not None:
                pos = np.asarray(self._mission_pos(v, st.position.lat, st.position.lon, st.position.alt), float)
            out += preflight_checks(v.id, st, start=v.start, frame=self.mission.frame, position=pos,
                                    rx_age=v.link.rx_age() * self.opts.speedup, opts=self.opts, forced_autopilot=v.entry.autopilot)
        return out

    def _checks_table(self) -> str:
        names = []
        for c in self.checks:
            if c.check not in names:
                names.append(c.check)
        width = max(len(v) for v in self.vehicles) + 2
        lines = ["pre-flight checks:", " " * width + "  ".join(f"{n:<17}" for n in names)]
        for vid in self.vehicles:
            row = {c.check: c for c in self.checks if c.vehicle == vid}
            lines.append(f"{vid:<{width}}" + "  ".join(f"{('ok' if row[n].ok else 'FAIL') if n in row else '-':<17}" for n in names))
        return "\n".join(lines)

    def _prepare_setpoints(self, v: _Vehicle) -> None:
        ap = v.autopilot
        v.mask = type_mask(ap, "local", position=True, velocity=True, acceleration=True, yaw=True)
        if self.opts.yaw == "hold":
            hdg = v.link.state.position.hdg if v.link.state.position is not None else None
            yaw_mission = float(sp.wrap_pi((hdg or 0.0) - v.vframe.yaw_offset))
            yaw: float | str = yaw_mission
        elif self.opts.yaw == "track":
            yaw = "track"
        else:
            yaw = math.radians(float(self.opts.yaw))
        stream = sp.sample(v.traj, rate=self.opts.rate, t0=0.0, t1=max(self.t_end, self.arrival_time) + self.opts.settle_time, yaw=yaw, frame=self.mission.frame)
        v.stream = stream
        v.table = sp.to_vehicle(stream, v.vframe)
        v.yaw = float(stream.yaw[0])
        v.hold_stream = sp.SetpointStream(t=np.zeros(1), pos=v.start[None, :], vel=np.zeros((1, 3)), acc=np.zeros((1, 3)),
                                          yaw=np.array([stream.yaw[0]]), frame=self.mission.frame)
        v.hold = sp.to_vehicle(v.hold_stream, v.vframe)

    # ------------------------------------------------------------------ streaming loop

    def _send_tick(self, k: int, deadline: float) -> None:
        """Send tick ``k`` to every streaming vehicle (the plan from t = 0, the start before)."""
        send_setpoints(self.vehicles.values(), k, deadline, mission=self.clock.fixed and k >= 0,
                       boot_ms=int((time.monotonic() - self._boot) * 1000))

    def _sp_values(self, v: _Vehicle, mission: bool, i: int) -> tuple[float, ...]:
        s, table = (v.stream, v.table) if mission else (v.hold_stream, v.hold)
        return (*s.pos[i], *s.vel[i], *s.acc[i], float(s.yaw[i]), *table.ned[i])

    def _loop(self, until: Callable[[], bool], timeout: float | None, what: str) -> None:
        """Pump links, stream ticks, monitor, display; return when ``until()``; abort on timeout."""
        deadline = None if timeout is None else time.monotonic() + self.wall(timeout)
        next_monitor = 0.0
        while True:
            now = time.monotonic()
            if self.sched is not None:
                self._follow_vehicle_clock()
                due = self.sched.due(now)
                if due is not None:
                    self._send_tick(*due)
                    now = time.monotonic()
            if now >= next_monitor:
                next_monitor = now + min(0.05, self.clock.wall_span(0.1))
                self._monitor()
                if until():
                    return
                if self.log is not None and now - self._last_flush >= 0.25:
                    self._last_flush = now
                    self._flush_rows()
            if deadline is not None and now >= deadline:
                self._abort(f"timeout: {what} not done within {timeout:g} s")
            pump_until_tick(self.hub, self.sched)

    def _follow_vehicle_clock(self) -> None:
        """With ``follow_vehicle_clock``: when the vehicles' clock (the median of their clock
        maps' offsets) has fallen behind, move the epoch later by as much, so that setpoints
        continue from where the vehicles are instead of running ahead of them."""
        if not self.opts.follow_vehicle_clock:
            return
        offs = [v.clockmap.offset for v in self.vehicles.values() if v.clockmap.offset is not None]
        if not offs:
            return
        ref = float(np.median(offs))
        if self._ref_offset is None or ref < self._ref_offset:
            self._ref_offset = ref if self._ref_offset is None else self._ref_offset
            return
        lag = ref - self._ref_offset
        if lag > 0.001:
            self._flush_rows()  # rows written so far keep the mission times they had
            self.clock.epoch += lag
            self._ref_offset = ref
            self.clock_lag += lag * self.opts.speedup

    def _monitor(self) -> None:
        now = time.monotonic()
        t = self.clock.mission_time(now)
        samples = {v.id: v.latest for v in self.vehicles.values() if v.latest is not None and (v.took_off or v.streaming)}
        airborne = [v for v in self.vehicles.values() if v.took_off]
        silent = {v.id: v.link.rx_age(now) * self.opts.speedup for v in airborne}
        silent = {k: (a if a * 1.0 / self.opts.speedup > self.opts.min_wall_timeout else 0.0) for k, a in silent.items()}
        modes: dict[str, str] = {}
        if self._monitor_modes:
            for v in self.vehicles.values():
                if v.offboard and not v.link.in_mode(OFFBOARD_MODE[v.autopilot]):
                    modes[v.id] = f"left {OFFBOARD_MODE[v.autopilot]} (now {v.link.state.mode})"
                elif v.took_off and not v.link.state.armed:
                    modes[v.id] = "disarmed in flight"
        plan_fn = None
        if self._monitor_tracking and self.clock.fixed:
            plan_fn = lambda vid, ts: self.vehicles[vid].traj.state(np.array([ts]))[0][0]  # noqa: E731
        a = assess(t, samples, plan_fn, silent_for=silent, mode_problems=modes, safe_distance=float(self.mission.safe_distance),
                   max_tracking_error=self.tracking_limit, link_timeout=self.opts.link_timeout)
        self.last_assessment = a
        self._display(a)
        if a.abort is not None:
            self._abort(a.abort)

    def _display(self, a: Assessment) -> None:
        n = len(self.vehicles)
        parts = [f"[{self.phase}]"]
        if self.clock.fixed:
            parts.append(f"t={a.t:6.1f}/{self.arrival_time:g} s")
        if a.errors:
            parts.append(f"on track {a.on_track}/{n}")
        if a.worst is not None:
            parts.append(f"worst error {a.worst[1]:.2f} m ({a.worst[0]})")
        if a.min_sep is not None:
            parts.append(f"min sep {a.min_sep[0]:.2f} m ({a.min_sep[1][0]}-{a.min_sep[1][1]})")
        ages = [v.link.heartbeat_age() * self.opts.speedup for v in self.vehicles.values() if v.link is not None]
        if ages:
            parts.append(f"hb age max {max(ages):.1f} s")
        self.console.status("  ".join(parts))

    # ------------------------------------------------------------------ arm and climb

    def _arm_and_climb(self) -> None:
        self.phase = "arm"
        kw = dict(timeout=self.opts.ack_timeout, attempts=self.opts.command_attempts)
        # ArduPilot: GUIDED before arming (it takes off with NAV_TAKEOFF in GUIDED only)
        guided = [(v, v.link.set_mode("GUIDED", **kw)) for v in self.vehicles.values() if v.autopilot == "ardupilot"]
        self.hub.wait_commands([c for _, c in guided], timeout=self.opts.ack_timeout * (self.opts.command_attempts + 1))
        refused = [f"{v.id}: GUIDED {c.describe()}" for v, c in guided if not c.accepted]
        if not refused and guided:
            if not self.hub.wait_until(lambda: all(v.link.in_mode("GUIDED") for v, _ in guided), self.wall(3.0)):
                refused = [f"{v.id}: still in {v.link.state.mode} after GUIDED was accepted" for v, _ in guided if not v.link.in_mode("GUIDED")]
        if refused:
            raise _Refused("mode change refused, nothing armed: " + "; ".join(refused))
        arms = [(v, v.link.arm(**kw)) for v in self.vehicles.values()]
        for v, _ in arms:
            v.armed_by_us = True
        self.event("arm", say="arming every vehicle")
        self.hub.wait_commands([c for _, c in arms], timeout=self.opts.ack_timeout * (self.opts.command_attempts + 1))
        self.hub.wait_until(lambda: all(v.link.state.armed for v, c in arms if c.accepted), self.wall(3.0))
        bad = [(v, c) for v, c in arms if not (c.accepted and v.link.state.armed)]
        if bad:
            why = "; ".join(f"{v.id}: arming {c.describe()}" + (f" ({v.link.state.statustexts[-1]})" if v.link.state.statustexts else "") for v, c in bad)
            self.event("arm refused", say=f"arming refused: {why}; disarming every vehicle, none takes off", detail=why)
            disarms = [v.link.disarm(**kw) for v in self.vehicles.values() if v.link.state.armed]
            self.hub.wait_commands(disarms, timeout=self.opts.ack_timeout * (self.opts.command_attempts + 1))
            self.hub.wait_until(lambda: not any(v.link.state.armed for v in self.vehicles.values()), self.wall(3.0))
            for v in self.vehicles.values():
                v.armed_by_us = v.link.state.armed
            raise _Refused(f"arming refused, no vehicle took off: {why}")
        self.event("armed", say="every vehicle armed")
        # take off vertically to the start altitude
        self.phase = "climb"
        takeoffs = []
        for v in self.vehicles.values():
            _, _, alt = v.vframe.to_global(v.start[None, :])
            v.target_alt = float(alt[0])
            takeoffs.append((v, v.link.takeoff(v.target_alt, **kw)))
            v.took_off = True
        self.event("takeoff", say="taking off to the start altitudes", targets={v.id: v.target_alt for v, _ in takeoffs})
        self.hub.wait_commands([c for _, c in takeoffs], timeout=self.opts.ack_timeout * (self.opts.command_attempts + 1))
        bad = [f"{v.id}: {c.describe()}" for v, c in takeoffs if not c.accepted]
        if bad:
            self._abort("takeoff refused: " + "; ".join(bad))
        self.sched = TickScheduler(self.clock, self.opts.rate)
        self._monitor_modes = True
        ofb = {}

        def climbed(v: _Vehicle) -> bool:
            p = v.link.state.position
            return p is not None and abs(p.alt - v.target_alt) <= 1.0

        def holding() -> bool:
            now = time.monotonic()
            for v in self.vehicles.values():
                if not v.streaming and climbed(v):
                    v.streaming = True
                    v.stream_since = now
                    self.event("holding start", v.id)
                if v.autopilot == "px4" and v.streaming and not v.offboard and v.id not in ofb and now - v.stream_since >= self.wall(1.0):
                    ofb[v.id] = v.link.set_mode("OFFBOARD", **kw)
                if v.autopilot == "ardupilot" and v.streaming:
                    v.offboard = v.offboard or v.link.in_mode("GUIDED")
                if v.id in ofb and v.link.in_mode("OFFBOARD"):
                    v.offboard = True
                if v.id in ofb and ofb[v.id].done and not ofb[v.id].accepted:
                    self._abort(f"{v.id}: OFFBOARD {ofb[v.id].describe()}")
            return all(v.offboard and v.latest is not None and float(np.linalg.norm(v.latest.pos - v.start)) <= self.opts.hold_tolerance
                       for v in self.vehicles.values())

        settled_since: list[float | None] = [None]

        def settled() -> bool:
            if holding():
                if settled_since[0] is None:
                    settled_since[0] = time.monotonic()
                return time.monotonic() - settled_since[0] >= self.wall(self.opts.hold_settle)
            settled_since[0] = None
            return False

        self._loop(settled, self.opts.climb_timeout, "climb to the start points and hold there")
        self.event("all holding", say=f"every vehicle holds within {self.opts.hold_tolerance:g} m of its start")

    # ------------------------------------------------------------------ mission

    def _mission(self) -> None:
        self.phase = "start"
        sched = self.sched
        rate = self.opts.rate
        # epoch: start_delay ahead, on the current tick grid
        t_now = self.clock.mission_time()
        ticks = math.ceil((t_now + self.opts.start_delay) * rate)
        sched.shift_epoch(ticks)
        self.clock.fixed = True
        self.started = True
        self.event("epoch", say=f"synchronised start in {self.opts.start_delay:g} s", epoch_unix=time.time() + self.clock.wall_span(-self.clock.mission_time()))
        self._flush_rows()
        self._loop(lambda: self.clock.mission_time() >= 0.0, self.opts.start_delay + 5.0, "synchronised start")
        self.phase = "mission"
        gc.collect()
        gc.freeze()  # long-lived objects out of the collector's way: no multi-ms pauses while streaming
        self._monitor_tracking = True
        self.event("mission start", say="mission started")
        end_t = max(self.t_end, self.arrival_time) + self.opts.settle_time
        self._loop(lambda: self.clock.mission_time() >= end_t, end_t + 10.0, "mission")
        self.event("mission complete", say=f"mission complete at t = {self.clock.mission_time():.1f} s")

    # ------------------------------------------------------------------ end

    def _end(self) -> None:
        self.phase = "end"
        self._monitor_tracking = False
        action = self.opts.end_action
        kw = dict(timeout=self.opts.ack_timeout, attempts=self.opts.abort_attempts)
        cmds = {v.id: v.link.set_mode(ACTION_MODE[action][v.autopilot], **kw) for v in self.vehicles.values()}
        self._monitor_modes = False
        self.event("end", say=f"end action: {action}", action=action)

        def switched() -> bool:
            for v in self.vehicles.values():
                if v.streaming and (v.link.in_mode(ACTION_MODE[action][v.autopilot]) or cmds[v.id].done):
                    v.streaming = False
            return all(c.done for c in cmds.values()) and all(v.link.in_mode(ACTION_MODE[action][v.autopilot]) for v in self.vehicles.values())

        try:
            self._loop(switched, 10.0, f"end action {action}")
        except FlightAborted as err:
            if not err.reason.startswith("timeout"):
                raise
        for v in self.vehicles.values():
            v.streaming = False
            self.event("end action", v.id, command=cmds[v.id].describe(), mode=v.link.state.mode)
        bad = [f"{v.id}: {cmds[v.id].describe()}, mode {v.link.state.mode}" for v in self.vehicles.values()
               if not v.link.in_mode(ACTION_MODE[action][v.autopilot])]
        if bad:
            raise FlightAborted("end action not performed: " + "; ".join(bad))
        if action == "land":
            self.phase = "landing"
            self._loop(lambda: all(not v.link.state.armed or v.link.state.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
                                   for v in self.vehicles.values()), self.opts.end_timeout, "landing")
            self.event("landed", say="every vehicle landed")

    # ------------------------------------------------------------------ abort

    def _do_abort(self, reason: str) -> None:
        """Send the abort action to every armed vehicle, retried until acknowledged."""
        self.status = "aborted"
        self.reason = reason
        self.console.done()
        self.event("abort", reason=reason, say=f"ABORT: {reason}")
        restore = None
        if threading.current_thread() is threading.main_thread():
            restore = signal.signal(signal.SIGINT, lambda *_: self.console.line("abort in progress: every vehicle is being commanded, please wait"))
        try:
            self._monitor_modes = False
            self._monitor_tracking = False
            action = self.opts.abort_action
            kw = dict(timeout=self.opts.ack_timeout, attempts=self.opts.abort_attempts)
            cmds: dict[str, tuple[str, PendingCommand]] = {}
            for v in self.vehicles.values():
                if v.link is None or v.link.closed or v.autopilot is None:
                    continue
                st = v.link.state
                if not (st.armed or v.took_off or v.armed_by_us):
                    v.abort = {"action": "none", "detail": "not armed"}
                    continue
                if not v.took_off:
                    cmds[v.id] = ("disarm", v.link.disarm(**kw))
                else:
                    cmds[v.id] = (action, v.link.set_mode(ACTION_MODE[action][v.autopilot], **kw))
            for vid, (act, _) in cmds.items():
                self.event("abort command", vid, action=act)
            budget = self.opts.ack_timeout * (self.opts.abort_attempts + 1)
            t0 = time.monotonic()

            def done() -> bool:
                for vid, (act, c) in cmds.items():
                    v = self.vehicles[vid]
                    if v.streaming and (c.done or self._abort_confirmed(v, act)):
                        v.streaming = False
                return all(c.done for _, c in cmds.values()) and all(
                    self._abort_confirmed(self.vehicles[vid], act) or not c.accepted for vid, (act, c) in cmds.items())

            sched_keep = self.sched
            while not done() and time.monotonic() - t0 < budget + self.wall(3.0):
                now = time.monotonic()
                if sched_keep is not None:
                    due = sched_keep.due(now)
                    if due is not None:
                        self._send_tick(*due)
                pump_until_tick(self.hub, sched_keep)
            for v in self.vehicles.values():
                v.streaming = False
            for vid, (act, c) in cmds.items():
                v = self.vehicles[vid]
                confirmed = self._abort_confirmed(v, act)
                v.abort = {"action": act, "command": c.describe(), "acknowledged": c.result is not None,
                           "accepted": c.accepted, "confirmed": confirmed, "mode": v.link.state.mode, "attempts": c.attempts}
                self.event("abort result", vid, say=f"  {vid}: {act}: {c.describe()}, {'confirmed' if confirmed else 'NOT confirmed'} (mode {v.link.state.mode})", **v.abort)
        finally:
            if restore is not None:
                signal.signal(signal.SIGINT, restore)

    def _abort_confirmed(self, v: _Vehicle, act: str) -> bool:
        if act == "disarm":
            return not v.link.state.armed
        return v.link.in_mode(ACTION_MODE[act][v.autopilot])

    # ------------------------------------------------------------------ summary

    def _summary(self) -> dict[str, Any]:
        tracks: dict[str, Track] = {}
        for v in self.vehicles.values():
            rows = v.track_rows[: len(v.track_t)]
            if rows and self.started:
                t = np.array(v.track_t)
                pos = np.array([r[1:4] for r in rows], float)
                vel = np.array([r[4:7] for r in rows], float)
            else:
                t, pos, vel = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
            tracks[v.id] = Track(t, pos, vel)
        flown = compute_summary(
            tracks,
            {v.id: (lambda tt, tr=v.traj: tr.state(np.asarray(tt, float))[0]) for v in self.vehicles.values()},
            {v.id: v.goal for v in self.vehicles.values()},
            self.arrival_time,
            max(self.t_end, self.arrival_time),
        ) if self.started and self.status != "running" else {"vehicles": {}, "arrival_spread": None, "min_separation": None}
        period = 1.0 / (self.opts.rate * self.opts.speedup)
        all_d = np.concatenate([np.asarray(v.deadlines) for v in self.vehicles.values()]) if self.vehicles else np.zeros(0)
        vehicles = {}
        for v in self.vehicles.values():
            st = v.link.state if v.link is not None else None
            vehicles[v.id] = {
                "connection": v.entry.connect,
                "sysid": st.sysid if st else None,
                "autopilot": v.autopilot,
                "home": asdict(st.home) if st and st.home else None,
                "ekf_origin": asdict(st.origin) if st and st.origin else None,
                "setpoints_sent": len(v.sent),
                "setpoint_timing": timing_stats(np.asarray(v.deadlines), np.asarray(v.sent), period),
                **flown["vehicles"].get(v.id, {}),
                "abort_action": v.abort,
                "signing": v.link.signing_counts if (v.link is not None and self.signing_key is not None) else None,
            }
        failed = [asdict(c) for c in self.checks if not c.ok]
        return {
            "format": "gcs-tau-flight",
            "version": 1,
            "gcs_tau": __version__,
            "status": self.status,
            "reason": self.reason,
            "abort_reason": self.reason if self.status in ("aborted", "crashed") else None,
            "mission": self.mission.name,
            "frame": self.mission.frame,
            "arrival_time": self.arrival_time,
            "safe_distance": float(self.mission.safe_distance),
            "plan_min_separation": self.plan_min_separation,
            "tracking_limit": self.tracking_limit,
            "options": asdict(self.opts),
            "started_unix": self._started_unix,
            "ended_unix": time.time() if self.status != "running" else None,
            "signing": self.signing_key is not None,
            "failed_checks": failed,
            "arrival_spread": flown["arrival_spread"],
            "min_separation": flown["min_separation"],
            "setpoint_timing": {**timing_stats(all_d, np.concatenate([np.asarray(v.sent) for v in self.vehicles.values()]) if self.vehicles else np.zeros(0), period),
                                "skipped_ticks": self.sched.skipped if self.sched else 0, "rate_hz": self.opts.rate, "speedup": self.opts.speedup,
                                "clock_held_back_s": self.clock_lag},
            "vehicles": vehicles,
            **self.extra,
        }


class _Refused(Exception):
    """The flight did not start (bad link, failed checks, arming refused): nothing flew."""


# =========================================================================== entry points


def fly(
    plan: Any,
    fleet: Mapping[str, FleetEntry],
    opts: FlyOptions,
    log_dir: str | Path,
    **kw: Any,
) -> FlightResult:
    """Fly ``plan`` with the vehicles of ``fleet``; see :class:`Flight`. The plan must verify
    (``InputError``/refusal otherwise is the caller's job: :func:`verified_or_refuse`)."""
    return Flight(plan, fleet, opts, log_dir, **kw).run()


def fly_sim(
    plan: Any,
    opts: FlyOptions,
    log_dir: str | Path,
    *,
    autopilots: Mapping[str, str] | None = None,
    signing_key: str | None = None,
    sim_signing_key: str | None | bool = True,
    spawn_changes: Mapping[str, Mapping[str, Any]] | None = None,
    sim_loss: float = 0.0,
    sim_latency_ms: float = 0.0,
    sim_seed: int = 0,
    **kw: Any,
) -> FlightResult:
    """Start the simulated fleet for ``plan`` (one vehicle on the ground below each plan
    start, with its own home and EKF origin there; speedup ``opts.speedup``), fly it,
    stop the fleet. ``autopilots`` ``{id: ardupilot|px4}`` (default ardupilot);
    ``signing_key`` the GCS passphrase; ``sim_signing_key`` the vehicles' passphrase
    (True: the same as the GCS's; None/False: the vehicles do not sign);
    ``spawn_changes`` ``{id: {field: value}}`` overrides VehicleSpawn fields (fault
    injection in tests: ``refuse_arm``, ``drop_link_at`` in sim seconds...). The
    simulator records each vehicle's true state in ``LOG_DIR/sim``."""
    from gcs_tau.mavlink.signing import signing_key_bytes
    from gcs_tau.sim import SimFleet, spawns_for_plan

    autopilots = dict(autopilots or {})
    spawns = spawns_for_plan(plan)
    changed = []
    for s in spawns:
        ch = dict((spawn_changes or {}).get(s.name, {}))
        if s.name in autopilots:
            ch.setdefault("autopilot", autopilots[s.name])
        changed.append(replace(s, **ch) if ch else s)
    vehicle_key = signing_key if sim_signing_key is True else (sim_signing_key or None)
    opts = replace(opts, follow_vehicle_clock=True)
    log_dir = Path(log_dir)
    with SimFleet(changed, speedup=opts.speedup, loss=sim_loss, latency_ms=sim_latency_ms, seed=sim_seed,
                  signing_key=vehicle_key, record_dir=log_dir / "sim") as fleet:
        entries = {info.name: FleetEntry(info.name, info.connection, None, info.sysid) for info in fleet.vehicles}
        extra = dict(kw.pop("extra", None) or {})
        extra["sim"] = {"speedup": opts.speedup, "loss": sim_loss, "latency_ms": sim_latency_ms, "seed": sim_seed,
                        "spawns": [asdict(s) for s in changed], "signing": vehicle_key is not None}
        return fly(plan, entries, opts, log_dir, signing_key=signing_key_bytes(signing_key) if signing_key else None,
                   extra=extra, **kw)


# =========================================================================== dry run


def timeline(plan: Any, opts: FlyOptions) -> list[str]:
    """The flight a replay would make, as text lines (pure; sends nothing).

    Per vehicle: takeoff (vertical climb to the start), pre-positioning (hold at the
    start until the synchronised start), a delayed start, the via points and inserted
    waypoints with their mission times, the arrival, the end action."""
    m = plan.mission
    lines = [f"mission {m.name!r}: {len(plan.trajectories)} vehicles, frame {m.frame}, arrival at t = {m.arrival_time:g} s, "
             f"setpoints at {opts.rate:g} Hz, abort {opts.abort_action}, end {opts.end_action}"]
    if m.origin is not None:
        lines.append(f"origin lat {m.origin.lat:.7f} lon {m.origin.lon:.7f} alt {m.origin.alt:g} m AMSL")
    else:
        lines.append("origin: none (the mission cannot be flown without one)")
    specs = {v.id: v for v in m.vehicles}
    fmt = lambda p: "(" + ", ".join(f"{x:.2f}" for x in p) + ")"  # noqa: E731
    for vid, tr in plan.trajectories.items():
        lines.append(f"{vid}:")
        start = np.asarray(tr.start, float)
        lines.append(f"  takeoff      climb vertically to the start {fmt(start)} (height {up_component(start, m.frame):.2f} m in the mission frame)")
        lines.append(f"  pre-position hold at the start within {opts.hold_tolerance:g} m until every vehicle holds, then t = 0 after {opts.start_delay:g} s")
        if tr.t_start > 1e-9:
            lines.append(f"  t = {0.0:6.2f}  delayed start: holds at the start until t = {tr.t_start:.2f} s")
        else:
            lines.append(f"  t = {0.0:6.2f}  leaves the start")
        via = [np.asarray(p, float) for p in (specs[vid].via if vid in specs else ())]
        for seg in tr.segments[:-1]:
            joint = np.asarray(seg.goal, float)
            kind = "via point" if any(np.allclose(joint, q, atol=1e-6) for q in via) else "waypoint (inserted by the planner)"
            lines.append(f"  t = {seg.t1:6.2f}  {kind} {fmt(joint)}")
        lines.append(f"  t = {tr.t_end:6.2f}  arrival at the goal {fmt(np.asarray(tr.goal, float))}")
        lines.append(f"  t = {max(tr.t_end, m.arrival_time) + opts.settle_time:6.2f}  end action: {opts.end_action}")
    return lines
