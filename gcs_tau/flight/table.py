"""The tick grid of a flight and each vehicle's setpoint table on it (pure)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight import setpoints as sp

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TickGrid:
    """The setpoint ticks of a flight: tick ``k`` is due at mission time ``k / rate`` (s).

    The one owner of the setpoint rate (Hz, validated by :class:`gcs_tau.flight.options.FlyOptions`):
    :class:`gcs_tau.flight.streaming.TickScheduler` sends tick ``k`` at :meth:`time` ``(k)``, row
    ``k`` of every vehicle's :class:`SetpointTable` is the plan at that time, and the log numbers a
    sent setpoint by :meth:`tick` of its mission time.
    """

    rate: float

    @property
    def period(self) -> float:
        """Vehicle seconds between two ticks."""
        return 1.0 / self.rate

    def time(self, k: int) -> float:
        """Mission time (s) of tick ``k``."""
        return k / self.rate

    def tick(self, t: float) -> int:
        """The tick nearest to mission time ``t``."""
        return round(t * self.rate)

    def first_at(self, t: float) -> int:
        """The first tick at or after mission time ``t``."""
        return math.ceil(t * self.rate - 1e-9)

    def last_at(self, t: float) -> int:
        """The last tick at or before mission time ``t``."""
        return math.floor(t * self.rate + 1e-9)

    def times(self, t_end: float) -> Array:
        """Mission times (s) of ticks ``0 .. first_at(t_end)``: ``(n,)``, covering ``[0, t_end]``."""
        if not (math.isfinite(t_end) and t_end >= 0.0):
            raise ValueError(f"need a finite t_end >= 0, got {t_end}")
        return np.arange(self.first_at(t_end) + 1) / self.rate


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
