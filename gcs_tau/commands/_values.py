"""Command-line values checked as argparse reads them: finite numbers in range, bounded integers.

A bad value is an ``argparse`` error (usage line, the option and what was expected, exit 2),
before any work starts. ``nan`` and ``inf`` are never a number here.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from gcs_tau.core.limits import MAX_SEED


def real(low: float | None = None, high: float | None = None, *, above: float | None = None,
         below: float | None = None) -> Callable[[str], float]:
    """argparse type: a finite number with ``low <= x <= high``, ``x > above``, ``x < below`` (bounds optional)."""
    bounds = [f">= {low:g}" if low is not None else "", f"> {above:g}" if above is not None else "",
              f"<= {high:g}" if high is not None else "", f"< {below:g}" if below is not None else ""]
    want = "a finite number" + (" " + " and ".join(b for b in bounds if b) if any(bounds) else "")

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        ok = math.isfinite(x) and (low is None or x >= low) and (high is None or x <= high) and (
            above is None or x > above) and (below is None or x < below)
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return x

    parse.__name__ = "number"
    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer with ``low <= n <= high`` (bounds optional)."""
    want = "an integer" + (f" >= {low}" if low is not None else "") + (f" <= {high}" if high is not None else "")

    def parse(text: str) -> int:
        try:
            n = int(text) if len(text) <= 30 else None
        except ValueError:
            n = None
        if n is None or (low is not None and n < low) or (high is not None and n > high):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text[:40]!r}")
        return n

    parse.__name__ = "integer"
    return parse


SEED = integer(0, MAX_SEED)
"""A random seed."""
PORT = integer(1, 65535)
"""A UDP/TCP port."""
