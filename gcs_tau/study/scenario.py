"""The test cases and the statistics of the paper's simulation study (section 5), pure numpy.

Scenario (paper, section 5): 2 to 10 homogeneous UAVs in a cube of side 30 m,
``vmax = 5 m/s`` and ``amax = 2 m/s^2`` per axis, a spherical PAZ of radius 1.5 m
(``D = L = 3 m``), a safe distance of 1 m. Each vehicle flies from its start to a common
middle-point region and on to its goal, every vehicle arriving at the same time.

How a case is made (:func:`make_case`, deterministic in ``(seed, n_uav, index)``):

1. **Middle point M** uniform in the cube, kept ``r + 1.5 m`` from its faces, where
   ``r`` is the radius of the slot sphere below (so slot PAZs stay inside the cube).
2. **Slots**: the vehicles cannot all be at M (their PAZs would overlap), so each one
   passes a *slot* near M: ``n`` points of a Fibonacci sphere around M, turned by a
   seeded uniformly random rotation and scaled so that the closest two slots are
   :attr:`PaperScenario.spacing` (3 m, twice the PAZ radius: the PAZs of two vehicles at
   their slots do not even touch). A slot is the vehicle's ``via`` point, passed at a
   time the planner picks ("the parking time at the middle point is ignored").
3. **Starts and goals** uniform in the cube kept 1.5 m from its faces, by rejection:
   every start and goal is at least ``spacing`` (3 m) from every other start, goal and
   slot, so no vehicle begins, ends or waits inside another's PAZ.
4. **Slot assignment**: slots are given to vehicles by minimum total route length
   (``|start - slot| + |slot - goal|``, Hungarian algorithm), as a formation assignment
   would be; the geometry stays arbitrary and paths still converge on M.
5. **Arrival time**: the fastest time each vehicle could fly its route on straight legs
   (rest at the slot) within the per-axis limits is
   ``T_leg = min_k max(d pv(k) / vmax, sqrt(d pa(k) / amax))`` per leg (``d`` the leg's
   largest per-axis distance, ``pv``/``pa`` the exact peak factors of
   :func:`gcs_tau.core.tau.peak_factors`), the worst over tau-G, tau-J and tau-H; the
   arrival time is :attr:`PaperScenario.time_slack` (1.5) times the slowest vehicle's
   total, rounded up to a whole second. The same case (and the same arrival time) is
   given to every strategy; the slack leaves room for curved paths and delayed starts.

The paper does not say how its cases or arrival times were made; these choices are ours.

Scenario families (:attr:`PaperScenario.layout`, :data:`LAYOUTS`): ``slots`` is the above;
``common-middle`` gives every vehicle the same via point M itself (the paper's "common
middle point"): no two PAZs fit at M together, so the planner must pass the vehicles
through M one after another, in the order its timing chooses (starts and goals are kept
``spacing`` from M and each other as above).

Statistics (:func:`normalised_costs`, :func:`iterations_to_drop`, :func:`stage_shares`)
follow the paper's definitions where it gives them; see ``docs/benchmarks.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_from_dict

if TYPE_CHECKING:
    from gcs_tau.planning.cost import PeakTable

Array = NDArray[np.float64]

LAYOUTS: tuple[str, ...] = ("slots", "common-middle")
"""The scenario families of a case (see the module docstring)."""

UAV_COUNTS: tuple[int, ...] = tuple(range(2, 11))
"""The paper's fleet sizes."""

PAPER_STRATEGIES: tuple[str, ...] = ("oaat", "tau-g", "tau-h")
"""OAAT-PSO, tau-G-PSO and tau-H-PSO (section 5)."""

PASS_METHOD = "tau-h-pass"
"""Beyond the paper: tau-H-PSO whose vehicles fly through their slots (``via_mode: pass``)."""
METHODS: tuple[str, ...] = ("oaat", "tau-g", "tau-j", "tau-h", PASS_METHOD)
"""The methods a campaign can compare: the planner strategies, and tau-H flying through the via points."""


def method_parts(method: str) -> tuple[str, str]:
    """``(strategy, via_mode)`` of a method: ``tau-h-pass`` is tau-H with ``via_mode: pass``,
    every other method is its strategy with ``stop`` (the paper)."""
    if method == PASS_METHOD:
        return "tau-h", "pass"
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return method, "stop"

PAPER_TABLE1: dict[str, tuple[int, ...]] = {
    "oaat": (15, 28, 44, 59, 71, 71, 70, 73, 70),
    "tau-g": (12, 26, 38, 43, 56, 60, 61, 63, 63),
    "tau-h": (15, 26, 27, 31, 40, 45, 48, 52, 57),
}
"""Table 1 of the paper: global-PSO iterations until the mean normalised cost fell by 90 %,
for ``N_UAV`` = 2..10."""

STRATEGY_LABELS: dict[str, str] = {"oaat": "OAAT-PSO", "tau-g": "tau-G-PSO", "tau-j": "tau-J-PSO", "tau-h": "tau-H-PSO",
                                   PASS_METHOD: "tau-H-PSO, pass"}


