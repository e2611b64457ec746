"""The real-stack tests' fleets (not a test module): the stacks' folder, why they cannot be used,
and what a nominal crossing keeps. The fleets themselves are the product's
(:mod:`gcs_tau.sitl.fleet`, the ring layout :mod:`gcs_tau.sitl.ring`)."""

from __future__ import annotations

from pathlib import Path

from gcs_tau.sitl.stacks import missing_reason, sitl_dir

STACKS_DIR = sitl_dir(Path(__file__).resolve().parent.parent)
STACKS_MISSING = missing_reason(STACKS_DIR)
"""Why the real stacks cannot be used (None when they can): every real-stack test skips with it."""
PX4_RMS = 0.8
"""m: what a nominal crossing of PX4 SIH with its defaults keeps (0.33-0.72 m per vehicle measured in four suite runs,
when the same vehicles held still at 0.08-0.65 m RMS; 0.52-0.74 m before the drag feed-forward)."""
PX4_SPREAD = 1.0
"""s: the arrival spread a nominal crossing of PX4 SIH with its defaults keeps. Each vehicle's time lag is read
from its own position estimate over the whole flight, and SIH's default EKF2 lets that estimate run up to
~1 m ahead of or behind the plan mid-flight (its velocity estimate disagreeing with it), which reads as a
lag of up to ~0.5 s each way: 0.04-0.48 s in ~45 crossings, 0.63 s once, 0.78 s once (two vehicles 1.1 m ahead
and 0.9 m behind at the crossing, both within 0.25 m of their goals at the arrival time). ArduCopter SITL
and PX4 SIH after ``gcs-tau tune --profile px4-sih`` keep issue 10's 0.5 s (0.01-0.08 s measured)."""
AC_RMS = 0.2
"""m: what a nominal ArduCopter SITL crossing keeps (0.05-0.10 m for vehicles planned below 2 m/s,
0.14-0.15 m for one the planner sends at 3.8 m/s peak)."""
