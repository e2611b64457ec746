"""The ring layout of real test fleets and the crossing missions they fly: every vehicle stands on a
ring of radius :data:`RING` m around :data:`CENTRE` (ENU at :data:`ORIGIN`, PX4 SIH's ground
altitude, given to ArduCopter as its home altitude too) at an angle of its own; a crossing mission
sends each vehicle to the antipode of where it stands, so every path crosses the centre, and lands
it there: the vehicles keep standing on the ring (at the other end) for the next flight. Also the
tracking tolerances each stack keeps (``gcs-tau sitl`` warns about a mission asking less).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs_tau.core import geo
from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.sitl.fleet import RealFleet, RealVehicle
from gcs_tau.sitl.stacks import PX4_GROUND_ALT, StackFleet, StackKind, StackSpawn

AC_TOLERANCE = 0.5
"""m: tracking tolerance of ArduCopter missions (it tracks within ~0.25 m)."""
PX4_TOLERANCE = 2.0
"""m: tracking tolerance of missions with PX4 SIH vehicles: with PX4's default EKF2 noise settings their
estimate wanders 0.3-0.5 m RMS even holding still, and 1.5 m was exceeded in 2 of ~90 flights (1.54 m and
1.69 m, at the start of the mission after a 0.7-0.9 m drift during the hold)."""
TOLERANCE: dict[StackKind, float] = {"arducopter": AC_TOLERANCE, "px4": PX4_TOLERANCE}
"""m: the tracking tolerance a mission flown on each stack needs."""
APART = 1.0 + 2.0 * PX4_TOLERANCE + 0.5
"""m: how far apart vehicles must stand for a crossing of theirs with PX4 SIH to be planned: the PAZ radius
``safe_distance + 2 * tracking_tolerance`` of :func:`crossing_mission`, and 0.5 m more
(:meth:`RealFleet.spread_out`)."""
PX4_SIH_DRAG = 1.0
"""1/s: PX4 SIH's quadrotor airframe drag per unit mass (SIH_KDV 1 N/(m/s) on SIH_MASS 1 kg, PX4 1.15's
defaults, which airframe 10040_sihsim_quadx keeps), the opt-in ``--drag-feed-forward`` of its setpoints."""
ORIGIN = (47.397742, 8.545594, PX4_GROUND_ALT)
CENTRE = np.array([15.0, 15.0])
RING = 8.0
"""m: radius of the ring the vehicles stand on (a crossing flies its diameter, 16 m)."""
START_ALT = 3.0
"""m above the ground: every start and goal."""


def ring_point(angle_deg: float) -> np.ndarray:
    """The ground point (3,) of the ring at ``angle_deg`` (from east, counter-clockwise), ENU m."""
    a = math.radians(angle_deg)
    return np.array([CENTRE[0] + RING * math.cos(a), CENTRE[1] + RING * math.sin(a), 0.0])


def ring_spawn(name: str, kind: StackKind, angle_deg: float) -> StackSpawn:
    """The stack of vehicle ``name`` standing on the ring at ``angle_deg``."""
    lat, lon, _ = geo.local_to_geodetic(ring_point(angle_deg)[None, :], ORIGIN, "enu")
    return StackSpawn(name, kind, float(lat[0]), float(lon[0]), PX4_GROUND_ALT)


def start_ring(stacks: StackFleet, layout: Sequence[tuple[str, StackKind, float]], *, hold: bool = True) -> RealFleet:
    """A :class:`RealFleet` of one vehicle per ``(id, kind, ring angle in degrees)``, started at once
    (not waited for), kept :data:`APART` m apart, PX4 SIH flown with :data:`PX4_SIH_DRAG` fed forward."""
    return RealFleet.start(stacks, [ring_spawn(*v) for v in layout], ORIGIN, hold=hold, apart=APART, drag=PX4_SIH_DRAG)


def ring_mission(path: Path, name: str, vehicles: Sequence[RealVehicle], *, tolerance: float, **kw: Any) -> Path:
    """:func:`crossing_mission` of ``vehicles`` from where they stand."""
    return crossing_mission(path, name, [(v.id, v.ground) for v in vehicles], tolerance=tolerance, **kw)


def crossing_mission(path: Path, name: str, grounds: Sequence[tuple[str, np.ndarray]], *, tolerance: float,
                     arrival_time: float | str = 20.0, safe_distance: float = 1.0, seed: int = 1,
                     via_offset: float | None = None, via_tolerance: float = 1.0) -> Path:
    """Write a crossing mission: each vehicle ``(id, ground point)`` from :data:`START_ALT` m above its
    ground point to the antipode of it on the ring, as high; the PAZ sized for ``tolerance`` (m), the geofence's
    floor ``tolerance`` m above the ground (a vehicle within tolerance of its plan stays off it).
    ``via_offset``: each vehicle also flies through (``via_mode: pass``, within ``via_tolerance`` m)
    the point that far (m) to the left of the centre as seen from its start, as high: two legs
    instead of one diameter."""
    paz = 2.0 * (safe_distance + 2.0 * tolerance)
    lines = [f"name: {name}", "frame: enu", f"origin: {{lat: {ORIGIN[0]}, lon: {ORIGIN[1]}, alt: {ORIGIN[2]}}}",
             f"arrival_time: {arrival_time}", "limits: {vmax: 4.0, amax: 2.0}", f"paz: {{diameter: {paz:g}, height: {paz:g}}}",
             f"safe_distance: {safe_distance}", f"tracking_tolerance: {tolerance}",
             f"geofence: {{min: [0.0, 0.0, {tolerance:g}], max: [30.0, 30.0, 12.0]}}",
             f"planner: {{strategy: tau-h, particles: 40, iterations: 150, seed: {seed}}}"]
    if via_offset is not None:
        lines += ["via_mode: pass", f"via_tolerance: {via_tolerance}"]
    lines.append("vehicles:")
    for vid, g in grounds:
        goal = np.array([2 * CENTRE[0] - g[0], 2 * CENTRE[1] - g[1]])
        via = ""
        if via_offset is not None:
            u = (CENTRE - np.asarray(g[:2], float)) / np.linalg.norm(CENTRE - np.asarray(g[:2], float))
            q = CENTRE + via_offset * np.array([-u[1], u[0]])
            via = f", via: [[{q[0]:.3f}, {q[1]:.3f}, {START_ALT}]]"
        lines.append(f"  - {{id: {vid}, start: [{g[0]:.3f}, {g[1]:.3f}, {START_ALT}]{via}, goal: [{goal[0]:.3f}, {goal[1]:.3f}, {START_ALT}]}}")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
