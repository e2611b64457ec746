"""On-board playback (``fly --playback onboard``, fleet key ``playback: onboard``): a
:class:`gcs_tau.flight.delivery.PlanDelivery` beside :class:`gcs_tau.flight.streaming.SetpointStreamer`.

Each ArduPilot vehicle set to ``onboard`` gets the player and its verified legs before arming
(:func:`gcs_tau.flight.onboard_upload.upload`, in :meth:`OnboardPlayback.prepare`); its start is streamed
while it climbs and holds, as today; at the synchronised start the epoch is mapped into the
vehicle's own clock (``time_boot_ms`` = the vehicle's ``millis()``) from its TIMESYNC answers, the
start file (``start_ms``) is written over MAVLink FTP ``start_delay`` ahead, and the hold stream
stops one tick before the epoch: during the mission the ground station sends it no setpoints. The
monitor watches tracking and separation as for a streamed vehicle; an abort or the end takes it out
of GUIDED, and the player stops whenever the mode is not GUIDED. Every other vehicle (PX4, or
``playback: stream``) is streamed by the wrapped streamer, so one fleet mixes both.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from gcs_tau.core.errors import FlightAborted
from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.budget import ONBOARD_HOLD_HZ
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.onboard_upload import OnboardRefused, Uploaded, start_text, upload
from gcs_tau.flight.options import LINK_LOSS_MIN
from gcs_tau.flight.session import Refused
from gcs_tau.flight.setpoints import VehicleFrame
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.mavlink.autopilots import AutopilotType
from gcs_tau.mavlink.ftp import FtpClient, FtpError
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.statustext import StatusTexts
from gcs_tau.onboard.legs import legs_text

REPORT_TIMEOUT = 30.0
"""Vehicle s for the player's report after scripting restarts (ArduPilot SITL: ~3 s; a loaded machine more)."""
MIN_START_LEAD = 3.0
"""Vehicle s: the start file is written at least this long before the epoch (the player looks once a second)."""
START_FILE_REQUESTS = 4
"""FTP requests of one start file: ResetSessions, CreateFile, WriteFile, TerminateSession."""
EPOCH_MEASURE = 1.0
"""Mission s at which each vehicle's clock offset is taken again to measure where its start fell."""
TIMESYNC_SAMPLES = 6
"""TIMESYNC answers the clock map keeps (the link asks every 1 wall s, every 10 s with 50 vehicles on it)."""
MAX_RTT = 5.0
"""Wall s: a longer TIMESYNC round trip is a stale answer (a radio queue holds answers up to ~1 s)."""
BOOT_SAMPLES = 40
"""Messages with ``time_boot_ms`` the clock map keeps (their arrival bounds the offset from above)."""


@dataclass
class ClockSync:
    """One vehicle's boot clock against the GCS monotonic clock: ``offset`` = GCS s at the vehicle's boot
    (vehicle s / ``speedup``), bounded by what arrived recently. A TIMESYNC answer's ``tc1`` was taken after
    its request left (``sent - tc1`` is a lower bound of the offset, :data:`TIMESYNC_SAMPLES` answers kept)
    and before the answer arrived; any message's ``time_boot_ms`` was taken before it arrived (``rx - boot``
    is an upper bound, :data:`BOOT_SAMPLES` kept). The offset is the middle of the tightest bounds: on one
    radio shared by many vehicles the answers to one TIMESYNC request queue behind each other (the last of
    50 waits ~0.25 s, so half its round trip is no estimate), while the vehicle's telemetry, interleaved
    with the others', comes through at its airtime now and then. Bounds that cross (a clock that moved:
    a simulator that stalled) fall back to the answer of the shortest round trip, its ``tc1`` at the middle."""

    speedup: float
    recent: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TIMESYNC_SAMPLES))
    """(round trip s, offset s at the round trip's middle) of the latest answers"""
    lower: deque[float] = field(default_factory=lambda: deque(maxlen=TIMESYNC_SAMPLES))
    upper: deque[float] = field(default_factory=lambda: deque(maxlen=BOOT_SAMPLES))
    samples: int = 0
    clock: Callable[[], float] = time.monotonic
    """the GCS clock messages are received on (monotonic s)"""

    def on_message(self, _link: Any, msg: Any) -> None:
        now = self.clock()
        boot = getattr(msg, "time_boot_ms", None)
        if boot is not None and msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
            self.upper.append(now - boot * 1e-3 / self.speedup)
            return
        if msg.get_type() != "TIMESYNC" or msg.tc1 == 0:
            return
        sent = msg.ts1 * 1e-9
        rtt = now - sent
        if not 0.0 <= rtt <= MAX_RTT:
            return
        self.samples += 1
        tc1 = msg.tc1 * 1e-9 / self.speedup
        self.recent.append((rtt, 0.5 * (sent + now) - tc1))
        self.lower.append(sent - tc1)
        self.upper.append(now - tc1)

    @property
    def rtt(self) -> float | None:
        return min(self.recent)[0] if self.recent else None

    @property
    def bounds(self) -> tuple[float, float] | None:
        """(lower, upper) GCS s of the vehicle's boot from the kept samples (None before a TIMESYNC answer)."""
        if not self.lower:
            return None
        return max(self.lower), min(self.upper)

    @property
    def offset(self) -> float | None:
        b = self.bounds
        if b is None:
            return None
        if b[0] <= b[1]:
            return 0.5 * (b[0] + b[1])
        return min(self.recent)[1]

    def boot_ms(self, wall: float) -> int | None:
        """The vehicle's ``millis()`` at GCS monotonic time ``wall`` (None before a TIMESYNC answer)."""
        off = self.offset
        return None if off is None else round((wall - off) * self.speedup * 1000.0)


