"""The fleet kept up to date one vehicle at a time = the fleet judged from scratch."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core.missionfile import mission_from_dict
from gcs_tau.planning import conflict
from gcs_tau.planning.fleet import fleet_for, grid_status, judge_routes
from gcs_tau.planning.layout import layout_for, routes_from
from gcs_tau.planning.problem import problem_for
from gcs_tau.planning.tuning import Tuning


def crowded(n: int, seed: int):
    """``n`` vehicles criss-crossing a 16 m box through one via point each (many conflicts):
    starts, via points and goals on distinct points of a 3.5 m grid."""
    rng = np.random.default_rng(seed)
    axis = 1.5 + 3.5 * np.arange(4)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    pts = grid[rng.choice(len(grid), 3 * n, replace=False)].reshape(n, 3, 3)
    return mission_from_dict(
        {
            "name": "crowded",
            "arrival_time": 30.0,
            "limits": {"vmax": 5.0, "amax": 2.0},
            "paz": {"diameter": 3.0, "height": 2.0},
            "safe_distance": 1.0,
            "planner": {"seed": seed},
            "vehicles": [
                {"id": f"v{i}", "start": p[0].tolist(), "via": [p[1].tolist()], "goal": p[2].tolist()}
                for i, p in enumerate(pts)
            ],
        },
        "<crowded>",
    )


def random_routes(prob, rng, vehicles, *, insert=(-1, 0)):
    """Random routes (delays, durations, k; waypoints with ``insert``) for ``vehicles``."""
    lay = layout_for(prob, vehicles, delay=True, insert=insert)
    z = rng.uniform(prob.k_lo, prob.k_hi, (len(vehicles), lay.size))
    return routes_from(lay, z, prob, "cr-dst")


def same_status(x, y):
    assert np.array_equal(x.C, y.C)
    assert np.array_equal(x.t_conflict, y.t_conflict)
    assert np.array_equal(x.over_limit, y.over_limit)
    np.testing.assert_allclose(x.lengths, y.lengths, rtol=1e-12)  # exact lengths, summed per batch


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_replacing_one_vehicle_gives_the_full_recomputation(seed):
    rng = np.random.default_rng(seed)
    prob = problem_for(crowded(12, seed), "tau-h", Tuning(), None)
    n = len(prob.mission.vehicles)
    routes = random_routes(prob, rng, list(range(n)))
    fleet = fleet_for(prob, routes)
    assert fleet.status().n_conflicts > 0  # the case is worth testing
    for step in range(8):
        i = int(rng.integers(n))
        insert = (int(rng.integers(2)), int(rng.integers(1, 3))) if step % 2 else (-1, 0)
        new = random_routes(prob, rng, [i], insert=insert)[0]
        before = fleet.status()
        fleet.replace(i, new)
        routes[i] = new
        same_status(fleet.status(), fleet_for(prob, routes).status())
        # only vehicle i's pairs may have changed
        keep = np.arange(n) != i
        assert np.array_equal(before.C[np.ix_(keep, keep)], fleet.C[np.ix_(keep, keep)])
    same_status(fleet.status(), grid_status(prob, routes))


def test_a_vehicles_figures_do_not_depend_on_the_others():
    rng = np.random.default_rng(5)
    prob = problem_for(crowded(6, 5), "tau-h", Tuning(), None)
    routes = random_routes(prob, rng, list(range(6)))
    routes[2] = random_routes(prob, rng, [2], insert=(0, 2))[0]  # more segments than the rest
    together = judge_routes(prob, routes)
    for i, r in enumerate(routes):
        alone = judge_routes(prob, [r])
        assert np.array_equal(alone.q[0], together.q[i])
        assert alone.accel[0] == together.accel[i] and alone.over[0] == together.over[i]
        assert alone.lengths[0] == pytest.approx(together.lengths[i], rel=1e-12)


def test_status_is_a_snapshot():
    rng = np.random.default_rng(7)
    prob = problem_for(crowded(5, 7), "tau-h", Tuning(), None)
    fleet = fleet_for(prob, random_routes(prob, rng, list(range(5))))
    snap = fleet.status()
    C = snap.C.copy()
    fleet.replace(0, random_routes(prob, rng, [0])[0])
    assert np.array_equal(snap.C, C)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_union_prefilter_keeps_every_window_within_reach(seed):
    """closest_to_fixed (union of the particles' boxes first) = every particle against every fixed window."""
    rng = np.random.default_rng(seed)
    P, F, S = 6, 25, 97
    qf = np.cumsum(rng.normal(0, 0.3, (F, S, 3)), axis=1) + rng.uniform(0, 12, (F, 1, 3))
    qm = np.cumsum(rng.normal(0, 0.3, (P, S, 3)), axis=1) + rng.uniform(0, 12, (P, 1, 3))
    reach = 1.5
    got = conflict.closest_to_fixed(qm, qf, reach, window=8)
    widx = conflict._window_index(S, 8)
    lo_m, hi_m = conflict.window_boxes(qm, 8)
    lo_f, hi_f = conflict.window_boxes(qf, 8)
    near = np.all((lo_m[:, None] - hi_f[None] < reach) & (lo_f[None] - hi_m[:, None] < reach), axis=-1)  # (P, F, W)
    pi, ki, wi = np.nonzero(near)
    rel = qm[pi[:, None], widx[wi]] - qf[ki[:, None], widx[wi]]
    want = conflict._reduce(P, F, S, 8, pi, ki, wi, rel)
    assert np.array_equal(got.distance, want.distance)
    assert np.array_equal(got.interval, want.interval)


def test_window_boxes_hold_every_sample_of_their_window():
    rng = np.random.default_rng(3)
    for S in (1, 2, 8, 9, 10, 17, 100):
        q = rng.normal(size=(2, 3, S, 3))
        lo, hi = conflict.window_boxes(q, 8)
        idx = conflict._window_index(S, 8)
        assert lo.shape[-2] == idx.shape[0]
        assert np.array_equal(lo, q[..., idx, :].min(axis=-2)) and np.array_equal(hi, q[..., idx, :].max(axis=-2))


def test_sweeping_a_few_particles_at_a_time_changes_nothing(monkeypatch):
    rng = np.random.default_rng(11)
    P, N, S = 7, 30, 65
    q = np.cumsum(rng.normal(0, 0.3, (P, N, S, 3)), axis=2) + rng.uniform(0, 10, (P, N, 1, 3))
    pairs = conflict.all_pairs(N)
    whole = conflict.closest_approach(q, pairs, 1.3)
    monkeypatch.setattr(conflict, "BOX_CHUNK", 2 * N * 8)  # two particles per sweep
    chunked = conflict.closest_approach(q, pairs, 1.3)
    assert np.isfinite(whole.distance).sum() > 10
    assert np.array_equal(whole.distance, chunked.distance) and np.array_equal(whole.interval, chunked.interval)


def test_a_crowded_plan_through_the_cr_stages_is_the_same_bytes_twice_and_verifies():
    from gcs_tau.core.mission import with_planner
    from gcs_tau.planning.planfile import canonical_json, plan_to_dict
    from gcs_tau.planning.planner import plan_mission

    m = with_planner(crowded(10, 4), particles=8, iterations=3)
    first, second = plan_mission(m), plan_mission(m)
    assert set(first.metrics["iterations"]) >= {"global", "cr-dst"}  # the CR stages ran
    assert first.metrics["stage_conflicts"]["global"] > 0
    assert canonical_json(plan_to_dict(first)) == canonical_json(plan_to_dict(second))
    assert first.solved == (first.metrics["conflicts_left"] == 0 and not first.metrics["problems"])
