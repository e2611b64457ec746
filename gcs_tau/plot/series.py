"""A plan sampled for its figure: the common time grid, pairwise distances, the most endangered vehicle (pure numpy).

Positions are in the mission frame (m), times on the mission clock (s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.trajectory import Trajectory, stack_states

Array = NDArray[np.float64]

MAX_SAMPLES = 4001
"""Time samples per curve (the grid step is at most 0.05 s below this)."""


@dataclass(frozen=True)
class PlanSeries:
    """A plan sampled on a common time grid.

    ``ids`` (N,); ``t`` (S,) s; ``p``, ``v``, ``a`` (N, S, 3) mission frame; ``dist``
    (N, N, S) Euclidean distances (m, ``inf`` on the diagonal); ``min_sep`` (S,) the
    fleet's minimum separation at each time; ``endangered`` index of the most endangered
    vehicle (see :func:`most_endangered`).
    """

    ids: tuple[str, ...]
    t: Array
    p: Array
    v: Array
    a: Array
    dist: Array
    min_sep: Array
    endangered: int


def time_grid(t_end: float, max_samples: int = MAX_SAMPLES, step: float = 0.05) -> Array:
    """Grid on ``[0, t_end]`` (s) with step ``<= step`` s, at most ``max_samples`` points."""
    if not t_end > 0.0:
        return np.array([0.0, 1.0])
    n = int(min(max_samples, max(201, math.ceil(t_end / step) + 1)))
    return np.linspace(0.0, float(t_end), n)


def pairwise_distances(p: Array) -> Array:
    """``p`` (N, S, 3) -> Euclidean distances (N, N, S), ``inf`` on the diagonal."""
    d = np.linalg.norm(p[:, None, :, :] - p[None, :, :, :], axis=-1)
    idx = np.arange(p.shape[0])
    d[idx, idx, :] = np.inf
    return d


def most_endangered(dist: Array, t: Array, danger: float) -> int:
    """Index of the most endangered vehicle.

    The vehicle whose closest approach to any other vehicle is the smallest; the two
    vehicles of the closest pair tie, and the tie goes to the one that spends more time
    within ``danger`` m of some other vehicle (then the lower index). ``dist`` (N, N, S),
    ``t`` (S,).
    """
    n = dist.shape[0]
    if n < 2:
        return 0
    closest = dist.min(axis=(1, 2))  # (N,)
    near = (dist.min(axis=1) < danger).astype(float)  # (N, S)
    dt = np.gradient(t) if t.size > 1 else np.ones_like(t)
    exposure = near @ dt  # s spent within `danger` of someone
    best = np.flatnonzero(np.isclose(closest, closest.min(), rtol=1e-9, atol=1e-9))
    return int(best[np.argmax(exposure[best])])


def sample_plan(trajectories: Mapping[str, Trajectory], t_end: float, danger: float) -> PlanSeries:
    """Sample every trajectory on :func:`time_grid` of ``[0, t_end]`` (vehicle order of the mapping)."""
    ids = tuple(trajectories)
    t = time_grid(t_end)
    p, v, a = stack_states([trajectories[i] for i in ids], t)
    dist = pairwise_distances(p)
    min_sep = dist.min(axis=(0, 1)) if len(ids) > 1 else np.full(t.shape, np.inf)
    return PlanSeries(ids, t, p, v, a, dist, min_sep, most_endangered(dist, t, danger))
