"""The modified PSO (Alg. 1 / Eq. 17) and the normalisation of Eq. 18."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.planning.pso import Evaluation, Normalisation, PSOSettings, minimize


def sphere(centre, feasible_below=None, seen=None, box=None):
    def f(x):
        if seen is not None:
            seen.append(x.copy())
        if box is not None:
            assert np.all(x >= box[0]) and np.all(x <= box[1])
        c = np.sum((x - centre) ** 2, axis=1)
        feas = np.zeros(len(x), bool) if feasible_below is None else c < feasible_below
        return Evaluation(c, feas, np.zeros(len(x), int))

    return f


def test_finds_the_minimum_inside_the_box():
    lo, hi = np.zeros(4), np.ones(4)
    centre = np.array([0.2, 0.7, 0.5, 0.9])
    res = minimize(sphere(centre, box=(lo, hi)), lo, hi, PSOSettings(30, 200), np.random.default_rng(1))
    assert np.allclose(res.x, centre, atol=1e-3)
    assert res.iterations == 200 and len(res.history) == 201  # never feasible: runs to IterMax


def test_history_never_increases_and_matches_the_result():
    res = minimize(sphere(np.full(3, 0.3)), np.zeros(3), np.ones(3), PSOSettings(10, 50), np.random.default_rng(0))
    h = np.array(res.history)
    assert np.all(np.diff(h) <= 0) and h[-1] == res.cost


def test_same_seed_same_result_other_seed_other_path():
    args = (sphere(np.full(5, 0.4)), np.zeros(5), np.ones(5), PSOSettings(12, 30))
    r1 = minimize(*args, np.random.default_rng(7))
    r2 = minimize(*args, np.random.default_rng(7))
    r3 = minimize(*args, np.random.default_rng(8))
    assert np.array_equal(r1.x, r2.x) and r1.history == r2.history
    assert not np.array_equal(r1.x, r3.x)


def test_particles_stay_in_the_box_by_reflection_not_wraparound():
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    seen = []
    # optimum far outside the box: particles hammer the upper wall and must stay inside
    minimize(sphere(np.array([5.0, 5.0]), seen=seen, box=(lo, hi)), lo, hi, PSOSettings(8, 40), np.random.default_rng(2))
    x = np.concatenate(seen)
    assert np.all(x >= lo) and np.all(x <= hi)
    assert np.mean(x[-8:, 0]) > 0.8  # converged near the wall it was pushed to, not wrapped to 0


def test_stops_five_iterations_after_a_feasible_solution_without_improvement():
    calls = []

    def flat(x):
        calls.append(1)
        return Evaluation(np.ones(len(x)), np.ones(len(x), bool), np.zeros(len(x), int))

    res = minimize(flat, np.zeros(2), np.ones(2), PSOSettings(5, 100, patience=5), np.random.default_rng(0))
    assert res.feasible and res.iterations == 5 and len(calls) == 6  # init + 5 iterations


def test_initial_particle_is_used():
    res = minimize(
        sphere(np.array([0.25, 0.75]), feasible_below=1e-30),
        np.zeros(2),
        np.ones(2),
        PSOSettings(4, 1),
        np.random.default_rng(0),
        initial=np.array([[0.25, 0.75]]),
    )
    assert res.cost == 0.0 and res.feasible and np.array_equal(res.x, [0.25, 0.75])


def test_callback_reports_every_iteration():
    seen = []
    minimize(
        sphere(np.zeros(2)), -np.ones(2), np.ones(2), PSOSettings(4, 7), np.random.default_rng(0),
        callback=lambda it, cost, conf: seen.append(it),
    )  # fmt: skip
    assert seen == list(range(8))


def test_normalisation_eq18():
    n = Normalisation.between(np.array([2.0, 10.0, 3.0]), np.array([12.0, 40.0, 3.0]), 0.05, 1.0)
    assert n.forward(np.array([2.0, 10.0, 3.0])) == pytest.approx([0.05, 0.05, 0.05])
    assert n.forward(np.array([12.0, 40.0, 3.0]))[:2] == pytest.approx([1.0, 1.0])
    # b, c of Eq. 18
    assert n.b[0] == pytest.approx((1.0 - 0.05) / (12.0 - 2.0))
    assert n.c[0] == pytest.approx((12.0 * 0.05 - 2.0 * 1.0) / (12.0 - 2.0))
    x = np.array([[5.0, 33.0, 3.0]])
    assert np.allclose(n.inverse(n.forward(x)), x)
    assert n.inverse(np.array([0.7, 0.7, 0.9]))[2] == 3.0  # constant variable


def _never_feasible(conflicts_at, cost_at=lambda call: 1.0):
    """An objective that is never feasible; its conflicts and cost follow ``conflicts_at(call)``
    and ``cost_at(call)`` (one call per iteration), the same for every particle."""
    calls = []

    def f(x):
        calls.append(None)
        n = len(calls) - 1
        return Evaluation(np.full(len(x), cost_at(n)), np.zeros(len(x), bool), np.full(len(x), conflicts_at(n)))

    return f


def test_stagnation_exit_gives_up_a_run_that_cannot_become_feasible():
    lo, hi = np.zeros(3), np.ones(3)
    res = minimize(_never_feasible(lambda call: 4), lo, hi, PSOSettings(8, 200, stall=15), np.random.default_rng(0))
    assert not res.feasible and res.iterations == 15 and len(res.history) == 16


def test_stagnation_exit_waits_while_the_conflicts_still_fall():
    # the cost creeps down (1e-6 relative per iteration: no progress by itself) while one
    # conflict goes every 10 iterations: never 15 iterations without progress
    f = _never_feasible(lambda call: max(1, 30 - call // 10), lambda call: 1e6 - call)
    res = minimize(f, np.zeros(3), np.ones(3), PSOSettings(8, 200, stall=15), np.random.default_rng(0))
    assert res.iterations > 15 * 10
    g = _never_feasible(lambda call: 5, lambda call: 1e6 - call)  # the same creep, conflicts stuck
    assert minimize(g, np.zeros(3), np.ones(3), PSOSettings(8, 200, stall=15), np.random.default_rng(0)).iterations == 15


def test_a_budget_cuts_the_run_but_keeps_its_inertia_schedule():
    args = (sphere(np.full(3, 0.3)), np.zeros(3), np.ones(3), PSOSettings(10, 50))
    full = minimize(*args, np.random.default_rng(4))
    cut = minimize(*args, np.random.default_rng(4), budget=12)
    assert full.iterations == 50 and cut.iterations == 12
    assert cut.history == full.history[:13]  # the same run up to the cut (the schedule spans IterMax)
