"""The modified PSO of Algorithm 1 / Eq. 17, vectorised over the swarm.

Eq. 17 per particle ``i`` and iteration ``m``::

    v <- w v + phi1 r1 (pBest_i - p) + phi2 r2 (gBest - p)
    p <- p + v,        w = w_max - m (w_max - w_min) / IterMax

with ``r1``, ``r2`` ~ U(0, 1) drawn per particle and per dimension from a seeded
``numpy.random.Generator``. Velocities are clamped to ``vclamp`` times the box width;
a particle leaving the box is reflected back into it (its velocity component reversed;
never wrap-around). Termination as the paper: after a *feasible* global best has been
found (collision-free and within the limits), stop when no better solution comes in the
next ``patience`` (5) iterations; otherwise at ``IterMax``, or earlier by the stagnation
exit: when the best solution is infeasible and for ``stall`` iterations neither its
conflict count has fallen nor its cost by ``stall_gain`` (relative), the run gives up
(the next stage is the better use of the time).

The objective takes the whole swarm ``(P, D)`` and returns an :class:`Evaluation`.
Normalisation of mixed variables (Eq. 18) is the caller's job: the box here is the
normalised one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PSOSettings:
    """Swarm size, IterMax and the constants of Eq. 17 (Shi-Eberhart inertia schedule)."""

    particles: int = 40
    iterations: int = 150
    w_max: float = 0.9
    w_min: float = 0.4
    phi1: float = 2.0
    phi2: float = 2.0
    vclamp: float = 0.2
    patience: int = 5
    stall: int = 60
    stall_gain: float = 1e-3


@dataclass(frozen=True)
class Evaluation:
    """Objective values for a swarm: ``cost`` (P,), ``feasible`` (P,) bool, ``conflicts`` (P,) int."""

    cost: Array
    feasible: NDArray[np.bool_]
    conflicts: NDArray[np.int_]


@dataclass(frozen=True)
class PSOResult:
    """Best position ``x`` (D,), its cost, feasibility and conflicts; ``iterations`` run;
    ``history``: best cost after initialisation (index 0) and after every iteration."""

    x: Array
    cost: float
    feasible: bool
    conflicts: int
    iterations: int
    history: tuple[float, ...]


Objective = Callable[[Array], Evaluation]
Progress = Callable[[int, float, int], None]


def minimize(
    objective: Objective,
    lo: Array,
    hi: Array,
    settings: PSOSettings,
    rng: np.random.Generator,
    *,
    initial: Array | None = None,
    callback: Progress | None = None,
    budget: int | None = None,
) -> PSOResult:
    """Minimise ``objective`` over the box ``[lo, hi]`` (D,) with Algorithm 1.

    ``initial`` ``(k, D)``: optional particles replacing the first ``k`` random ones
    (clipped into the box). ``callback(iteration, best_cost, best_conflicts)`` is called
    after initialisation (iteration 0) and after every iteration. ``budget``: run at most
    this many iterations (default IterMax); the inertia schedule still spans IterMax, so
    a run that stops before its budget is exactly the run without one.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    span = hi - lo
    P, D = settings.particles, lo.size
    vmax = settings.vclamp * span
    x = lo + rng.random((P, D)) * span
    v = (2.0 * rng.random((P, D)) - 1.0) * vmax
    if initial is not None:
        init = np.clip(np.atleast_2d(np.asarray(initial, dtype=float)), lo, hi)[:P]
        x[: init.shape[0]] = init
    ev = objective(x)
    pbest, pcost = x.copy(), ev.cost.copy()
    g = int(np.argmin(pcost))
    gbest, gcost = pbest[g].copy(), float(pcost[g])
    gfeas, gconf = bool(ev.feasible[g]), int(ev.conflicts[g])
    history = [gcost]
    if callback is not None:
        callback(0, gcost, gconf)
    stale = 0
    # stagnation exit: iterations since the best last made progress (fewer conflicts, or a
    # cost below (1 - stall_gain) times the cost at the last progress)
    fewest, mark, stuck = gconf, gcost, 0
    it = 0
    last = settings.iterations if budget is None else min(budget, settings.iterations)
    for it in range(1, last + 1):
        w = settings.w_max - (it - 1) * (settings.w_max - settings.w_min) / settings.iterations
        r1 = rng.random((P, D))
        r2 = rng.random((P, D))
        v = w * v + settings.phi1 * r1 * (pbest - x) + settings.phi2 * r2 * (gbest - x)
        np.clip(v, -vmax, vmax, out=v)
        x = x + v
        over, under = x > hi, x < lo
        x = np.where(over, 2.0 * hi - x, np.where(under, 2.0 * lo - x, x))
        v = np.where(over | under, -v, v)
        np.clip(x, lo, hi, out=x)
        ev = objective(x)
        better = ev.cost < pcost
        pbest[better] = x[better]
        pcost[better] = ev.cost[better]
        g = int(np.argmin(pcost))
        improved = pcost[g] < gcost
        if improved:
            gbest, gcost = pbest[g].copy(), float(pcost[g])
            gfeas, gconf = bool(ev.feasible[g]), int(ev.conflicts[g])
        history.append(gcost)
        if callback is not None:
            callback(it, gcost, gconf)
        if gfeas:
            stale = 0 if improved else stale + 1
            if stale >= settings.patience:
                break
        elif gconf < fewest or gcost < mark * (1.0 - settings.stall_gain):
            fewest, mark, stuck = min(gconf, fewest), gcost, 0
        else:
            stuck += 1
            if stuck >= settings.stall:
                break
    return PSOResult(gbest, gcost, gfeas, gconf, it, tuple(history))


@dataclass(frozen=True)
class Normalisation:
    """Eq. 18: the linear map ``z = b x + c`` taking ``[x_min, x_max]`` onto ``[k_min, k_max]``.

    Applied per variable (arrays (D,)) so that durations, delays and waypoint coordinates
    share the coupling coefficients' range in the swarm. A variable with
    ``x_max == x_min`` is constant (``b = 0``; it decodes to ``x_min``).
    """

    b: Array
    c: Array
    x_min: Array

    @classmethod
    def between(cls, x_min: Array, x_max: Array, k_min: float, k_max: float) -> Normalisation:
        """The map taking ``[x_min, x_max]`` (per variable) onto ``[k_min, k_max]``."""
        x_min = np.asarray(x_min, dtype=float)
        x_max = np.asarray(x_max, dtype=float)
        width = x_max - x_min
        fixed = width <= 0.0
        w = np.where(fixed, 1.0, width)
        b = np.where(fixed, 0.0, (k_max - k_min) / w)
        c = np.where(fixed, k_min, (x_max * k_min - x_min * k_max) / w)
        return cls(b, c, x_min)

    def forward(self, x: Array) -> Array:
        """Physical -> normalised (broadcast over leading axes)."""
        return self.b * x + self.c

    def inverse(self, z: Array) -> Array:
        """Normalised -> physical."""
        safe = np.where(self.b == 0.0, 1.0, self.b)
        return np.where(self.b == 0.0, self.x_min, (z - self.c) / safe)
