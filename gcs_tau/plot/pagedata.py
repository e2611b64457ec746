"""What the interactive page of a plan or a flight shows, as plain arrays (pure numpy, no drawing).

Everything is in the mission frame (m) on the mission clock (s); the page turns it into
display coordinates (:func:`gcs_tau.plot.style.xyz`) when it draws. :func:`plan_page_data`
samples a plan, :func:`flight_page_data` adds what a flight log holds (flown tracks, the
tracking error over time, the summary's per-vehicle figures).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory, stack_states
from gcs_tau.planning import proof
from gcs_tau.planning.planfile import Plan
from gcs_tau.plot.series import pairwise_distances, time_grid

Array = NDArray[np.float64]

PATH_SAMPLES = 601
"""Most samples of each drawn path (the step is at most 0.1 s below this)."""

FRAME_STEP = 0.5
"""s: the time slider's step (longer missions get fewer, wider steps, see :data:`MAX_FRAMES`)."""

MAX_FRAMES = 121
"""Most positions of the time slider (the page's size grows with frames x vehicles)."""

CLOSEST_DT = 0.1
"""s: the initial sample step of the closest-pair search, the one :func:`gcs_tau.planning.verify.verify_plan` uses."""


@dataclass(frozen=True)
class Closest:
    """The plan's closest pair: ``value`` m apart at ``t`` s, vehicles ``pair``, positions ``points`` (2, 3)."""

    value: float
    t: float
    pair: tuple[str, str]
    points: Array


@dataclass(frozen=True)
class VehicleRow:
    """One row of the page's per-vehicle table (m, s, m/s, m/s^2; None where it does not apply).

    ``peak_v``/``peak_a`` are the largest per-axis peaks; ``stage`` the planner stage that
    settled the vehicle. For a flight: ``rms``/``max`` tracking error (m),
    ``arrival_position_error`` (m) and ``arrival_time_error`` (s, positive = late), from ``summary.json``.
    """

    id: str
    length: float
    delay: float
    peak_v: float
    peak_a: float
    stage: str
    rms: float | None = None
    max: float | None = None
    arrival_position_error: float | None = None
    arrival_time_error: float | None = None


@dataclass(frozen=True)
class Flown:
    """One vehicle's flown track during the mission: ``t`` (n,) s, ``pos`` (n, 3) m, ``error`` (n,) m
    (distance to the plan at the same mission time)."""

    t: Array
    pos: Array
    error: Array


@dataclass(frozen=True)
class PageData:
    """Everything the interactive page draws (mission frame, mission clock).

    ``t`` (S,) the path samples and ``path`` (N, S, 3) the planned positions on them;
    ``min_sep`` (S,) the fleet's minimum separation there; ``frame_t`` (F,) the slider's
    times and ``frame_p`` (N, F, 3) the planned positions at them (``frame_flown`` the
    flown ones, NaN where the track does not cover the time); ``paz_semi_axes`` (3,)
    ``(D/2, D/2, L/2)`` m, the ellipsoid of Eq. 13 around each vehicle; ``via`` per vehicle
    (m_i, 3).
    """

    title: str
    frame: str
    ids: tuple[str, ...]
    t: Array
    path: Array
    min_sep: Array
    starts: Array
    goals: Array
    via: tuple[Array, ...]
    frame_t: Array
    frame_p: Array
    paz_semi_axes: Array
    safe_distance: float
    closest: Closest | None
    rows: tuple[VehicleRow, ...]
    facts: tuple[tuple[str, str], ...]
    flown: Mapping[str, Flown] = field(default_factory=dict)
    frame_flown: Array | None = None
    tracking_limit: float | None = None
    abort_reason: str | None = None


def frame_times(t_end: float, extra: Sequence[float] = ()) -> Array:
    """The slider's times on ``[0, t_end]``: every :data:`FRAME_STEP` s (at most :data:`MAX_FRAMES`),
    plus the times ``extra`` (the closest pair's moment), sorted, without duplicates."""
    n = int(min(MAX_FRAMES, max(2, math.ceil(t_end / FRAME_STEP) + 1))) if t_end > 0 else 2
    base = np.linspace(0.0, max(float(t_end), 0.0), n)
    return np.unique(np.round(np.concatenate([base, np.asarray(extra, float)]), 6))


def closest_pair(trajectories: Mapping[str, Trajectory], t_end: float) -> Closest | None:
    """The smallest centre distance of the plan (:func:`gcs_tau.planning.proof.minimum_distance`
    with the verifier's step): None with fewer than two vehicles."""
    ids = list(trajectories)
    if len(ids) < 2:
        return None
    trajs = [trajectories[i] for i in ids]
    value, t, (i, j) = proof.minimum_distance(trajs, t_end, dt=CLOSEST_DT)
    points = np.stack([trajs[i].state(np.array([t]))[0][0], trajs[j].state(np.array([t]))[0][0]])
    return Closest(float(value), float(t), (ids[i], ids[j]), points)


