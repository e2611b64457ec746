"""Streaming setpoints from the ground station (:class:`SetpointStreamer`, the one
:class:`gcs_tau.flight.delivery.PlanDelivery` today): tick ``k`` of the grid sends row ``k`` of
every streaming vehicle's setpoint table (ahead by the link's latency); the start before the
mission. A missed tick is skipped, never sent late in a burst; against a lock-stepped fleet
(:mod:`gcs_tau.flight.lockstep`), which waited for it, none is: the mission clock moves on by the wait.

A tick is the loop's one urgent job, so it is cheap and sends first: every vehicle's row is picked
and moved on by one numpy call (:func:`gcs_tau.mavlink.packets.local_ned_payloads`), every packet is
framed (:func:`gcs_tau.mavlink.packets.frame_payloads`) before the first is written, the writes follow
in a tight loop, and only then are the packets counted, logged and recorded."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.lockstep import FleetLockstep
from gcs_tau.flight.setpoints import VehicleFrame, VehicleSetpoints
from gcs_tau.flight.table import SetpointTable, TickGrid
from gcs_tau.mavlink.autopilots import AutopilotType
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import type_mask
from gcs_tau.mavlink.packets import LOCAL_NED, frame_payloads, local_ned_payloads

Array = NDArray[np.float64]

PUMP_LONGEST = 0.01
"""Wall s the links are pumped at most between two looks at the clock."""
WAKE_EARLY = 0.001
"""Wall s the loop wakes up before a tick's deadline, beyond twice the CPU time building the last tick took: the margin
for a wake-up the operating system makes late, or a read of telemetry that runs on (:meth:`SetpointStreamer.lead`)."""
LEAD_LONGEST = 0.25
"""The most a tick is built ahead of its deadline, in tick periods."""
SPIN = 0.0002
"""Wall s before a deadline from which a built tick waits for it by looking at the clock instead of sleeping."""


def wait_until(deadline: float, longest: float) -> None:
    """Return at monotonic ``deadline`` (at once when it has passed), waiting at most ``longest`` wall s: sleeps
    until :data:`SPIN` before it, then looks at the clock (a sleep's wake-up is late by up to a few tenths of a ms)."""
    end = min(deadline, time.monotonic() + longest)
    while (left := end - time.monotonic()) > SPIN:
        time.sleep(left - SPIN)
    while time.monotonic() < end:
        pass


class TickScheduler:
    """The ticks of a :class:`TickGrid` on a :class:`MissionClock`.

    :meth:`due` returns the tick to send now, or None. When the caller wakes up late
    past several ticks, only the latest one is returned (``skipped`` counts the rest):
    setpoints are never sent in bursts, and the tick grid never drifts because it is
    computed from the epoch, not accumulated from sleeps.
    """

    def __init__(self, clock: MissionClock, grid: TickGrid) -> None:
        self.clock = clock
        self.grid = grid
        self.next_k = grid.first_at(clock.mission_time())
        self.skipped = 0

    def deadline(self, k: int | None = None) -> float:
        """Monotonic time of tick ``k`` (default the next one)."""
        return self.clock.wall_at(self.grid.time(self.next_k if k is None else k))

    def due(self, wall: float, early: float = 0.0) -> tuple[int, float] | None:
        """``(k, deadline)`` of the tick to send at monotonic time ``wall``, or None; from ``early`` wall s before
        its deadline on, the next tick is due (to be built then, and sent at its deadline)."""
        if wall < self.deadline() - early:
            return None
        k = max(self.next_k, self.grid.last_at(self.clock.mission_time(wall)))
        self.skipped += k - self.next_k
        self.next_k = k + 1
        return k, self.deadline(k)

    def shift_epoch(self, ticks: int) -> None:
        """Move the epoch later by a whole number of ticks: the next tick keeps its
        deadline, and is numbered ``ticks`` lower."""
        self.clock.delay(self.clock.wall_span(self.grid.time(ticks)))
        self.next_k -= ticks


class SentSetpoint(NamedTuple):
    """One setpoint sent: its ``deadline`` and ``sent`` time (monotonic s), whether it was
    a ``mission`` row (else the hold), which ``row``, and the ``tick`` it is for (the tick
    sent, plus the link's lead)."""

    deadline: float
    sent: float
    mission: bool
    row: int
    tick: int


@dataclass
class StreamTarget:
    """One vehicle's setpoint stream: ``link``, ``table``, the ``mask`` sent, whether it is
    ``streaming`` now; ``sent`` records every setpoint sent, ``written`` how many are logged."""

    link: VehicleLink
    table: SetpointTable
    mask: int
    streaming: bool = False
    sent: list[SentSetpoint] = field(default_factory=list)
    written: int = 0
    rows: Array = field(init=False, repr=False)
    """``(n, 10)`` the table's vehicle rows side by side: LOCAL_NED position, velocity, acceleration, yaw."""
    hold_rows: Array = field(init=False, repr=False)
    """``(1, 10)`` the hold row, alike."""

    def __post_init__(self) -> None:
        def side_by_side(t: VehicleSetpoints) -> Array:
            return np.column_stack([t.ned, t.vel, t.acc, t.yaw]).astype(float)

        self.rows, self.hold_rows = side_by_side(self.table.vehicle), side_by_side(self.table.hold)

    def deadlines(self) -> Array:
        """``(n,)`` monotonic s at which each setpoint sent was due."""
        return np.array([r.deadline for r in self.sent], float)

    def send_times(self) -> Array:
        """``(n,)`` monotonic s at which each setpoint was sent."""
        return np.array([r.sent for r in self.sent], float)


class SetpointStreamer:
    """The one owner of streaming: the mission ``clock``, the tick ``grid`` (``rate`` Hz), the
    scheduler and each vehicle's :class:`StreamTarget` (``targets``). Phases ask it
    (:class:`gcs_tau.flight.delivery.PlanDelivery`); nobody else writes its fields."""

    def __init__(self, clock: MissionClock, rate: float) -> None:
        self.clock = clock
        self.grid = TickGrid(rate)
        self.targets: dict[str, StreamTarget] = {}
        self.started = False
        self._sched: TickScheduler | None = None
        self._boot = time.monotonic()
        self.build_cpu = 0.0
        """CPU s building the last tick took (its rows picked and moved on, its packets framed: all before its deadline)"""
        self.lockstep: FleetLockstep | None = None
        """Against a lock-stepped fleet: the mission's setpoints carry their horizons, and a wait of the fleet moves the clock on."""

    @property
    def skipped(self) -> int:
        """Ticks skipped because the loop woke up late."""
        return self._sched.skipped if self._sched is not None else 0

    def add(self, vid: str, link: VehicleLink, table: SetpointTable, mask: int) -> None:
        """Stream ``table`` to ``link`` under type_mask ``mask`` (not yet: :meth:`hold_start`)."""
        self.targets[vid] = StreamTarget(link, table, mask)

    def prepare(self, vid: str, link: VehicleLink, traj: Trajectory, vframe: VehicleFrame, *, autopilot: AutopilotType,
                yaw: float | Literal["track"], until: float, drag: float = 0.0) -> None:
        """The setpoint table of ``traj`` over ticks ``0 .. grid.first_at(until)`` in ``vframe``
        (``drag`` 1/s fed forward, :func:`gcs_tau.flight.setpoints.to_vehicle`), position, velocity,
        acceleration and yaw in the type_mask."""
        table = SetpointTable.build(self.grid, traj, vframe, t_end=until, yaw=yaw, frame=vframe.mission_frame, drag=drag)
        self.add(vid, link, table, type_mask(autopilot.name, "local", position=True, velocity=True, acceleration=True, yaw=True))

    def begin(self) -> None:
        self._sched = TickScheduler(self.clock, self.grid)

    def hold_start(self, vid: str) -> None:
        self.targets[vid].streaming = True

    def delivering(self, vid: str) -> bool:
        t = self.targets.get(vid)
        return t is not None and t.streaming

    def vehicle_time(self, vid: str, boot_s: float) -> float | None:
        """None: a streamed vehicle flies on the GCS's clock."""
        return None

    def autonomous(self, vid: str) -> bool:
        """Never: a streamed vehicle needs its link."""
        return False

    def stop(self, vid: str) -> None:
        t = self.targets.get(vid)
        if t is not None:
            t.streaming = False

    def start_mission(self, delay: float) -> None:
        """The epoch on the current tick grid, ``delay`` vehicle s ahead: the next tick keeps
        its deadline and is numbered as many ticks below 0."""
        assert self._sched is not None, "begin() first"
        self._sched.shift_epoch(self.grid.first_at(self.clock.mission_time() + delay))
        self.clock.fix(self.clock.epoch)
        self.started = True

    def follow(self, lag: float) -> None:
        """Move the epoch ``lag`` wall s later; the next tick is the one due on the moved clock (no gap)."""
        self.clock.delay(lag)
        if self._sched is not None:
            self._sched.next_k = min(self._sched.next_k, self.grid.first_at(self.clock.mission_time()))

    def lead(self) -> float:
        """Wall s before a tick's deadline at which it is built: :data:`WAKE_EARLY` and twice the CPU time the last
        took (its wall time on a loaded machine would count others' work), at most :data:`LEAD_LONGEST` of a period."""
        return min(WAKE_EARLY + 2.0 * self.build_cpu, LEAD_LONGEST * self.clock.wall_span(1.0 / self.grid.rate))

    def tick(self, now: float) -> bool:
        """Send the tick due at ``now`` (if any; from :meth:`lead` before its deadline on) to every streaming vehicle,
        built first and written at its deadline (at once when that has passed): during the mission the
        plan at tick ``k + lead``, ``lead`` the whole ticks of the link's one-way latency, its row moved on
        along its own kinematics by the rest of the latency and by how late the tick is sent (vehicle s), so
        that it says where the plan is when it reaches the vehicle (at 2 Hz a 100 ms link is 0 whole
        ticks but 0.2 m at 2 m/s); the start before. Against a lock-stepped fleet the mission's setpoints carry
        the vehicle time they are valid at (:mod:`gcs_tau.mavlink.lockstep`), and a GCS woken up past its last
        horizon moves its mission clock on by the fleet's wait first: the tick due where the fleet stands goes out
        (only those it flew past on its horizon's margin are skipped, not the stall's)."""
        lock = self.lockstep
        if lock is not None:
            waited = lock.wait_before(now)
            if waited > 0.0:
                self.clock.delay(waited)
        lead = self.lead()
        due = self._sched.due(now, lead) if self._sched is not None else None
        if due is None:
            return False
        k, deadline = due
        built = time.thread_time()
        at_send = max(time.monotonic(), deadline)  # when the packets go out: at the deadline, or now when it has passed
        marking = lock is not None and self.clock.fixed
        reach: float | None = None  # monotonic s the marked setpoints are valid until they reach the vehicles, the latest
        # a tick sent late says where the plan is now: at a low rate the vehicle extrapolates (ArduCopter) or
        # holds (PX4) it until the next one, so a row as late as a loaded machine makes it would stay behind
        late = (at_send - deadline) * self.clock.speedup
        boot_ms = int((at_send - self._boot) * 1000) & 0x7FFFFFFF
        speedup, rate, fixed = self.clock.speedup, self.grid.rate, self.clock.fixed
        live: list[StreamTarget] = []
        rows: list[Array] = []
        ahead: list[float] = []
        marks: list[int] = []
        picked: list[tuple[bool, int, int]] = []
        for vid, v in self.targets.items():
            if not v.streaming or v.link.closed:
                continue
            lead_s = v.link.latency * speedup
            whole = math.floor(lead_s * rate + 1e-9)
            tick = k + whole
            plan = fixed and tick >= 0
            i = min(tick, len(v.rows) - 1) if plan else 0
            rows.append(v.rows[i] if plan else v.hold_rows[0])
            ahead.append(late + lead_s - whole / rate if plan else 0.0)
            mark = boot_ms if lock is None else 0  # against a lock-stepped fleet 0 is no mark, any other value is one
            if lock is not None and marking:
                at = at_send + v.link.latency  # the row says where the plan is when it reaches the vehicle
                mark = lock.mark_ms(vid, at, v.link.latency)
                if mark > 0:
                    reach = at if reach is None else max(reach, at)
            marks.append(mark)
            picked.append((plan, i, tick))
            live.append(v)
        if live:
            payloads = local_ned_payloads(np.array(marks, np.int64), np.array(rows), np.array(ahead),
                                          np.array([v.mask for v in live], np.int64), np.array([v.link.target for v in live], np.int64))
            ports = [v.link.port for v in live]
            packets = frame_payloads([port.conn.mav for port in ports], LOCAL_NED.id, LOCAL_NED.crc_extra, payloads)
            self.build_cpu = time.thread_time() - built
            wait_until(deadline, lead)
            sent_at: list[float] = []
            for port, buf in zip(ports, packets, strict=True):  # the urgent part: nothing but the writes
                port.write(buf)
                sent_at.append(time.monotonic())
            for v, buf, at, (plan, i, tick) in zip(live, packets, sent_at, picked, strict=True):
                v.link.port.count_sent(buf, v.link, at)
                v.sent.append(SentSetpoint(deadline, at, plan, i, tick))
        if lock is not None:
            lock.sent(None if reach is None else lock.horizon(reach, self.clock.wall_span(1.0 / self.grid.rate)))
        return True

    def next_due(self) -> float | None:
        """Monotonic s at which the next tick is to be built, :meth:`lead` before its deadline (None before :meth:`begin`)."""
        return self._sched.deadline() - self.lead() if self._sched is not None else None

    def pump(self, hub: LinkHub, longest: float = PUMP_LONGEST) -> None:
        due = self.next_due()
        if due is None:
            hub.pump(longest)
            return
        hub.pump(max(0.0, min(longest, due - time.monotonic())), stop_at=due)

    def setpoint_rows(self) -> Iterator[tuple[str, tuple[float, ...]]]:
        """Log rows (:data:`gcs_tau.flight.log.SETPOINT_COLUMNS`) of the setpoints sent and not yet handed out, each
        counted as handed out when it is (the caller may stop between two: the rest comes next time)."""
        if not self.clock.fixed:
            return
        for vid, st in self.targets.items():
            while st.written < len(st.sent):
                rec = st.sent[st.written]
                st.written += 1
                t = self.grid.time(rec.tick) if rec.mission else self.clock.mission_time(rec.deadline)
                yield vid, (self.grid.tick(t), t, self.clock.mission_time(rec.sent), (rec.sent - rec.deadline) * 1e3,
                            *st.table.logged(rec.mission, rec.row))
