"""The real fleet's ring plans, made from (case, method, seed) alone: never from where the vehicles stand.

Every ring case (:func:`gcs_tau.study.flycases.ring_case_mission`) is planned from the *nominal* layout
:data:`RING_LAYOUT` (each vehicle on its ring point, :func:`gcs_tau.sitl.ring.ring_point`): the same
mission text, so the same plan file byte for byte (the planner is seeded), on every rerun
(:func:`nominal_plan_text`). A ring flight ends at the antipodes, so the fleet stands on one of two
*sides* before a flight: ``ring`` (the nominal points) or ``turned`` (their antipodes, the whole layout
turned by 180 degrees about the ring's centre). On the turned side the fleet flies the nominal plan
turned by 180 degrees about the centre (:func:`turned_plan_text`: every start, via point, goal and
segment end mapped ``(x, y, z) -> (2 cx - x, 2 cy - y, z)``; the laws act per axis, so the turned
plan is the same trajectories turned, with the same timing, gains and metrics), derived from the
nominal plan, not planned again. Which side the fleet stands on decides only which of the two
fixed plans is flown (:func:`fleet_side`). A vehicle stands a few centimetres to a metre off its
point after a landing; ``gcs-tau fly`` takes it from there to its start (its ``at start`` check
allows ``--start-tolerance``, 2 m by default; the climb flies it to the start). A fleet standing on
neither side within :data:`SIDE_LIMIT` is power-cycled at its home points (the ``ring`` side) first
(:func:`gcs_tau.study.flyrun.fly_real_cases`).

Positions are ENU m at :data:`gcs_tau.sitl.ring.ORIGIN`.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from gcs_tau.sitl.ring import AC_TOLERANCE, CENTRE, ORIGIN, START_ALT, ring_point
from gcs_tau.study.flycases import ring_case, ring_case_mission

RING_LAYOUT: tuple[tuple[str, float], ...] = (("ac1", 0.0), ("ac2", 120.0), ("ac3", 240.0))
"""The real fleet: id and ring angle (deg), the real-stack tests' ``ardupilot_fleet``."""
SIDE_LIMIT = 1.5
"""m: the farthest a vehicle may stand (horizontally) from its point of the side the fleet is on and
still fly that side's plan (``fly``'s default ``--start-tolerance`` is 2 m; a landing ends within ~1 m)."""

Side = Literal["ring", "turned"]
SIDES: tuple[Side, ...] = ("ring", "turned")


def side_grounds(side: Side) -> np.ndarray:
    """(3, 3) the nominal ground points of :data:`RING_LAYOUT`'s vehicles on ``side`` (ENU m)."""
    turn = 180.0 if side == "turned" else 0.0
    return np.array([ring_point(a + turn) for _, a in RING_LAYOUT])


def case_mission_text(case: int, method: str, seed: int) -> str:
    """The mission YAML of ring case ``case`` of campaign ``seed`` flown by ``method``, from the nominal points."""
    ids = [vid for vid, _ in RING_LAYOUT]
    return ring_case_mission(f"flyability-c{case:03d}-{method}", ids, list(side_grounds("ring")), ring_case(case, seed),
                             method, origin=ORIGIN, centre=CENTRE, start_alt=START_ALT, tolerance=AC_TOLERANCE)


def nominal_plan_text(case: int, method: str, seed: int) -> str:
    """The plan file text of :func:`case_mission_text` (the seeded planner), or an ``UNSOLVED: ...`` line."""
    import yaml

    from gcs_tau.core.missionfile import mission_from_dict
    from gcs_tau.planning import planfile
    from gcs_tau.planning.planner import plan_mission

    plan = plan_mission(mission_from_dict(yaml.safe_load(case_mission_text(case, method, seed)), f"ring case {case} {method}"))
    if not plan.solved:
        return f"UNSOLVED: stage {plan.stage}, {plan.metrics.get('conflicts_left')} conflicting pair(s) left"
    return planfile.plan_text(plan)


def text_sha256(text: str) -> str:
    """Hex SHA-256 of a plan file's text (UTF-8): two plan files are the same plan when these agree."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _turn(p: Sequence[float], c: np.ndarray) -> list[float]:
    return [float(2.0 * c[0] - p[0]), float(2.0 * c[1] - p[1]), float(p[2])]


def turned_plan_text(text: str, centre: np.ndarray = CENTRE) -> str:
    """The plan file ``text`` turned by 180 degrees about ``centre`` (2,) (ENU m; see the module docstring),
    its hashes written anew. ValueError when the plan's geofence is not symmetric about ``centre``
    (the turned plan would leave it)."""
    from gcs_tau.planning import planfile

    doc: dict[str, Any] = json.loads(text)
    c = np.asarray(centre, float)[:2]
    fence = doc["mission"].get("geofence")
    if fence is not None and not np.allclose(np.add(fence["min"][:2], fence["max"][:2]), 2.0 * c):
        raise ValueError(f"geofence {fence} is not symmetric about the centre {c.tolist()}: the turned plan would leave it")
    out = copy.deepcopy(doc)
    for v in out["mission"]["vehicles"]:
        v["start"], v["goal"] = _turn(v["start"], c), _turn(v["goal"], c)
        v["via"] = [_turn(p, c) for p in v.get("via", [])]
    for v in out["vehicles"]:
        for s in v["segments"]:
            s["start"], s["goal"] = _turn(s["start"], c), _turn(s["goal"], c)
    out.pop("plan_sha256", None)
    out["mission_sha256"] = planfile.sha256_of(out["mission"])
    out["plan_sha256"] = planfile.sha256_of(out)
    return json.dumps(out, indent=1, allow_nan=False) + "\n"


def fleet_side(grounds: Sequence[np.ndarray]) -> tuple[Side, float]:
    """The side the fleet standing at ``grounds`` ((3,) ENU m each, in :data:`RING_LAYOUT`'s order) is on:
    the side whose points are nearest (the largest horizontal distance of a vehicle from its point
    decides), and that distance (m)."""
    g = np.asarray(grounds, float)[:, :2]
    worst = {s: float(np.max(np.hypot(*(g - side_grounds(s)[:, :2]).T))) for s in SIDES}
    side = min(SIDES, key=lambda s: worst[s])
    return side, worst[side]


def plan_for_side(nominal: str, side: Side) -> str:
    """The plan file text to fly from ``side``: the nominal plan, or it turned."""
    return nominal if side == "ring" else turned_plan_text(nominal)
