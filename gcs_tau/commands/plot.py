"""``gcs-tau plot PLAN.json | LOGDIR [-o FILE.png|.svg|.html]``: figures of a plan or a flight."""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs_tau.core.errors import InputError

NAME = "plot"
HELP = "draw a plan (3D paths, separations, velocity/acceleration vs limits) or a flight log (planned vs flown)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, metavar="PLAN.json|LOGDIR",
                        help="a plan file (gcs-tau plan) or a flight log folder (gcs-tau fly --log)")
    parser.add_argument("-o", "--output", type=Path, default=None, metavar="FILE",
                        help="output .png, .svg or .html (an interactive page in one self-contained file: 3D at "
                             "true scale, a time slider moving every vehicle with its PAZ; opens without network); "
                             "default PLAN.png next to the plan, or LOGDIR/flight.png")


def default_output(source: Path) -> Path:
    """``PLAN.png`` beside a plan file, ``LOGDIR/flight.png`` for a flight log folder."""
    return source / "flight.png" if source.is_dir() else source.with_suffix(".png")


def run(args: argparse.Namespace) -> int:
    from gcs_tau.core.fileio import check_output_file
    from gcs_tau.plot.flight import plot_flight
    from gcs_tau.plot.plan import plot_plan
    from gcs_tau.plot.render import output_format

    source: Path = args.source
    if not source.exists():
        raise InputError(f"{source}: no such plan file or flight log folder")
    out = args.output or default_output(source)
    output_format(out)
    check_output_file(out, "-o")
    if source.is_dir():
        path = plot_flight(source, out)
    else:
        from gcs_tau.planning.planfile import load_plan

        path = plot_plan(load_plan(source), out)
    print(f"wrote {path}")
    return 0
