"""A plan for tests that need one quickly (not a test module): the paper's 5-UAV mission flown straight."""

from __future__ import annotations

import dataclasses
from pathlib import Path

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