@dataclass(frozen=True)
class PaperScenario:
    """The constants of the study (m, s, m/s, m/s^2)."""

    cube: float = 30.0
    vmax: float = 5.0
    amax: float = 2.0
    paz_radius: float = 1.5
    safe_distance: float = 1.0
    spacing: float = 3.0
    """Minimum distance between any two starts, goals and slots of different vehicles (m)."""
    time_slack: float = 1.5
    """Arrival time / fastest straight-leg time of the slowest vehicle."""
    max_draws: int = 100000
    """Rejection-sampling budget per point before the case generator gives up."""
    layout: str = "slots"
    """``slots`` (a slot per vehicle around M) or ``common-middle`` (every vehicle through M)."""


SCENARIO = PaperScenario()


@dataclass(frozen=True)
class Case:
    """One generated test case: the mission and the middle point M (m, mission frame)."""

    name: str
    n_uav: int
    index: int
    seed: int
    mission: Mission
    middle: tuple[float, float, float]


def case_rng(seed: int, n_uav: int, index: int) -> np.random.Generator:
    """The generator of case ``index`` with ``n_uav`` vehicles (independent streams per case)."""
    return np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=(int(n_uav), int(index))))


def planner_seed(seed: int, n_uav: int, index: int, replicate: int = 0) -> int:
    """The PSO seed of a case (the same for every strategy: paired comparison), < 2**63.

    ``replicate`` r > 0 gives the case's r-th other PSO seed (``bench paper --seeds K``)."""
    key = (int(n_uav), int(index), 1) + ((int(replicate),) if replicate else ())
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=key)
    return int(ss.generate_state(2, dtype=np.uint32) @ np.array([1, 2**32], dtype=np.uint64)) & (2**63 - 1)


def fibonacci_sphere(n: int) -> Array:
    """``n`` well spread unit vectors (n, 3) (golden-angle spiral; antipodal pair for n = 2)."""
    if n == 1:
        return np.array([[0.0, 0.0, 1.0]])
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def _min_pair_distance(p: Array) -> float:
    if len(p) < 2:
        return math.inf
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(p), 1)].min())


def slot_offsets(n: int, spacing: float, rng: np.random.Generator) -> Array:
    """Slot offsets from M (n, 3): a randomly rotated Fibonacci sphere, closest pair ``spacing`` m apart."""
    from scipy.spatial.transform import Rotation

    unit = Rotation.random(random_state=rng).apply(fibonacci_sphere(n))
    if n == 1:
        return np.zeros((1, 3))
    return unit * (spacing / _min_pair_distance(unit))


@lru_cache(maxsize=8)
def _k_grid_table(law: str) -> PeakTable:
    from gcs_tau.core import tau
    from gcs_tau.planning.cost import PeakTable

    hi = 1.0 if tau.K_RANGE[law].high_closed else tau.K_RANGE[law].high - 0.01
    k = np.linspace(0.05, hi, 40)
    return PeakTable(law, k, *tau.peak_factors(law, k))


def fastest_leg_time(distance: Array, vmax: float, amax: float,
                     laws: Sequence[str] = ("tau-g", "tau-j", "tau-h")) -> Array:
    """Fastest straight-leg duration (s) for per-axis distances ``distance`` (..., 3) (m).

    The planner's :func:`~gcs_tau.planning.timing.segment_min_time` on straight legs (equal k on
    every axis: ``min_k max(d pv(k)/vmax, sqrt(d pa(k)/amax))``, ``d`` the largest per-axis
    distance) over a grid of 40 exact peak factors in each law's range, worst over ``laws``.
    """
    from gcs_tau.planning.timing import segment_min_time

    d = np.asarray(distance, dtype=float)
    out = np.zeros(d.shape[:-1])
    for law in laws:
        out = np.maximum(out, segment_min_time(d, vmax, amax, _k_grid_table(law), straight=True))
    return out


def arrival_time(routes: Array, sc: PaperScenario = SCENARIO) -> float:
    """The arrival time of a case: ``time_slack`` x the slowest route's straight-leg time, rounded up (s).

    ``routes`` (N, m+1, 3): start, via points, goal of every vehicle.
    """
    legs = np.diff(routes, axis=1)  # (N, m, 3)
    total = fastest_leg_time(legs, sc.vmax, sc.amax).sum(axis=1)
    return float(math.ceil(sc.time_slack * float(total.max())))


def _draw_far(rng: np.random.Generator, taken: list[Array], lo: float, hi: float, spacing: float,
              budget: int) -> Array:
    for _ in range(budget):
        p = rng.uniform(lo, hi, size=3)
        if not taken or np.min(np.linalg.norm(np.asarray(taken) - p, axis=1)) >= spacing:
            return p
    raise RuntimeError(f"case generator: no point {spacing:g} m from {len(taken)} others after {budget} draws")


