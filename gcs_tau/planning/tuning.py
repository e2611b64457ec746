"""The planner's constants (:class:`Tuning`) and the coupling-coefficient box they set per law."""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs_tau.core import tau
from gcs_tau.planning import conflict
from gcs_tau.planning.cost import CostWeights
from gcs_tau.planning.pso import PSOSettings


@dataclass(frozen=True)
class Tuning:
    """Planner constants (the cost weights, PSO constants and stage settings are summarised in ``docs/plan-format.md``).

    ``k_low``: smallest k searched; ``k_high_open``: largest k for the open ranges of
    tau-G/tau-J (tau-H searches up to its closed bound 1); ``margin``: target
    interpolation margin in PAZ units (sets the planning time step); ``max_waypoints``:
    the largest ``N_w`` of CR-IIW; ``max_samples``: cap of the planning grid (longer
    missions get a coarser grid and a proportionally larger margin: still sound);
    ``full_budget_fleet``: fleets up to this size give the global stage the whole IterMax;
    a larger fleet of N vehicles stops it after ``max(min_global_iterations, IterMax *
    (full_budget_fleet / N)^2)`` iterations (its inertia schedule still spans IterMax: a run
    that ends earlier is unchanged); a global iteration evaluates all N vehicles and their
    close pairs (~N to N^2 times a CR-DST iteration), and the CR stages remove a large
    fleet's conflicts several times more cheaply (issue 27, ``docs/benchmarks.md``);
    ``seed_initial``: put one deterministic particle in
    every swarm (straight lines for the global stage, the current trajectory for the
    CR stages) so no stage returns worse than its starting point; ``pso``: the constants
    of Eq. 17 and the termination patience (its ``particles``/``iterations`` are replaced
    by the mission's planner settings).
    """

    weights: CostWeights = field(default_factory=CostWeights)
    k_low: float = 0.05
    k_high_open: float = 0.495
    margin: float = 0.02
    max_waypoints: int = 3
    seed_initial: bool = True
    window: int = conflict.DEFAULT_WINDOW
    max_samples: int = 2000
    full_budget_fleet: int = 10
    min_global_iterations: int = 5
    pso: PSOSettings = field(default_factory=PSOSettings)


def global_iterations(tuning: Tuning, iterations: int, n_vehicles: int) -> int:
    """IterMax of the global stage for a fleet of ``n_vehicles`` (see :class:`Tuning`)."""
    if n_vehicles <= tuning.full_budget_fleet:
        return iterations
    scaled = -(-iterations * tuning.full_budget_fleet**2 // n_vehicles**2)  # ceil
    return min(iterations, max(tuning.min_global_iterations, scaled))


def k_bounds(law: str, tuning: Tuning) -> tuple[float, float]:
    """The k box searched for ``law``: ``[k_low, 1]`` for tau-H, ``[k_low, k_high_open]`` otherwise."""
    return (tuning.k_low, 1.0 if tau.K_RANGE[law].high_closed else tuning.k_high_open)
