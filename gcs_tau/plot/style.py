"""Drawing conventions every gcs-tau figure shares: vehicle colours, frame-aware axes, PAZ lines.

Axes show the mission frame the way a map does, whatever the frame: 3D views have up as
the vertical axis and top views east to the right, north up (for NED the x and y axes
are swapped and z is negated for display; the labels say so).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from numpy.typing import NDArray

from gcs_tau.core.mission import Mission

Array = NDArray[np.float64]


def vehicle_colors(n: int) -> list[Any]:
    """One distinct colour per vehicle (tab10, tab20, then a continuous map)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20" if n <= 20 else "turbo"]
    if n <= 20:
        return [cmap(i % cmap.N) for i in range(n)]
    return [cmap(x) for x in np.linspace(0.0, 1.0, n)]


def vehicle_colors_hex(n: int) -> list[str]:
    """:func:`vehicle_colors` as ``#rrggbb`` strings (the interactive page and the fleet view)."""
    from matplotlib.colors import to_hex

    return [to_hex(c) for c in vehicle_colors(n)]


def axis_labels(frame: str) -> tuple[str, str, str]:
    """Axis labels of the mission frame (``enu`` or ``ned``)."""
    if frame == "ned":
        return ("x north (m)", "y east (m)", "z down (m)")
    return ("x east (m)", "y north (m)", "z up (m)")


def xy(frame: str, pts: Array) -> tuple[Array, Array]:
    """Horizontal coordinates for a map-like top view: (east, north). ``pts`` (..., 3)."""
    pts = np.asarray(pts)
    if frame == "ned":
        return pts[..., 1], pts[..., 0]
    return pts[..., 0], pts[..., 1]


def xyz(frame: str, pts: Array) -> tuple[Array, Array, Array]:
    """3D coordinates with up as the vertical axis: (east, north, up). ``pts`` (..., 3)."""
    pts = np.asarray(pts)
    if frame == "ned":
        return pts[..., 1], pts[..., 0], -pts[..., 2]
    return pts[..., 0], pts[..., 1], pts[..., 2]


def xyz_array(frame: str, pts: Array) -> Array:
    """:func:`xyz` as one array: mission-frame points (..., 3) -> display ``[east, north, up]`` (..., 3)."""
    return np.stack(xyz(frame, pts), axis=-1)


def top_view(ax: Axes, frame: str) -> None:
    """Make ``ax`` a top view: equal aspect, grid, east right and north up (labels in ``frame``)."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    tx, ty = ("y east (m)", "x north (m)") if frame == "ned" else ("x east (m)", "y north (m)")
    ax.set_xlabel(tx)
    ax.set_ylabel(ty)


def view_3d(ax: Any, frame: str, pts: Array) -> None:
    """Label a 3D axes (``frame``) and give it equal, cubic limits around ``pts`` (K, 3), already in :func:`xyz` order."""
    lx, ly, lz = ("y east (m)", "x north (m)", "up = -z (m)") if frame == "ned" else axis_labels(frame)
    ax.set_xlabel(lx)
    ax.set_ylabel(ly)
    ax.set_zlabel(lz)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = max(float(np.max(hi - lo)), 1.0)
    mid = (lo + hi) / 2.0
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    ax.set_box_aspect((1, 1, 1))


def paz_lines(ax: Axes, mission: Mission) -> None:
    """Horizontal lines at the PAZ radius (and half-height when it differs) and the safe distance (m)."""
    D, L = mission.paz.diameter, mission.paz.height
    ax.axhline(D / 2.0, color="tab:red", ls="--", lw=1.2, label=f"PAZ radius D/2 = {D / 2:g} m")
    if not math.isclose(D, L):
        ax.axhline(L / 2.0, color="tab:red", ls=":", lw=1.2, label=f"PAZ half-height L/2 = {L / 2:g} m")
    ax.axhline(mission.safe_distance, color="k", ls="--", lw=2.0, label=f"safe distance {mission.safe_distance:g} m")


def no_data(ax: Axes, text: str) -> None:
    """Say in the middle of ``ax`` why it is empty."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
