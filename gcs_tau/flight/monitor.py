"""The live monitor (pure): tracking errors, separation, link and mode problems -> abort or not.

:func:`tracking_errors` is the one measure of tracking error: the live monitor aborts on it
sample by sample, and the flight summary reports its maximum and RMS over the same samples
(:func:`gcs_tau.flight.summary.vehicle_figures`), so a completed flight never reports an
error above the limit it was flown with.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory

Array = NDArray[np.float64]

PREDICTION_HORIZON = 0.5
"""s: the monitor extrapolates a vehicle's last position at most this far ahead."""


LINK_LOST_REMEDY = "to fly: bring the vehicles within range of a steadier link (antenna, fewer vehicles per link), or a longer --link-timeout"
"""What helps when a vehicle falls silent."""
UNREPORTED_REMEDY = ("a vehicle that still speaks but reports no position cannot be monitored: look for what stops its "
                     "GLOBAL_POSITION_INT (another ground station or script changing its streams, a router dropping them)")
"""What helps when a vehicle keeps sending HEARTBEATs (or other messages) but no position."""
SEPARATION_REMEDY = ("the vehicles left their plan: to fly, make them track it (`gcs-tau tune`, a slower mission) or plan with a "
                     "larger tracking_tolerance")
"""What helps when two vehicles come closer than the mission allows."""
TRACKING_REMEDY = ("to fly: make the vehicle track closer (`gcs-tau tune`, a slower mission), or plan with a larger "
                   "tracking_tolerance (or fly with --max-tracking-error)")
"""What helps when a vehicle is too far from where its plan is."""


@dataclass(frozen=True)
class Sample:
    """Latest telemetry of one vehicle: ``t`` mission time (s), ``pos``/``vel`` (3,) mission frame."""

    t: float
    pos: Array
    vel: Array


@dataclass(frozen=True)
class Assessment:
    """What the live monitor sees at mission time ``t``: tracking ``errors`` (m) per vehicle,
    the ``worst`` of them, the closest pair ``min_sep`` (m, (id, id)), how many vehicles
    are ``on_track`` (error within half the limit), and the ``abort`` reason or None."""

    t: float
    errors: dict[str, float]
    worst: tuple[str, float] | None
    min_sep: tuple[float, tuple[str, str]] | None
    on_track: int
    abort: str | None


def tracking_errors(t: Array, pos: Array, plan: Trajectory) -> Array:
    """Tracking error (m) of positions ``pos`` (n, 3) reported at mission times ``t`` (n,):
    the distance to where the plan is at those times (mission frame)."""
    t = np.asarray(t, float)
    if len(t) == 0:
        return np.zeros(0)
    return np.asarray(np.linalg.norm(np.asarray(pos, float) - plan.state(t)[0], axis=-1), float)


def predicted(samples: Mapping[str, Sample], t: float, horizon: float = PREDICTION_HORIZON) -> dict[str, Array]:
    """Each vehicle's position (3,) extrapolated with its velocity to mission time ``t``
    (at most ``horizon`` s ahead of its sample, never back before it)."""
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
    errors: Mapping[str, float],
    *,
    silent_for: Mapping[str, float],
    mode_problems: Mapping[str, str],
    unreported_for: Mapping[str, float] | None = None,
    safe_distance: float,
    tracking_limit: float,
    link_timeout: float,
    tracking_from: str = "the mission's tracking_tolerance",
) -> Assessment:
    """The live monitor (pure). ``errors`` the largest :func:`tracking_errors` of each vehicle
    over the samples since the last assessment (empty before the mission); ``samples`` the
    latest of each (for the separation); ``silent_for`` seconds since each vehicle's last
    message; ``unreported_for`` seconds since its last position report; ``mode_problems`` vehicles
    that left their mode. Abort reasons in order: link loss (a vehicle silent, or speaking but
    reporting no position: heartbeats alone do not keep a vehicle monitored), mode, separation,
    tracking error; each names the vehicles, the figure against its limit (and where the limit
    comes from: ``tracking_from``) and what to do. Judged per vehicle: on a link shared with
    others, one vehicle lost is named alone while the others keep the link alive."""
    errors = dict(errors)
    worst = max(errors.items(), key=lambda kv: kv[1]) if errors else None
    sep = closest_pair(predicted(samples, t))
    on_track = sum(1 for e in errors.values() if e <= 0.5 * tracking_limit)
    abort = None
    unreported = dict(unreported_for or {})
    silent = {v for v, age in silent_for.items() if age > link_timeout}
    mute = {v for v, age in unreported.items() if age > link_timeout} - silent
    if silent or mute:
        said = [f"{v} silent for {silent_for[v]:.1f} s" if v in silent else
                f"{v} reports no position for {unreported[v]:.1f} s (it still speaks)" for v in sorted(silent | mute)]
        abort = (f"link lost: {', '.join(said)} (timeout {link_timeout:g} s: --link-timeout); {LINK_LOST_REMEDY}"
                 + (f"; {UNREPORTED_REMEDY}" if mute else ""))
    elif mode_problems:
        abort = "; ".join(f"{v} {why}" for v, why in sorted(mode_problems.items()))
    elif sep is not None and sep[0] < safe_distance:
        abort = (f"separation {sep[0]:.2f} m between {sep[1][0]} and {sep[1][1]} below safe_distance {safe_distance:g} m "
                 f"(the mission's safe_distance); {SEPARATION_REMEDY}")
    elif worst is not None and worst[1] > tracking_limit:
        abort = f"tracking error of {worst[0]} is {worst[1]:.2f} m (limit {tracking_limit:g} m: {tracking_from}); {TRACKING_REMEDY}"
    return Assessment(t, errors, worst, sep, on_track, abort)