def make_case(n_uav: int, index: int, seed: int, sc: PaperScenario = SCENARIO) -> Case:
    """Generate case ``index`` with ``n_uav`` vehicles (see the module docstring)."""
    from scipy.optimize import linear_sum_assignment

    if n_uav < 1:
        raise ValueError(f"n_uav must be >= 1, got {n_uav}")
    if sc.layout not in LAYOUTS:
        raise ValueError(f"unknown scenario {sc.layout!r}; expected one of {', '.join(LAYOUTS)}")
    rng = case_rng(seed, n_uav, index)
    offsets = slot_offsets(n_uav, sc.spacing, rng)
    if sc.layout == "common-middle":
        offsets = np.zeros_like(offsets)  # the rotation is still drawn: the same M, starts, goals stream
    r = float(np.max(np.linalg.norm(offsets, axis=1)))
    margin_m = r + sc.paz_radius
    middle = rng.uniform(margin_m, sc.cube - margin_m, size=3)
    slots = middle + offsets
    taken: list[Array] = [s for s in slots]
    starts, goals = [], []
    for _ in range(n_uav):
        s = _draw_far(rng, taken, sc.paz_radius, sc.cube - sc.paz_radius, sc.spacing, sc.max_draws)
        taken.append(s)
        starts.append(s)
    for _ in range(n_uav):
        g = _draw_far(rng, taken, sc.paz_radius, sc.cube - sc.paz_radius, sc.spacing, sc.max_draws)
        taken.append(g)
        goals.append(g)
    S, G = np.array(starts), np.array(goals)
    cost = np.linalg.norm(S[:, None, :] - slots[None, :, :], axis=-1) + np.linalg.norm(
        slots[None, :, :] - G[:, None, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    via = slots[cols[np.argsort(rows)]]
    routes = np.stack([S, via, G], axis=1)
    T = arrival_time(routes, sc)
    name = f"{'paper' if sc.layout == 'slots' else 'paper-cm'}-n{n_uav:02d}-c{index:03d}"
    r3 = lambda p: [round(float(x), 6) for x in p]  # readable missions, exact same input everywhere
    data = {
        "name": name,
        "frame": "enu",
        "arrival_time": T,
        "limits": {"vmax": sc.vmax, "amax": sc.amax},
        "paz": {"diameter": 2.0 * sc.paz_radius, "height": 2.0 * sc.paz_radius},
        "safe_distance": sc.safe_distance,
        "geofence": {"min": [0.0, 0.0, 0.0], "max": [sc.cube] * 3},
        "planner": {"seed": planner_seed(seed, n_uav, index)},
        "vehicles": [
            {"id": f"uav{i + 1}", "start": r3(S[i]), "via": [r3(via[i])], "goal": r3(G[i])} for i in range(n_uav)
        ],
    }
    mission = mission_from_dict(data, f"<{name}>")
    mx, my, mz = (float(x) for x in np.round(middle, 6))
    return Case(name, n_uav, index, int(seed), mission, (mx, my, mz))


# --------------------------------------------------------------------------- statistics


def normalised_costs(histories: Sequence[Sequence[float]], length: int) -> Array:
    """Per-case normalised best cost (cases, length): ``(f(m) - f_end) / (f(0) - f_end)``.

    ``histories[c][m]`` is the global PSO's best cost after iteration ``m`` (0 = after
    initialisation), non-increasing. Each is padded with its last value to ``length``
    (a run that stopped early keeps its best) and cut to ``length``; ``f_end`` is the
    best cost at ``length - 1``. A case whose cost never changed is all zeros (it started
    converged). So every curve goes from 1 to 0; "reduced by 90 %" is <= 0.1.
    """
    out = np.zeros((len(histories), length))
    for c, h in enumerate(histories):
        a = np.asarray(h, dtype=float)[:length]
        if a.size == 0:
            raise ValueError(f"case {c}: empty cost history")
        if a.size < length:
            a = np.concatenate([a, np.full(length - a.size, a[-1])])
        span = a[0] - a[-1]
        out[c] = (a - a[-1]) / span if span > 0 else 0.0
    return out


def iterations_to_drop(mean_curve: Array, drop: float = 0.9) -> int | None:
    """First iteration at which a normalised curve (from 1 to 0) is ``<= 1 - drop``; None if never."""
    hit = np.flatnonzero(np.asarray(mean_curve) <= 1.0 - drop + 1e-12)
    return int(hit[0]) if hit.size else None


def stage_shares(stages: Sequence[str | None], names: Sequence[str] = ("global", "cr-dst", "cr-iiw")) -> dict[str, float]:
    """Percentage of cases solved in each stage (``None``/other = unsolved), plus ``unsolved``."""
    n = len(stages)
    out = {s: (100.0 * sum(1 for x in stages if x == s) / n if n else math.nan) for s in names}
    out["unsolved"] = 100.0 - sum(out[s] for s in names) if n else math.nan
    return out
