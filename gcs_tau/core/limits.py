"""The documented size limits of gcs-tau's input files (``docs/mission-format.md``, ``docs/user-guide.md``).

Every reader checks them before it parses or expands anything, so that a hostile or broken
file costs at most a bounded amount of time and memory and ends in a clear
:class:`~gcs_tau.core.errors.InputError`.
"""

from __future__ import annotations

MIB = 1024 * 1024

MAX_MISSION_BYTES = 2 * MIB
"""Size of a mission YAML file."""
MAX_PLAN_BYTES = 64 * MIB
"""Size of a plan JSON file."""
MAX_FLEET_BYTES = 1 * MIB
"""Size of a fleet YAML file."""
MAX_SUMMARY_BYTES = 64 * MIB
"""Size of a flight log's ``summary.json`` (and of its ``events.jsonl``)."""
MAX_LOG_CSV_BYTES = 512 * MIB
"""Size of a flight log's track or setpoint CSV (hours of a large fleet's flight)."""

MAX_VEHICLES = 1000
"""Vehicles of a mission (and so of a plan and a fleet file)."""
MAX_VIA_POINTS = 100
"""Via points of one vehicle."""

MAX_NESTING = 32
"""Depth of nested lists/mappings in any JSON or YAML input (a plan file needs 6)."""
MAX_YAML_NODES = 1_000_000
"""Values of a YAML document once its aliases are expanded (``*anchor`` copies count again)."""
MAX_INT_DIGITS = 20
"""Digits of an integer literal in JSON or YAML (every integer gcs-tau reads fits 64 bits)."""

MAX_QUOTE_CHARS = 80
"""An error message quotes at most this much of a bad value."""
MAX_LISTED = 20
"""An error message lists at most this many problems (and says how many more)."""
MAX_SEED = 2**63 - 1
"""The largest planner seed (mission ``planner.seed``, ``--seed``, a plan file's ``seed``): numpy's seeds are 64-bit, JSON readers keep 63."""
MAX_MAGNITUDE = 1e9
"""The largest magnitude of a number in a mission or plan (m, s, m/s...): far beyond any flight,
far below where squares and products overflow, and times stay exact as multiples of 2^-20 s
(the plan's joint times) up to 2^32 s."""
