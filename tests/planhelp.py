"""A plan for tests that need one quickly (not a test module): the paper's 5-UAV mission flown straight."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gcs_tau.core.missionfile import load_mission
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
