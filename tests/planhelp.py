"""A plan for tests that need one quickly (not a test module): the paper's 5-UAV mission flown straight."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from gcs_tau.core.missionfile import load_mission, mission_from_dict, mission_to_dict
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.planning.planfile import Plan

ROOT = Path(__file__).resolve().parents[1]


def straight_plan(origin: bool = True) -> Plan:
    """``missions/paper-5uav.yaml`` with each vehicle on a straight tau-H segment from start to goal.

    Not collision-checked (no planner run); ``origin=False`` drops the mission's geodetic origin.
    """
    mission = load_mission(ROOT / "missions" / "paper-5uav.yaml")
    if not origin:
        mission = dataclasses.replace(mission, origin=None)
    trajs = {v.id: Trajectory((Segment.straight("tau-h", 0.0, mission.arrival_time, v.start, v.goal, 0.4),))
             for v in mission.vehicles}
    return Plan(mission, "tau-h", 1, True, "global", trajs, {})


def parallel_plan(origin: bool = True, ids: tuple[str, ...] = ("uav1", "uav2", "uav3")) -> Plan:
    """A plan that verifies: the paper mission's limits and origin, vehicles 6 m apart flying
    parallel straight lines (no via points), one tau-H segment each over the arrival time."""
    base = load_mission(ROOT / "missions" / "paper-5uav.yaml")
    data = mission_to_dict(base)
    data["vehicles"] = [{"id": vid, "start": [3.0 + 6.0 * i, 4.0, 3.0], "via": [], "goal": [3.0 + 6.0 * i, 24.0, 13.0]}
                        for i, vid in enumerate(ids)]
    if not origin:
        data["origin"] = None
    mission = mission_from_dict(data)
    trajs = {v.id: Trajectory((Segment.straight("tau-h", 0.0, mission.arrival_time, v.start, v.goal, 0.4),))
             for v in mission.vehicles}
    return Plan(mission, "tau-h", 1, True, "global", trajs, {})


def pass_parallel_plan() -> Plan:
    """A ``via_mode: pass`` plan (version 2) that verifies: :func:`parallel_plan`'s three vehicles
    each through a via point 0.5 m off its line, two straight tau-H legs overlapping by 12 s."""
    base = load_mission(ROOT / "missions" / "paper-5uav.yaml")
    data = mission_to_dict(base)
    data["via_mode"] = "pass"
    data["vehicles"] = [{"id": vid, "start": [3.0 + 6.0 * i, 4.0, 3.0], "via": [[3.5 + 6.0 * i, 14.0, 8.0]],
                         "goal": [3.0 + 6.0 * i, 24.0, 13.0]} for i, vid in enumerate(("uav1", "uav2", "uav3"))]
    mission = mission_from_dict(data)
    half = mission.arrival_time / 2.0
    trajs = {v.id: Trajectory((Segment.straight("tau-h", 0.0, half + 6.0, v.start, v.via[0], 0.4),
                               Segment.straight("tau-h", half - 6.0, half + 6.0, v.via[0], v.goal, 0.4)), "pass")
             for v in mission.vehicles}
    return Plan(mission, "tau-h", 1, True, "global", trajs, {})


PLOT_MISSION: dict[str, Any] = {
    "name": "plot-test",
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
    "arrival_time": 10.0,
    "limits": {"vmax": 5.0, "amax": 2.0},
    "paz": {"diameter": 3.0, "height": 3.0},
    "safe_distance": 1.0,
    "planner": {"particles": 10, "iterations": 10, "seed": 3},
    "vehicles": [
        {"id": "a", "start": [0.0, 0.0, 3.0], "via": [[5.0, 3.0, 5.0]], "goal": [10.0, 6.0, 4.0]},
        {"id": "b", "start": [10.0, 0.0, 3.0], "via": [[5.0, 6.5, 5.0]], "goal": [0.0, 6.0, 4.0]},
        {"id": "c", "start": [5.0, -4.0, 3.0], "via": [[8.0, 4.0, 6.0]], "goal": [5.0, 10.0, 3.0]},
    ],
}
"""The 3-vehicle mission of the figure tests (crossing routes, one via point each)."""