@dataclass
class OnboardVehicle:
    """One vehicle playing on board: its ``link``, what was ``uploaded``, its clock ``sync``, the
    ``start_ms`` written, the player's reports (``texts``)."""

    link: VehicleLink
    uploaded: Uploaded
    sync: ClockSync
    texts: StatusTexts
    start_ms: int | None = None
    start_offset: float | None = None
    """the clock map's offset (GCS s at the vehicle's boot) the start was computed with"""
    epoch_offset: float | None = None
    """the clock map's offset 1 s (vehicle) after the epoch: where the player's start is measured"""
    playing: bool = False
    reports: list[str] = field(default_factory=list)
    holding: bool = False
    """held at its start before the epoch: sent its start at :data:`gcs_tau.flight.budget.ONBOARD_HOLD_HZ`"""
    next_hold: float = 0.0
    """monotonic s: when its start is sent again"""
    start_lead_s: float | None = None
    """vehicle s from the moment its start file was written to its start"""


class OnboardPlayback:
    """The flight's plan delivery when some vehicle plays on board (``wanted``: id -> ``stream``|``onboard``).

    ``streamer`` streams every vehicle's start and every streamed vehicle's plan; ``wait(condition,
    vehicle_s)`` pumps the links (the session's), ``say`` tells the console and the log."""

    def __init__(self, streamer: SetpointStreamer, wanted: Mapping[str, str], hub: LinkHub,
                 wait: Callable[[Callable[[], bool], float], bool], say: Callable[[str, str | None, str], None], *,
                 link_loss: str = "continue", link_loss_after: float = LINK_LOSS_MIN) -> None:
        self.streamer = streamer
        self.clock: MissionClock = streamer.clock
        self.wanted = dict(wanted)
        self.hub = hub
        self._wait_vehicle = wait
        self.say = say
        self.vehicles: dict[str, OnboardVehicle] = {}
        self.link_loss = link_loss
        """what each player does once it heard no GCS for ``link_loss_after`` vehicle s"""
        self.link_loss_after = link_loss_after

    @property
    def started(self) -> bool:
        """True once :meth:`start_mission` fixed the epoch (the streamer's)."""
        return self.streamer.started

    @started.setter
    def started(self, value: bool) -> None:
        self.streamer.started = value

    # ------------------------------------------------------------------ waits that keep the streams going
    def wait_wall(self, condition: Callable[[], bool], wall_s: float) -> bool:
        """Pump the links (and keep the streamed vehicles' setpoints going) until ``condition()`` or ``wall_s``."""
        end = time.monotonic() + wall_s
        while not condition():
            now = time.monotonic()
            if now >= end:
                return condition()
            self.streamer.tick(now)
            self.streamer.pump(self.hub, min(0.01, end - now))
        return True

    # ------------------------------------------------------------------ PlanDelivery
    def prepare(self, vid: str, link: VehicleLink, traj: Trajectory, vframe: VehicleFrame, *, autopilot: AutopilotType,
                yaw: float | Literal["track"], until: float, drag: float = 0.0) -> None:
        """Stream table as always (the start is streamed while climbing); for an ``onboard`` ArduPilot
        vehicle, the player and its legs uploaded and verified (``OnboardRefused`` otherwise)."""
        self.streamer.prepare(vid, link, traj, vframe, autopilot=autopilot, yaw=yaw, until=until, drag=drag)
        if self.wanted.get(vid, "stream") != "onboard":
            return
        if autopilot.name != "ardupilot":
            self.wanted[vid] = "stream"
            self.say("playback streamed", vid, f"  {vid}: {autopilot.label} has no on-board player: its plan is streamed")
            return
        sync = ClockSync(self.clock.speedup)
        link.handlers.append(sync.on_message)
        report_wall = max(self.clock.wall_span(REPORT_TIMEOUT), 5.0)
        try:
            up = upload(vid, link, legs_text(vid, traj, vframe), self.wait_wall, report_timeout=report_wall,
                        ftp_timeout=max(0.5, 4.0 * link.latency + 0.2))
        except OnboardRefused as err:
            raise Refused(f"on-board playback refused, nothing armed: {err}") from None
        self.vehicles[vid] = OnboardVehicle(link, up, sync, StatusTexts(link))
        self.say("onboard ready", vid, f"  {vid}: player and legs on board ({up.folder}/, {up.bytes} bytes, {up.requests} FTP "
                                       f"requests, {up.seconds:.1f} s), legs hash {up.hash} reported")

    def begin(self) -> None:
        self.streamer.begin()

    def hold_start(self, vid: str) -> None:
        """A streamed vehicle's start streamed at the fleet's rate; an on-board one's sent at
        :data:`ONBOARD_HOLD_HZ` (its position target held in GUIDED until the next: a fleet on one slow radio)."""
        ob = self.vehicles.get(vid)
        if ob is None:
            self.streamer.hold_start(vid)
        elif not ob.playing:
            ob.holding = True

    def delivering(self, vid: str) -> bool:
        ob = self.vehicles.get(vid)
        return self.streamer.delivering(vid) or (ob is not None and (ob.playing or ob.holding))

    def start_mission(self, delay: float) -> None:
        """The epoch ``max(delay, MIN_START_LEAD)`` vehicle s ahead; each on-board vehicle's start file
        written with the epoch in its own clock (``FlightAborted`` when one cannot be)."""
        self.streamer.start_mission(max(delay, self.start_lead()))
        epoch = self.clock.wall_at(0.0)
        for vid, ob in self.vehicles.items():
            if ob.sync.offset is None:  # its next answer: a link of many vehicles asks every n / 5 s
                self.wait_wall(lambda ob=ob: ob.sync.offset is not None, ob.link.port.timesync_period + 1.0)  # type: ignore[misc]
            ms = ob.sync.boot_ms(epoch)
            if ms is None:
                raise FlightAborted(f"vehicle {vid}: no TIMESYNC answer: its clock cannot be mapped for the synchronised start")
            ftp = FtpClient(ob.link, self.wait_wall, timeout=max(0.3, 4.0 * ob.link.latency + 0.1), rtt=ob.uploaded.ftp_rtt)
            try:
                text = start_text(ob.uploaded.hash, ms, self.link_loss, round(self.link_loss_after * 1000.0))
                ftp.write_file(ob.uploaded.start_path, text.encode("ascii"))
            except FtpError as err:
                raise FlightAborted(f"vehicle {vid}: writing its start file failed: {err}") from None
            finally:
                ftp.close()
            ob.start_ms, ob.start_offset = ms, ob.sync.offset
            ob.playing = True
            ob.start_lead_s = round(self.clock.speedup * (epoch - time.monotonic()), 3)
            self.say("onboard start", vid, f"  {vid}: start file written: start_ms {ms} (its clock; TIMESYNC round trip "
                                          f"{(ob.sync.rtt or 0.0) * 1e3:.1f} ms)")

    def start_lead(self) -> float:
        """Vehicle s from now to the epoch: :data:`MIN_START_LEAD` (the player looks once a second) plus twice
        the time the start files take to write one after the other (:data:`START_FILE_REQUESTS` FTP round
        trips each, at the round trip its upload measured): 50 vehicles on one radio take seconds."""
        writes = sum(START_FILE_REQUESTS * max(ob.uploaded.ftp_rtt, 2.0 * ob.link.latency) for ob in self.vehicles.values())
        return MIN_START_LEAD + 2.0 * self.clock.speedup * writes

    def follow(self, lag: float) -> None:
        self.streamer.follow(lag)

    def tick(self, now: float) -> bool:
        """The streamer's tick; each on-board vehicle holding its start is in it once every
        1 / :data:`ONBOARD_HOLD_HZ` vehicle s, and none from one tick before the epoch on."""
        t = self.clock.mission_time(now) if self.clock.fixed else None
        holds = []
        for ob_id, ob in self.vehicles.items():
            target = self.streamer.targets.get(ob_id)
            if t is not None and t >= -self.streamer.grid.period:
                ob.holding = False
                if t >= EPOCH_MEASURE and ob.epoch_offset is None:
                    ob.epoch_offset = ob.sync.offset
            if target is not None:
                target.streaming = ob.holding and now >= ob.next_hold
                if target.streaming:
                    holds.append((ob, target))
        sent = self.streamer.tick(now)
        for ob, target in holds:
            target.streaming = False
            if sent:
                ob.next_hold = now + self.clock.wall_span(1.0 / ONBOARD_HOLD_HZ)
        return sent

    def pump(self, hub: LinkHub, longest: float = 0.01) -> None:
        self.streamer.pump(hub, longest)

    def next_due(self) -> float | None:
        return self.streamer.next_due()

    def vehicle_time(self, vid: str, boot_s: float) -> float | None:
        """Mission s on the player's own clock, ``boot_s - start_ms`` (its vehicle's: what it flies), once started."""
        ob = self.vehicles.get(vid)
        if ob is None or ob.start_ms is None:
            return None
        return boot_s - ob.start_ms / 1000.0

    def autonomous(self, vid: str) -> bool:
        """From the epoch on, while playing: the player flies on without the link (``--on-link-loss``)."""
        ob = self.vehicles.get(vid)
        return ob is not None and ob.playing and self.clock.fixed and self.clock.mission_time() >= 0.0

    def stop(self, vid: str) -> None:
        self.streamer.stop(vid)
        ob = self.vehicles.get(vid)
        if ob is not None:
            ob.playing = ob.holding = False

    def setpoint_rows(self) -> Iterator[tuple[str, tuple[float, ...]]]:
        return self.streamer.setpoint_rows()

    def record(self) -> dict[str, Any]:
        """Summary figures: ``vehicles``, per on-board vehicle its folder, hash, upload, ``start_ms``,
        TIMESYNC round trip, its clock's drift against the GCS over the flight (``clock_drift_ms``: the
        offset at the end less the one the start used) and the player's reports; ``start_spread_ms``:
        how far apart the players' starts fell on the GCS clock, each mapped with its vehicle's offset
        :data:`EPOCH_MEASURE` s after the epoch (each within half its round trip)."""
        out: dict[str, Any] = {}
        starts = []
        for vid, ob in self.vehicles.items():
            now_off = ob.sync.offset
            drift = None if now_off is None or ob.start_offset is None else round((now_off - ob.start_offset) * 1e3, 3)
            if ob.epoch_offset is not None and ob.start_ms is not None:
                starts.append(ob.epoch_offset + ob.start_ms / 1000.0 / self.clock.speedup)
            out[vid] = {"folder": ob.uploaded.folder, "legs_hash": ob.uploaded.hash, "upload_bytes": ob.uploaded.bytes,
                        "upload_requests": ob.uploaded.requests, "upload_s": round(ob.uploaded.seconds, 3),
                        "upload_retries": ob.uploaded.retries, "player_kept": ob.uploaded.player_kept, "start_ms": ob.start_ms,
                        "start_lead_s": ob.start_lead_s,
                        "timesync_rtt_ms": None if ob.sync.rtt is None else round(ob.sync.rtt * 1e3, 3), "clock_drift_ms": drift,
                        "reports": [t for t in ob.texts.texts if t.startswith("tau")][-8:]}
        spread = round((max(starts) - min(starts)) * 1e3 * self.clock.speedup, 3) if len(starts) >= 2 else None
        return {"vehicles": out, "start_spread_ms": spread}