def plan_rows(plan: Plan) -> tuple[VehicleRow, ...]:
    """The per-vehicle table of a plan (exact length and peaks from the trajectories)."""
    stages = plan.metrics.get("vehicle_stage", {}) if isinstance(plan.metrics, dict) else {}
    return tuple(
        VehicleRow(vid, float(tr.length()), float(tr.t_start), float(tr.peak_velocity().max()),
                   float(tr.peak_acceleration().max()), str(stages.get(vid, plan.stage or "-")))
        for vid, tr in plan.trajectories.items()
    )


def plan_end(plan: Plan) -> float:
    """s: the end of the plan's mission clock (the arrival time, or the latest trajectory end)."""
    return float(max([plan.mission.arrival_time] + [tr.t_end for tr in plan.trajectories.values()]))


def plan_page_data(plan: Plan, title: str, facts: Sequence[tuple[str, str]] = ()) -> PageData:
    """Sample ``plan`` for its page: paths, slider positions, minimum separation, closest pair, table."""
    m = plan.mission
    ids = tuple(plan.trajectories)
    trajs = [plan.trajectories[i] for i in ids]
    t_end = plan_end(plan)
    t = time_grid(t_end, max_samples=PATH_SAMPLES, step=0.1)
    path = stack_states(trajs, t)[0]
    min_sep = pairwise_distances(path).min(axis=(0, 1)) if len(ids) > 1 else np.full(t.shape, np.inf)
    closest = closest_pair(plan.trajectories, t_end)
    ft = frame_times(t_end, [closest.t] if closest else [])
    frame_p = stack_states(trajs, ft)[0]
    specs = {v.id: v for v in m.vehicles}
    via = tuple(np.array(specs[i].via, float).reshape(-1, 3) if i in specs else np.zeros((0, 3)) for i in ids)
    return PageData(
        title=title, frame=m.frame, ids=ids, t=t, path=path, min_sep=min_sep,
        starts=np.array([tr.start for tr in trajs]), goals=np.array([tr.goal for tr in trajs]), via=via,
        frame_t=ft, frame_p=frame_p,
        paz_semi_axes=np.array([m.paz.diameter / 2.0, m.paz.diameter / 2.0, m.paz.height / 2.0]),
        safe_distance=float(m.safe_distance), closest=closest, rows=plan_rows(plan), facts=tuple(facts),
    )


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def flown_tracks(tracks: Mapping[str, Any], plan: Plan) -> dict[str, Flown]:
    """Each track's mission part (``0 <= t <= end of plan``) and its distance to the plan at the same time."""
    t_end = plan_end(plan)
    out: dict[str, Flown] = {}
    for vid, tr in tracks.items():
        if vid not in plan.trajectories or not len(tr.t):
            continue
        sel = (tr.t >= 0.0) & (tr.t <= t_end)
        if not sel.any():
            continue
        t, pos = tr.t[sel], tr.pos[sel]
        err = np.linalg.norm(pos - plan.trajectories[vid].state(t)[0], axis=-1)
        out[vid] = Flown(t, pos, err)
    return out


def positions_at(tracks: Mapping[str, Any], ids: Sequence[str], at: Array) -> Array:
    """Positions (N, F, 3) of the tracks (``t`` (n,), ``pos`` (n, 3) each) at times ``at`` (F,), linearly
    interpolated; NaN outside each track and for vehicles without one."""
    out = np.full((len(ids), len(at), 3), np.nan)
    for k, vid in enumerate(ids):
        f = tracks.get(vid)
        if f is None or len(f.t) < 2:
            continue
        inside = (at >= f.t[0]) & (at <= f.t[-1])
        for a in range(3):
            out[k, inside, a] = np.interp(at[inside], f.t, f.pos[:, a])
    return out


def flight_page_data(plan: Plan, tracks: Mapping[str, Any], summary: Mapping[str, Any], title: str,
                     facts: Sequence[tuple[str, str]] = ()) -> PageData:
    """The page of a flight: the plan's page data with the flown tracks, their positions at the slider's
    times, the tracking error and the summary's per-vehicle figures (``tracks``: id ->
    :class:`gcs_tau.flight.log.Track`, ``summary``: ``summary.json``)."""
    base = plan_page_data(plan, title, facts)
    flown = flown_tracks(tracks, plan)
    per = summary.get("vehicles") if isinstance(summary.get("vehicles"), dict) else {}
    rows = []
    for r in base.rows:
        v = per.get(r.id) if isinstance(per, dict) else None
        v = v if isinstance(v, dict) else {}
        rows.append(VehicleRow(r.id, r.length, r.delay, r.peak_v, r.peak_a, r.stage, _number(v.get("rms_tracking_error")),
                               _number(v.get("peak_tracking_error")), _number(v.get("position_error_at_arrival")),
                               _number(v.get("arrival_time_error"))))
    reason = summary.get("abort_reason")
    return replace(base, rows=tuple(rows), flown=flown, frame_flown=positions_at(tracks, base.ids, base.frame_t),
                   tracking_limit=_number(summary.get("tracking_limit")), abort_reason=str(reason) if reason else None)
