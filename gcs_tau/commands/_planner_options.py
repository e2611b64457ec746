"""The planner's command-line options and progress bar, shared by ``gcs-tau plan`` and ``gcs-tau fly``.

Kept apart from :mod:`gcs_tau.planning.planner` so that building the ``gcs-tau`` argument
parser does not import the numerical core (only :mod:`gcs_tau.core.mission`, for the strategy names).
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from gcs_tau.commands._values import SEED, integer
from gcs_tau.core.mission import STRATEGIES

if TYPE_CHECKING:
    from gcs_tau.core.mission import Mission


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--strategy --seed --particles --iterations`` (defaults: the mission's)."""
    g = parser.add_argument_group("planner (override the mission's planner settings)")
    g.add_argument("--strategy", choices=STRATEGIES, default=None, help="tau-h (default), tau-g, tau-j or oaat")
    g.add_argument("--seed", type=SEED, default=None, metavar="N", help="random seed (same seed = same plan)")
    g.add_argument("--particles", type=integer(2, 100000), default=None, metavar="P", help="PSO swarm size")
    g.add_argument("--iterations", type=integer(1, 1000000), default=None, metavar="I", help="PSO IterMax per stage")


def planner_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`plan_mission` given on the command line."""
    return {k: getattr(args, k, None) for k in ("strategy", "seed", "particles", "iterations")}


class PlanProgress:
    """The planner's progress bar on stderr (tqdm): stage, iteration of the current PSO run
    out of its IterMax, conflicts left, best cost and an upper bound of the run's time left.

    A ``progress`` callback of :func:`gcs_tau.planning.planner.plan_mission`; each PSO run
    (the global stage, each vehicle's local run in CR-DST and CR-IIW) restarts the bar.
    ``close()`` removes it.
    """

    def __init__(self, mission: Mission, iterations: int | None, *, enabled: bool) -> None:
        from tqdm import tqdm

        from gcs_tau.planning.tuning import Tuning, global_iterations

        self.iterations = iterations or mission.planner.iterations
        self.global_total = global_iterations(Tuning(), self.iterations, len(mission.vehicles))
        self.runs = 0
        self.bar = tqdm(
            total=self.global_total, desc="global", file=sys.stderr, disable=not enabled, leave=False, mininterval=0.2,
            bar_format="{desc} {n_fmt}/{total_fmt} it{postfix} [{elapsed}, ETA <= {remaining}]",
        )  # fmt: skip

    def __call__(self, stage: str, iteration: int, best_cost: float, conflicts: int) -> None:
        if iteration == 0:
            self.runs += 1
            self.bar.reset(total=self.global_total if stage == "global" else self.iterations)
            self.bar.set_description(stage if stage == "global" else f"{stage} (run {self.runs - 1})", refresh=False)
        else:
            self.bar.update(1)
        self.bar.set_postfix_str(f"conflicts left {conflicts}, cost {best_cost:.5g}", refresh=iteration == 0)

    def close(self) -> None:
        self.bar.close()
