"""Setpoint streaming: each vehicle's setpoint table on the tick grid, and sending one tick to a fleet."""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.clock import TickGrid, TickScheduler
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink
from gcs_tau.mavlink.messages import local_ned_message

Array = NDArray[np.float64]


def mission_frame(name: str) -> sp.MissionFrameName:
    """A mission's ``frame`` (``enu``/``ned``) as the setpoint code types it (``ValueError`` otherwise)."""
    if name == "enu":
        return "enu"
    if name == "ned":
        return "ned"
    raise ValueError(f"mission frame must be 'enu' or 'ned', got {name!r}")


@dataclass(frozen=True)
class SetpointTable:
    """One vehicle's setpoints on the tick grid of its flight.

    Row ``k`` of ``plan`` (mission frame) and of ``vehicle`` (the same setpoints in the
    vehicle's LOCAL_NED) is the plan at tick ``k``, mission time ``grid.time(k)``; after
    the last row the last one (the goal, held) is sent (:meth:`row`). ``hold_plan`` and
    ``hold`` are one row holding the start, sent before the mission.
    """

    grid: TickGrid
    plan: sp.SetpointStream
    vehicle: sp.VehicleSetpoints
    hold_plan: sp.SetpointStream
    hold: sp.VehicleSetpoints

    @classmethod
    def build(
        cls,
        grid: TickGrid,
        traj: Trajectory,
        vframe: sp.VehicleFrame,
        *,
        t_end: float,
        yaw: float | Literal["track"],
        frame: sp.MissionFrameName,
        drag: float = 0.0,
    ) -> SetpointTable:
        """The table of ``traj`` over ticks ``0 .. grid.first_at(t_end)`` (``t_end`` mission s),
        converted with ``vframe``; ``yaw`` a heading (rad from north) or ``"track"``; ``drag``
        (1/s) the vehicle's drag fed forward (:func:`gcs_tau.flight.setpoints.to_vehicle`)."""
        plan = sp.sample(traj, grid.times(t_end), yaw=yaw, frame=frame)
        still = np.zeros((1, 3))
        hold_plan = sp.SetpointStream(t=np.zeros(1), pos=np.asarray(traj.start, float)[None, :], vel=still, acc=still,
                                      yaw=plan.yaw[:1].copy(), frame=frame)
        return cls(grid, plan, sp.to_vehicle(plan, vframe, drag), hold_plan, sp.to_vehicle(hold_plan, vframe))

    def row(self, k: int) -> int:
        """The row sent at tick ``k >= 0`` of the mission."""
        return min(k, len(self.plan) - 1)

    def logged(self, mission: bool, i: int) -> tuple[float, ...]:
        """Row ``i`` of the plan (``mission``) or of the hold, as the setpoint log records it:
        x, y, z, vx, vy, vz, ax, ay, az (mission frame), yaw (rad), n, e, d (LOCAL_NED)."""
        s, v = (self.plan, self.vehicle) if mission else (self.hold_plan, self.hold)
        return (*s.pos[i], *s.vel[i], *s.acc[i], float(s.yaw[i]), *v.ned[i])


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
    """One vehicle's setpoint stream, as :func:`send_setpoints` drives it.

    ``link`` the vehicle, ``table`` its setpoints, ``mask`` the type_mask sent,
    ``streaming`` whether it gets setpoints now; ``sent`` records every setpoint sent,
    ``written`` how many of those records are in the flight log already."""

    link: VehicleLink
    table: SetpointTable
    mask: int
    streaming: bool = False
    sent: list[SentSetpoint] = field(default_factory=list)
    written: int = 0

    def deadlines(self) -> Array:
        """``(n,)`` monotonic s at which each setpoint sent was due."""
        return np.array([r.deadline for r in self.sent], float)

    def send_times(self) -> Array:
        """``(n,)`` monotonic s at which each setpoint was sent."""
        return np.array([r.sent for r in self.sent], float)


def send_setpoints(targets: Iterable[StreamTarget], k: int, deadline: float, *, mission: bool, boot_ms: int,
                   ticks_per_wall_s: float = 0.0) -> None:
    """Send tick ``k`` (due at monotonic ``deadline``) to every streaming target: during the
    mission (``mission``: the epoch is fixed) the plan at tick ``k + lead``, where ``lead`` is
    the link's one-way latency in ticks (``latency * ticks_per_wall_s``), so that the setpoint
    reaches the vehicle when it is due there; its hold row before. Records the send."""
    boot_ms &= 0x7FFFFFFF
    for v in targets:
        if not v.streaming or v.link.closed:
            continue
        tick = k + round(v.link.latency * ticks_per_wall_s)
        plan = mission and tick >= 0
        table, i = (v.table.vehicle, v.table.row(tick)) if plan else (v.table.hold, 0)
        sysid, compid = v.link.target
        v.link.send(local_ned_message(table, i, time_boot_ms=boot_ms, target_system=sysid, target_component=compid, mask=v.mask))
        v.sent.append(SentSetpoint(deadline, time.monotonic(), plan, i, tick))


def pump_until_tick(hub: LinkHub, sched: TickScheduler | None, longest: float = 0.01) -> None:
    """Handle link traffic until the next tick is due (at most ``longest`` wall s)."""
    if sched is None:
        hub.pump(longest)
        return
    deadline = sched.deadline()
    hub.pump(max(0.0, min(longest, deadline - time.monotonic())), stop_at=deadline)
