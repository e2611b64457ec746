"""The paper's section-5 scenario: the case generator and the study's statistics."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core.mission import paz_metric
from gcs_tau.planning.timing import precheck_timing
from gcs_tau.study import scenario

# --------------------------------------------------------------------------- cases


@pytest.mark.parametrize("n", [2, 6, 10])
def test_case_is_feasible_by_construction(n: int) -> None:
    sc = scenario.SCENARIO
    for index in range(3):
        case = scenario.make_case(n, index, seed=3)
        m = case.mission
        assert len(m.vehicles) == n
        starts = np.array([v.start for v in m.vehicles])
        goals = np.array([v.goal for v in m.vehicles])
        slots = np.array([v.via[0] for v in m.vehicles])
        pts = np.concatenate([starts, goals, slots])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(3 * n, 1)]
        assert d.min() >= sc.spacing - 1e-5  # every start, goal and slot apart by more than the PAZ
        assert np.all(paz_metric(pts[:, None] - pts[None], m.paz)[np.triu_indices(3 * n, 1)] > 1.0)
        assert pts.min() >= sc.paz_radius - 1e-9 and pts.max() <= sc.cube - sc.paz_radius + 1e-9
        # slots surround M: no slot farther from M than the sphere that spaces them
        r = np.linalg.norm(slots - np.array(case.middle), axis=1)
        assert np.allclose(r, r[0], atol=1e-4)
        assert (m.limits.vmax, m.limits.amax, m.paz.diameter, m.safe_distance) == (5.0, 2.0, 3.0, 1.0)
        for strategy in ("tau-h", "tau-g", "tau-j", "oaat"):
            precheck_timing(m, strategy)  # the arrival time is long enough for every law


def test_cases_are_deterministic_and_distinct() -> None:
    a, b = scenario.make_case(5, 4, seed=11), scenario.make_case(5, 4, seed=11)
    assert a == b
    assert scenario.make_case(5, 5, seed=11).mission.vehicles != a.mission.vehicles
    assert scenario.make_case(5, 4, seed=12).mission.vehicles != a.mission.vehicles
    assert scenario.planner_seed(11, 5, 4) == a.mission.planner.seed < 2**63


def test_arrival_time_is_slack_times_the_fastest_straight_flight() -> None:
    case = scenario.make_case(4, 0, seed=1)
    routes = np.stack([v.route for v in case.mission.vehicles])
    fastest = scenario.fastest_leg_time(np.diff(routes, axis=1), 5.0, 2.0).sum(axis=1).max()
    T = case.mission.arrival_time
    assert float(np.ceil(1.5 * fastest)) == T
    slower = scenario.make_case(4, 0, seed=1, sc=scenario.PaperScenario(time_slack=2.0))
    assert slower.mission.arrival_time > T


# --------------------------------------------------------------------------- statistics


def test_normalised_costs_pad_and_scale() -> None:
    curves = scenario.normalised_costs([[10.0, 5.0, 1.0], [4.0, 4.0, 4.0, 4.0], [8.0, 2.0, 0.0, 0.0]], 4)
    assert np.allclose(curves[0], [1.0, 4.0 / 9.0, 0.0, 0.0])  # stopped early: padded with its best
    assert np.allclose(curves[1], 0.0)  # started converged
    assert np.allclose(curves[2], [1.0, 0.25, 0.0, 0.0])
    mean = curves.mean(axis=0)
    assert scenario.iterations_to_drop(mean) == 2
    assert scenario.iterations_to_drop(np.array([1.0, 0.5, 0.2])) is None
    shares = scenario.stage_shares(["global", "global", "cr-dst", "unsolved"])
    assert shares == {"global": 50.0, "cr-dst": 25.0, "cr-iiw": 0.0, "unsolved": 25.0}
