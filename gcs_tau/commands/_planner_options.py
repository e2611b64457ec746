"""The planner's command-line options, shared by ``gcs-tau plan`` and ``gcs-tau fly``.

Kept apart from :mod:`gcs_tau.planning.planner` so that building the ``gcs-tau`` argument
parser does not import the numerical core (only :mod:`gcs_tau.core.mission`, for the strategy names).
"""

from __future__ import annotations

import argparse
from typing import Any

from gcs_tau.commands._values import SEED, integer
from gcs_tau.core.mission import STRATEGIES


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
