"""WGS-84 geodetic <-> ECEF <-> local ENU/NED conversions (exact, vectorised).

Conventions
-----------
- Geodetic: latitude and longitude in **degrees**, altitude in metres above the WGS-84
  ellipsoid (``alt``). gcs-tau treats mission/vehicle altitudes (AMSL) as ellipsoidal
  heights: the geoid offset is a constant over a mission area and cancels out in
  every relative quantity (the same convention as the autopilots' local frames).
- ECEF: Earth-centred Earth-fixed Cartesian metres.
- ENU: east, north, up metres in the plane tangent to the ellipsoid at an origin.
- NED: north, east, down metres at an origin (``ned = (enu_y, enu_x, -enu_z)``).

Every function takes arrays broadcasting over leading dimensions: a point is the last
axis of size 3 (``(..., 3)``), scalars lat/lon/alt broadcast. The conversions are exact
(no flat-earth approximation): geodetic -> ECEF is the closed form, ECEF -> geodetic
uses Heikkinen's closed-form solution (sub-millimetre everywhere near the Earth's
surface), and ENU/NED are rigid rotations of ECEF about the origin.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

A = 6378137.0
"""WGS-84 semi-major axis (m)."""
F = 1.0 / 298.257223563
"""WGS-84 flattening."""
B = A * (1.0 - F)
"""WGS-84 semi-minor axis (m)."""
E2 = F * (2.0 - F)
"""First eccentricity squared."""
EP2 = (A * A - B * B) / (B * B)
"""Second eccentricity squared."""

LocalFrameName = Literal["enu", "ned"]


def geodetic_to_ecef(lat: ArrayLike, lon: ArrayLike, alt: ArrayLike) -> NDArray[np.float64]:
    """ECEF metres ``(..., 3)`` of geodetic points (degrees, degrees, metres)."""
    phi = np.radians(np.asarray(lat, dtype=float))
    lam = np.radians(np.asarray(lon, dtype=float))
    h = np.asarray(alt, dtype=float)
    sp, cp = np.sin(phi), np.cos(phi)
    n = A / np.sqrt(1.0 - E2 * sp * sp)
    x = (n + h) * cp * np.cos(lam)
    y = (n + h) * cp * np.sin(lam)
    z = (n * (1.0 - E2) + h) * sp
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Geodetic ``(lat_deg, lon_deg, alt_m)`` of ECEF points ``(..., 3)``.

    Heikkinen (1982) closed form, as given by Zhu (1994): exact to well below a
    millimetre for points within thousands of km of the surface.
    """
    p3 = np.asarray(xyz, dtype=float)
    x, y, z = p3[..., 0], p3[..., 1], p3[..., 2]
    r = np.hypot(x, y)
    z2 = z * z
    f54 = 54.0 * B * B * z2
    g = r * r + (1.0 - E2) * z2 - E2 * (A * A - B * B)
    c = E2 * E2 * f54 * r * r / (g * g * g)
    s = np.cbrt(1.0 + c + np.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    p = f54 / (3.0 * k * k * g * g)
    q = np.sqrt(1.0 + 2.0 * E2 * E2 * p)
    r0 = -(p * E2 * r) / (1.0 + q) + np.sqrt(
        np.maximum(0.5 * A * A * (1.0 + 1.0 / q) - p * (1.0 - E2) * z2 / (q * (1.0 + q)) - 0.5 * p * r * r, 0.0)
    )
    t = r - E2 * r0
    u = np.sqrt(t * t + z2)
    v = np.sqrt(t * t + (1.0 - E2) * z2)
    z0 = B * B * z / (A * v)
    alt = u * (1.0 - B * B / (A * v))
    lat = np.degrees(np.arctan2(z + EP2 * z0, r))
    lon = np.degrees(np.arctan2(y, x))
    return lat, lon, alt


def ecef_to_enu_rotation(lat: float, lon: float) -> NDArray[np.float64]:
    """Rotation matrix ``R`` (3, 3) with ``enu = R @ (ecef - ecef_origin)`` at (lat, lon) degrees."""
    phi, lam = np.radians(lat), np.radians(lon)
    sp, cp, sl, cl = np.sin(phi), np.cos(phi), np.sin(lam), np.cos(lam)
    return np.array(
        [
            [-sl, cl, 0.0],
            [-sp * cl, -sp * sl, cp],
            [cp * cl, cp * sl, sp],
        ]
    )


_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Axis permutation between ENU and NED (its own inverse)."""


def enu_to_ned(v: ArrayLike) -> NDArray[np.float64]:
    """NED ``(..., 3)`` from ENU ``(..., 3)`` (positions, velocities or accelerations)."""
    a = np.asarray(v, dtype=float)
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


ned_to_enu = enu_to_ned
"""ENU from NED: the same permutation."""


def ecef_to_local_rotation(lat: float, lon: float, frame: LocalFrameName) -> NDArray[np.float64]:
    """Rotation (3, 3) from ECEF to the local ``frame`` (``enu`` or ``ned``) at (lat, lon) degrees."""
    r = ecef_to_enu_rotation(lat, lon)
    if frame == "enu":
        return r
    if frame == "ned":
        return _ENU_TO_NED @ r
    raise ValueError(f"frame must be 'enu' or 'ned', got {frame!r}")


def geodetic_to_local(
    lat: ArrayLike, lon: ArrayLike, alt: ArrayLike, origin: tuple[float, float, float], frame: LocalFrameName = "enu"
) -> NDArray[np.float64]:
    """Local ``frame`` metres ``(..., 3)`` of geodetic points, around ``origin`` (lat, lon, alt)."""
    o = geodetic_to_ecef(*origin)
    rot = ecef_to_local_rotation(origin[0], origin[1], frame)
    return (geodetic_to_ecef(lat, lon, alt) - o) @ rot.T


def local_to_geodetic(
    xyz: ArrayLike, origin: tuple[float, float, float], frame: LocalFrameName = "enu"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Geodetic ``(lat_deg, lon_deg, alt_m)`` of local ``frame`` points ``(..., 3)`` around ``origin``."""
    o = geodetic_to_ecef(*origin)
    rot = ecef_to_local_rotation(origin[0], origin[1], frame)
    return ecef_to_geodetic(np.asarray(xyz, dtype=float) @ rot + o)


def local_to_local_affine(
    src_origin: tuple[float, float, float],
    src_frame: LocalFrameName,
    dst_origin: tuple[float, float, float],
    dst_frame: LocalFrameName,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact affine map ``dst = src @ M.T + b`` between two local tangent frames.

    Both frames are rigid transforms of ECEF, so their composition is exactly affine:
    ``M`` (3, 3) rotates vectors (velocities, accelerations) and ``b`` (3,) is the
    source origin expressed in the destination frame.
    """
    r_src = ecef_to_local_rotation(src_origin[0], src_origin[1], src_frame)
    r_dst = ecef_to_local_rotation(dst_origin[0], dst_origin[1], dst_frame)
    m = r_dst @ r_src.T
    b = r_dst @ (geodetic_to_ecef(*src_origin) - geodetic_to_ecef(*dst_origin))
    return m, b
