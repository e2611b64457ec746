"""The planner's command-line options, shared by ``gcs-tau plan`` and ``gcs-tau fly``.

Kept apart from :mod:`gcs_tau.planning.planner` so that building the ``gcs-tau`` argument
parser does not import the numerical core (only :mod:`gcs_tau.core.mission`, for the strategy names).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from gcs_tau.core.mission import STRATEGIES


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--strategy --seed --particles --iterations`` (defaults: the mission's)."""
    g = parser.add_argument_group("planner (override the mission's planner settings)")
    g.add_argument("--strategy", choices=STRATEGIES, default=None, help="tau-h (default), tau-g, tau-j or oaat")
    g.add_argument("--seed", type=_nonneg_int, default=None, metavar="N", help="random seed (same seed = same plan)")
    g.add_argument("--particles", type=_int_at_least(2), default=None, metavar="P", help="PSO swarm size")
    g.add_argument("--iterations", type=_int_at_least(1), default=None, metavar="I", help="PSO IterMax per stage")


def planner_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`plan_mission` given on the command line."""
    return {k: getattr(args, k, None) for k in ("strategy", "seed", "particles", "iterations")}


def _nonneg_int(text: str) -> int:
    return _int_at_least(0)(text)


def _int_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value

    parse.__name__ = f"integer>={low}"
    return parse
