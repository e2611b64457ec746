"""What the GCS hears from one vehicle during a flight (live), in the mission frame and on the mission clock
(the attitude and thrust read back from a flight's tlogs are :class:`gcs_tau.flight.logfolder.Telemetry`)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core import geo
from gcs_tau.core.mission import Mission
from gcs_tau.flight import setpoints as sp
from gcs_tau.flight.clock import MissionClock, VehicleClockMap
from gcs_tau.flight.log import Track
from gcs_tau.flight.monitor import Sample
from gcs_tau.mavlink.link import VehicleLink

Array = NDArray[np.float64]

PROMPT_READ = 0.01
"""Wall s: a message read at most this long after it may have arrived feeds the clock map's offset."""
CLOCK_MESSAGES = ("ATTITUDE", "LOCAL_POSITION_NED", "SYSTEM_TIME")
"""Messages whose ``time_boot_ms`` feeds the vehicle's clock map (besides GLOBAL_POSITION_INT)."""


def mission_position(mission: Mission, lat: float, lon: float, alt: float) -> Array:
    """A geodetic point (deg, deg, m AMSL) in the mission frame, ``(3,)`` m; the mission must have an origin."""
    o = mission.origin
    if o is None:
        raise ValueError(f"mission {mission.name!r} has no origin")
    return np.asarray(geo.geodetic_to_local(lat, lon, alt, (o.lat, o.lon, o.alt), sp.mission_frame(mission.frame)), np.float64)


class TrackRow(NamedTuple):
    """One GLOBAL_POSITION_INT: ``wall`` when it was taken on the GCS monotonic clock (s, the
    vehicle's stamp mapped by the clock map, less the link's one-way latency), ``pos`` (3,) m
    and ``vel`` (3,) m/s in the mission frame,
    the vehicle's ``mode`` and ``armed`` (1/0); ``boot`` the vehicle's own stamp (s since its boot)."""

    wall: float
    pos: Array
    vel: Array
    mode: str
    armed: int
    boot: float | None = None


class LiveTelemetry:
    """One vehicle's telemetry: its clock map, its latest :class:`Sample` (for the monitor)
    and every position report as a :class:`TrackRow`, kept until the log takes it.

    ``vframe`` is the vehicle's frame once its EKF origin is known (the checks phase);
    before that velocities are turned from NED to the mission axes without it.
    """

    def __init__(self, mission: Mission, clock: MissionClock) -> None:
        self.mission = mission
        self.clock = clock
        self.clockmap = VehicleClockMap(clock.speedup)
        self.vframe: sp.VehicleFrame | None = None
        self.latest: Sample | None = None
        self.rows: list[TrackRow] = []
        self.times: list[float] = []
        """Mission time of each row written to the log (fixed when written: the epoch may move later)."""

    def on_message(self, link: VehicleLink, msg: Any) -> None:
        """Link handler: feed the clock map; turn GLOBAL_POSITION_INT into a sample and a row."""
        mtype = msg.get_type()
        if mtype in CLOCK_MESSAGES:
            rx = link.state.last_rx
            if rx is not None:
                self.clockmap.update(msg.time_boot_ms * 1e-3, rx, link.read_delay <= PROMPT_READ)
            return
        p = link.state.position
        if mtype != "GLOBAL_POSITION_INT" or self.mission.origin is None or p is None:
            return
        pos = mission_position(self.mission, p.lat, p.lon, p.alt)
        ned_v = np.array([p.vn, p.ve, p.vd])
        if self.vframe is not None:
            vel = self.vframe.vec_from_local_ned(ned_v)
        else:
            vel = geo.ned_to_enu(ned_v) if self.mission.frame == "enu" else ned_v
        vel = np.asarray(vel, float)
        # when the sample was taken: its vehicle stamp on the GCS clock, less the link's one-way latency
        wall = self.clockmap.update(p.time_boot_s, p.rx, link.read_delay <= PROMPT_READ) - link.latency
        self.latest = Sample(self.clock.mission_time(wall), pos, vel)
        st = link.state
        self.rows.append(TrackRow(wall, pos, vel, st.mode, 1 if st.armed else 0, p.time_boot_s))

    def unwritten(self) -> list[TrackRow]:
        """The rows not yet in the log."""
        return self.rows[len(self.times):]

    def track(self) -> Track:
        """The rows written to the log as a :class:`Track` (mission times, mission frame)."""
        rows = self.rows[: len(self.times)]
        if not rows:
            return Track(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        return Track(np.array(self.times), np.array([r.pos for r in rows], float), np.array([r.vel for r in rows], float))
