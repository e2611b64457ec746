"""Child processes running a module of this very ``gcs_tau`` (the simulated fleet, the live view's server).

``python -P -m gcs_tau....`` with the folder holding the running ``gcs_tau`` package first on ``PYTHONPATH``: the
child imports the package its parent runs, never a ``gcs_tau/`` in the current folder (another checkout).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import gcs_tau


def module_command(module: str) -> list[str]:
    """The command line running ``module`` (``gcs_tau.sim.child``) with this process's Python, ``-P``."""
    return [sys.executable, "-P", "-m", module]


def child_environment() -> dict[str, str]:
    """This process's environment with the folder holding the running ``gcs_tau`` package first on ``PYTHONPATH``."""
    home = str(Path(gcs_tau.__file__).resolve().parent.parent)
    rest = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([home, *rest])}
