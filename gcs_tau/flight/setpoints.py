"""Trajectories -> timed setpoint streams in each vehicle's MAVLink frames.

Frames (see ``docs/frames.md``)
-------------------------------
- **Mission frame**: ENU (default) or NED metres around the mission ``origin``
  (lat, lon, alt AMSL). Plans and trajectories live there.
- **Vehicle LOCAL_NED**: ArduPilot's and PX4's ``MAV_FRAME_LOCAL_NED`` is north, east,
  down metres relative to *that vehicle's own EKF origin* (where it first had a good
  position estimate), z down. Two vehicles of one fleet have different EKF origins, so
  the same mission point has different LOCAL_NED coordinates on each.
- **GLOBAL_INT**: WGS-84 lat/lon (1e7 degrees) and altitude AMSL (``MAV_FRAME_GLOBAL_INT``).

Both local frames are rigid transforms of ECEF, so the mission -> vehicle map is an
exact affine map ``ned = M @ x + b`` (``geo.local_to_local_affine``); velocities and
accelerations rotate with ``M``. No flat-earth approximation anywhere.

API
---
``VehicleFrame.build(mission_frame, mission_origin, ekf_origin)``
    per-vehicle converter: ``to_local_ned(pos)``, ``vec_to_local_ned(vel)``,
    ``from_local_ned(ned)``, ``vec_from_local_ned(v)``, ``to_global(pos)``,
    ``from_global(lat, lon, alt)``, ``yaw_to_local(yaw)``; arrays ``(n, 3)``.
``sample(trajectory, times=None, *, rate=None, t0=0.0, t1=None, yaw=...)``
    -> ``SetpointStream`` (t, pos, vel, acc, yaw) on the mission clock, mission frame.
``to_vehicle(stream, vframe)`` -> ``VehicleSetpoints`` (LOCAL_NED arrays, yaw, lat/lon/alt),
    one row per SET_POSITION_TARGET_* message (``gcs_tau.mavlink.messages`` builds them).

Yaw is a heading in radians, 0 = north, positive clockwise seen from above (MAVLink's
convention), wrapped to (-pi, pi].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_tau.core import geo

if TYPE_CHECKING:
    from gcs_tau.core.trajectory import Trajectory

Array = NDArray[np.float64]
MissionFrameName = Literal["enu", "ned"]

MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 50.0
DEFAULT_RATE_HZ = 20.0
TRACK_YAW_MIN_SPEED = 0.3
"""m/s: below this horizontal speed an along-track yaw holds its previous value."""


def wrap_pi(angle: ArrayLike) -> Array:
    """Angles wrapped to (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# --------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class VehicleFrame:
    """Exact converter between the mission frame and one vehicle's MAVLink frames.

    ``m`` (3, 3) and ``b`` (3,) give ``ned = pos @ m.T + b`` for positions; vectors use
    ``m`` alone. ``ekf_origin`` is the vehicle's EKF origin (lat, lon deg, alt m AMSL).
    """

    mission_frame: MissionFrameName
    mission_origin: tuple[float, float, float]
    ekf_origin: tuple[float, float, float]
    m: Array
    b: Array

    @classmethod
    def build(
        cls,
        mission_frame: str,
        mission_origin: Sequence[float],
        ekf_origin: Sequence[float],
    ) -> VehicleFrame:
        """Converter for a vehicle whose EKF origin is ``ekf_origin`` (lat, lon, alt AMSL)."""
        frame = str(mission_frame).lower()
        if frame not in ("enu", "ned"):
            raise ValueError(f"mission frame must be 'enu' or 'ned', got {mission_frame!r}")
        mo = _origin("mission origin", mission_origin)
        eo = _origin("EKF origin", ekf_origin)
        m, b = geo.local_to_local_affine(mo, frame, eo, "ned")  # type: ignore[arg-type]
        return cls(frame, mo, eo, m, b)  # type: ignore[arg-type]

    def to_local_ned(self, pos: ArrayLike) -> Array:
        """Mission-frame positions ``(n, 3)`` -> vehicle LOCAL_NED metres ``(n, 3)``."""
        return np.asarray(pos, dtype=float) @ self.m.T + self.b

    def vec_to_local_ned(self, vec: ArrayLike) -> Array:
        """Mission-frame velocities/accelerations ``(n, 3)`` -> vehicle NED axes ``(n, 3)``."""
        return np.asarray(vec, dtype=float) @ self.m.T

    def from_local_ned(self, ned: ArrayLike) -> Array:
        """Vehicle LOCAL_NED positions ``(n, 3)`` -> mission frame ``(n, 3)``."""
        return (np.asarray(ned, dtype=float) - self.b) @ self.m

    def vec_from_local_ned(self, vec: ArrayLike) -> Array:
        """Vehicle NED vectors ``(n, 3)`` -> mission-frame axes ``(n, 3)``."""
        return np.asarray(vec, dtype=float) @ self.m

    def to_global(self, pos: ArrayLike) -> tuple[Array, Array, Array]:
        """Mission-frame positions ``(n, 3)`` -> (lat deg, lon deg, alt m AMSL), each ``(n,)``."""
        return geo.local_to_geodetic(pos, self.mission_origin, self.mission_frame)

    def from_global(self, lat: ArrayLike, lon: ArrayLike, alt: ArrayLike) -> Array:
        """Geodetic points (deg, deg, m AMSL) -> mission-frame positions ``(n, 3)``."""
        return geo.geodetic_to_local(lat, lon, alt, self.mission_origin, self.mission_frame)

    @property
    def yaw_offset(self) -> float:
        """Heading of mission-frame north in the vehicle's NED frame (rad; tiny, from meridian convergence)."""
        north = np.array([0.0, 1.0, 0.0]) if self.mission_frame == "enu" else np.array([1.0, 0.0, 0.0])
        n = self.m @ north
        return float(np.arctan2(n[1], n[0]))

    def yaw_to_local(self, yaw: ArrayLike) -> Array:
        """Mission headings (rad from mission north, clockwise) -> vehicle headings (rad)."""
        return wrap_pi(np.asarray(yaw, dtype=float) + self.yaw_offset)


def _origin(name: str, value: Sequence[float]) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (lat, lon, alt), got {value!r}") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and np.isfinite(alt)):
        raise ValueError(f"{name} out of range: lat {lat}, lon {lon}, alt {alt}")
    return lat, lon, alt


# --------------------------------------------------------------------------- sampling


@dataclass(frozen=True)
class SetpointStream:
    """Timed setpoints of one vehicle on the mission clock, in the mission frame.

    ``t`` (n,) s; ``pos``, ``vel``, ``acc`` (n, 3) m, m/s, m/s^2 on mission axes;
    ``yaw`` (n,) rad heading from mission north, clockwise.
    """

    t: Array
    pos: Array
    vel: Array
    acc: Array
    yaw: Array
    frame: MissionFrameName = "enu"

    def __len__(self) -> int:
        return int(self.t.shape[0])


def sample_times(t0: float, t1: float, rate: float) -> Array:
    """Times ``t0, t0 + 1/rate, ...`` up to and including ``t1`` (s); ``rate`` in [1, 50] Hz."""
    rate = check_rate(rate)
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 < t0:
        raise ValueError(f"need t0 <= t1, got t0={t0}, t1={t1}")
    n = int(np.floor((t1 - t0) * rate + 1e-9)) + 1
    t = t0 + np.arange(n) / rate
    if t[-1] < t1 - 1e-9:
        t = np.append(t, t1)
    return t


def mission_frame(name: str) -> MissionFrameName:
    """A mission's ``frame`` (``enu``/``ned``) as the setpoint code types it (``ValueError`` otherwise)."""
    if name == "enu":
        return "enu"
    if name == "ned":
        return "ned"
    raise ValueError(f"mission frame must be 'enu' or 'ned', got {name!r}")


def check_rate(rate: float) -> float:
    """``rate`` as float if within [1, 50] Hz, else ``ValueError`` naming the range."""
    r = float(rate)
    if not (MIN_RATE_HZ <= r <= MAX_RATE_HZ):
        raise ValueError(f"rate must be within {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz, got {rate!r}")
    return r


def track_yaw(vel: ArrayLike, frame: MissionFrameName, initial: float, min_speed: float = TRACK_YAW_MIN_SPEED) -> Array:
    """Heading along the horizontal velocity (rad), holding the last value while slower than ``min_speed``.

    ``vel`` (n, 3) on mission axes; ``initial`` is used before the first fast sample.
    """
    v = np.asarray(vel, dtype=float)
    north, east = (v[:, 1], v[:, 0]) if frame == "enu" else (v[:, 0], v[:, 1])
    heading = np.arctan2(east, north)
    fast = np.hypot(north, east) >= min_speed
    idx = np.where(fast, np.arange(len(v)), -1)
    idx = np.maximum.accumulate(idx) if len(idx) else idx
    out = np.where(idx >= 0, heading[np.maximum(idx, 0)], initial)
    return wrap_pi(out)


def sample(
    trajectory: Trajectory,
    times: ArrayLike | None = None,
    *,
    rate: float | None = None,
    t0: float = 0.0,
    t1: float | None = None,
    yaw: float | Literal["track"] = 0.0,
    frame: MissionFrameName = "enu",
) -> SetpointStream:
    """Sample a trajectory into a setpoint stream.

    Either ``times`` (mission clock, s) or ``rate`` (Hz, 1-50; default 20) over
    ``[t0, t1]`` (``t1`` defaults to ``trajectory.t_end``). The trajectory holds at its
    start before its (possibly delayed) start time and at its goal afterwards.
    ``yaw``: a fixed heading (rad from north) or ``"track"`` (along the horizontal
    velocity; starts facing the direction of the first motion).
    """
    if times is None:
        t = sample_times(t0, trajectory.t_end if t1 is None else t1, DEFAULT_RATE_HZ if rate is None else rate)
    else:
        t = np.asarray(times, dtype=float).reshape(-1)
        if t.size and np.any(np.diff(t) < 0):
            raise ValueError("setpoint times must be non-decreasing")
    p, v, a = trajectory.state(t)
    if isinstance(yaw, str):
        if yaw != "track":
            raise ValueError(f"yaw must be a heading in radians or 'track', got {yaw!r}")
        d = trajectory.goal - trajectory.start
        if len(trajectory.segments):
            seg = trajectory.segments[0]
            d = np.asarray(seg.goal, dtype=float) - np.asarray(seg.start, dtype=float)
        initial = float(track_yaw(d[None, :], frame, 0.0, min_speed=1e-9)[0])
        y = track_yaw(v, frame, initial)
    else:
        y = np.full(t.shape, float(wrap_pi(float(yaw))))
    return SetpointStream(t=t, pos=np.asarray(p, float), vel=np.asarray(v, float), acc=np.asarray(a, float), yaw=y, frame=frame)


@dataclass(frozen=True)
class VehicleSetpoints:
    """One vehicle's setpoints in its own MAVLink frames.

    ``t`` (n,) mission clock s; ``ned``, ``vel``, ``acc`` (n, 3) LOCAL_NED relative to
    the vehicle's EKF origin; ``yaw`` (n,) rad; ``lat``, ``lon`` (deg), ``alt`` (m AMSL).
    """

    t: Array
    ned: Array
    vel: Array
    acc: Array
    yaw: Array
    lat: Array
    lon: Array
    alt: Array

    def __len__(self) -> int:
        return int(self.t.shape[0])


def to_vehicle(stream: SetpointStream, vframe: VehicleFrame, drag: float = 0.0) -> VehicleSetpoints:
    """Convert a mission-frame stream into one vehicle's LOCAL_NED and GLOBAL_INT terms.

    ``drag`` (1/s, >= 0): the vehicle's linear drag per unit mass; the acceleration
    feed-forward then includes what overcomes it, ``acc + drag * vel`` (a position
    controller without a drag model, as PX4's, lags by the velocity error it needs to
    push through the drag otherwise)."""
    if stream.frame != vframe.mission_frame:
        raise ValueError(f"stream is in {stream.frame} but the vehicle frame expects {vframe.mission_frame}")
    if not (drag >= 0.0 and np.isfinite(drag)):
        raise ValueError(f"drag must be a finite number >= 0 (1/s), got {drag!r}")
    lat, lon, alt = vframe.to_global(stream.pos)
    vel = vframe.vec_to_local_ned(stream.vel)
    return VehicleSetpoints(
        t=stream.t,
        ned=vframe.to_local_ned(stream.pos),
        vel=vel,
        acc=vframe.vec_to_local_ned(stream.acc) + drag * vel,
        yaw=vframe.yaw_to_local(stream.yaw),
        lat=np.asarray(lat, float),
        lon=np.asarray(lon, float),
        alt=np.asarray(alt, float),
    )
