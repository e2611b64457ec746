"""May this plan fly? A plan ready to fly is one that verifies and was not edited.

:func:`prepare_plan` turns what the user named (a mission, planned now; a plan file; a
flight log folder) into the plan, its file text and its verdict, or refuses it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gcs_tau.core.errors import InputError, listed
from gcs_tau.planning import planfile
from gcs_tau.planning.planfile import Plan
from gcs_tau.planning.verify import Verdict, verify_plan

UNSOLVED_REMEDY = "to fly: give the mission more room (a later arrival_time, a smaller safe_distance) and plan it again"
"""What helps a mission the planner could not solve."""
REPLAN_REMEDY = "to fly: plan the mission again (`gcs-tau plan`) and fly the new plan"
"""What helps a plan that was edited or does not verify."""


class FlightRefused(Exception):
    """The plan may not be flown (it does not verify, or it was edited after planning);
    ``mission`` names the mission when the file tells (for the refusal's log folder)."""

    def __init__(self, reason: str, mission: str | None = None) -> None:
        super().__init__(reason)
        self.mission = mission


def prepare_plan(
    path: str | Path, overrides: Mapping[str, Any] | None = None, *, allow_mission: bool = True
) -> tuple[Plan, str, Verdict]:
    """(plan, plan-file text, verdict) ready to fly.

    ``path`` is a mission YAML (planned now, only when ``allow_mission``; ``overrides``
    are keyword arguments of :func:`gcs_tau.planning.planner.plan_mission`), a plan JSON
    file, or a flight log folder (its ``plan.json``).
    Raises ``FlightRefused`` when the plan does not verify, its hashes show it or its
    mission was edited after planning, or its mission leaves no tracking tolerance;
    ``InputError`` for unreadable input.
    """
    p = Path(path)
    if p.is_dir():
        if not (p / "plan.json").exists():
            raise InputError(f"{p}: a folder but not a flight log (no plan.json)")
        p = p / "plan.json"
    if p.suffix.lower() in (".yaml", ".yml"):
        if not allow_mission:
            raise InputError(f"{p}: a mission; replay flies saved plans (PLAN.json or a flight log folder); use gcs-tau fly for missions")
        from gcs_tau.core.missionfile import load_mission
        from gcs_tau.planning.planner import plan_mission

        mission = load_mission(p)
        plan = plan_mission(mission, **dict(overrides or {}))
        if not plan.solved:
            left = plan.metrics.get("conflicts_left")
            figure = f"{left} conflicting pair(s) left after stage {plan.stage}, a flyable plan has 0" if left else f"stage {plan.stage}"
            raise FlightRefused(f"{p}: the planner found no collision-free plan ({figure}); {UNSOLVED_REMEDY}", mission.name)
        # fly exactly what the plan file rebuilds (the text goes into the flight log)
        text = planfile.plan_text(plan)
        plan = planfile.plan_from_dict(json.loads(text), str(p))
    elif p.suffix.lower() == ".json":
        text, data = planfile.read_plan_file(p)  # read once: the text logged is the plan flown
        version = data.get("version")
        if data.get("format") != planfile.FORMAT or type(version) is not int or version not in planfile.VERSIONS:
            planfile.plan_from_dict(data, str(p))  # not a gcs-tau plan file at all: bad input, named (InputError)
        edited = planfile.integrity_problems(data, str(p))
        if edited:  # an edited plan is refused as edited, whatever the edit broke
            named = data.get("mission")
            raise FlightRefused("; ".join(edited) + f"; {REPLAN_REMEDY}", named.get("name") if isinstance(named, dict) and isinstance(named.get("name"), str) else None)
        plan = planfile.plan_from_dict(data, str(p))
    else:
        raise InputError(f"{p}: expected a mission (.yaml) or a plan file (.json)")
    if not plan.solved:
        raise FlightRefused(f"{p}: the plan is marked unsolved (written with --allow-unsolved); it never flies; {UNSOLVED_REMEDY}", plan.mission.name)
    m = plan.mission
    if not m.tracking_tolerance > 0:
        raise FlightRefused(
            f"{p}: tracking_tolerance is 0 m: the PAZ (min(D, L)/2 = {min(m.paz.diameter, m.paz.height) / 2:g} m) leaves nothing beyond "
            f"safe_distance {m.safe_distance:g} m for the vehicles' tracking error; give the mission a tracking_tolerance and a PAZ "
            "holding safe_distance + 2 * tracking_tolerance", m.name)
    verdict = verify_plan(plan)
    if not verdict.ok:
        raise FlightRefused(f"{p}: the plan does not verify: " + listed(verdict.problems, "; ") + f"; {REPLAN_REMEDY}", plan.mission.name)
    return plan, text, verdict
