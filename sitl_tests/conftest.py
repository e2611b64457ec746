"""Fleet fixtures for the SITL-style tests: a simulated fleet per test, always torn down.

``sim_fleet(spawns, **options)`` starts a :class:`gcs_tau.sim.SimFleet` (its own
process, free loopback ports) and returns it; every fleet a test started is closed and
its process reaped at teardown, also when the test fails. ``plan_fleet(plan, autopilot=...)``
does the same with one vehicle below each plan start. ``SIM_SPEEDUP`` (environment
``GCS_TAU_SIM_SPEEDUP``, default 4) is the speedup used when a test does not choose one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import pytest

from gcs_tau.sim import SimFleet, VehicleSpawn, default_spawns, spawns_for_plan

SIM_SPEEDUP = float(os.environ.get("GCS_TAU_SIM_SPEEDUP", "4"))


@pytest.fixture
def sim_speedup() -> float:
    """The default sim speedup of the SITL-style tests."""
    return SIM_SPEEDUP


@pytest.fixture
def sim_fleet() -> Iterator[Callable[..., SimFleet]]:
    """Factory: ``sim_fleet(spawns, speedup=..., loss=..., signing_key=..., ...) -> SimFleet`` (started)."""
    fleets: list[SimFleet] = []

    def start(spawns: Sequence[VehicleSpawn], **options: Any) -> SimFleet:
        options.setdefault("speedup", SIM_SPEEDUP)
        fleet = SimFleet(spawns, **options)
        fleets.append(fleet)
        fleet.start()
        return fleet

    yield start
    for fleet in fleets:
        fleet.close()


@pytest.fixture
def plan_fleet(sim_fleet: Callable[..., SimFleet]) -> Callable[..., SimFleet]:
    """Factory: ``plan_fleet(plan, autopilot="ardupilot" | {id: ap}, **options) -> SimFleet``."""

    def start(plan: Any, autopilot: str | Mapping[str, str] = "ardupilot", **options: Any) -> SimFleet:
        return sim_fleet(spawns_for_plan(plan, autopilot), **options)

    return start


@pytest.fixture
def row_fleet(sim_fleet: Callable[..., SimFleet]) -> Callable[..., SimFleet]:
    """Factory: ``row_fleet(n, autopilot="ardupilot", **options)``: n vehicles in a row, 5 m apart."""

    def start(n: int, autopilot: str = "ardupilot", **options: Any) -> SimFleet:
        return sim_fleet(default_spawns(n, autopilot), **options)

    return start
