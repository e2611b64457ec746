"""The early call of a hold that cannot pass (gcs_tau.flight.holdwatch), on synthetic hold-error series."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.flight.holdwatch import (
    CONVERGE_GRACE,
    HOLD_WINDOW,
    HoldWatch,
    cannot_hold_reason,
    limit_origin,
    longest_within,
    timeout_reason,
    will_not_pass,
)

LIMIT = 0.125
"""m: paper-5uav's hold limit (half its tracking_tolerance 0.25 m)."""
DT = 0.1
"""Vehicle s between two hold-error samples."""


def wander(rng, sigma, tau, n):
    """A position estimate's Gauss-Markov wander (n, 3) m: sigma (north, east, down) m, correlation time tau s."""
    phi = np.exp(-DT / tau)
    x = rng.normal(0.0, 1.0, 3)
    out = np.empty((n, 3))
    for k in range(n):
        x = x * phi + np.sqrt(1.0 - phi * phi) * rng.standard_normal(3)
        out[k] = x
    return out * np.asarray(sigma)


def hold(errors, limit=LIMIT, settle=1.0):
    """Fly the hold of vehicles with these error series (each (n,), one per DT): ("passed" | "called" | "timeout",
    vehicle s), as the climb does: passed once every vehicle was within the limit for ``settle`` s together."""
    w = HoldWatch(limit, settle)
    since = None
    for k in range(len(errors[0])):
        t = k * DT
        for i, e in enumerate(errors):
            w.add(f"v{i}", t, e[k])
        if w.failing(t):
            return "called", t
        if all(e[k] <= limit for e in errors):
            since = t if since is None else since
            if t - since >= settle:
                return "passed", t
        else:
            since = None
    return "timeout", None


PX4_DEFAULT = ((0.19, 0.29, 0.10), 5.0)
"""PX4 1.15 SIH's estimate wander with PX4's defaults (the calibrated simulator's, docs/simulator.md): ~0.4 m RMS."""
PX4_TUNED = ((0.05, 0.05, 0.02), 3.0)
"""After ``gcs-tau tune --profile px4-sih``: ~0.08 m RMS."""


def test_px4_sih_with_its_defaults_is_called_within_14_s_of_following_every_time():
    outcomes = [hold([np.linalg.norm(wander(np.random.default_rng(seed * 3 + i), *PX4_DEFAULT, 900), axis=1) for i in range(3)])
                for seed in range(20)]
    assert all(what == "called" for what, _ in outcomes), outcomes
    assert all(CONVERGE_GRACE + HOLD_WINDOW <= t <= 14.0 for _, t in outcomes), outcomes


def test_px4_sih_tuned_is_never_called_and_passes():
    for seed in range(20):
        errors = [np.linalg.norm(wander(np.random.default_rng(1000 + seed * 3 + i), *PX4_TUNED, 900), axis=1) for i in range(3)]
        assert np.sqrt(np.mean(np.concatenate(errors) ** 2)) < 0.1
        assert hold(errors)[0] == "passed", seed


def test_a_vehicle_still_converging_after_its_climb_is_left_to_converge():
    t = np.arange(0.0, 60.0, DT)
    fast = 1.0 * np.exp(-t / 1.5) + 0.02  # ArduCopter-like: within in seconds
    slow = 0.6 * np.exp(-t / 6.0) + 0.03  # still 0.14 m after 10 s, but on its way down
    assert hold([fast])[0] == "passed"
    assert not any(will_not_pass(t[: k + 1], slow[: k + 1], t[k], LIMIT, 1.0) for k in range(len(t)) if slow[k] > LIMIT)
    assert hold([slow])[0] == "passed"


def test_a_vehicle_held_off_its_start_is_called_as_soon_as_its_window_is_full():
    rng = np.random.default_rng(7)
    stuck = 0.30 + rng.normal(0.0, 0.01, 400)  # a constant deviation (a setpoint it does not reach)
    what, t = hold([np.full(400, 0.02), stuck])
    assert what == "called" and t == pytest.approx(CONVERGE_GRACE + HOLD_WINDOW, abs=1.5 * DT)


def test_a_vehicle_that_held_within_the_limit_for_the_settle_time_in_its_window_is_not_called():
    t = np.arange(0.0, 20.0, DT)
    e = np.full(len(t), 0.3)
    e[(t >= 15.0) & (t < 16.2)] = 0.1  # once within for 1.2 s, in the window
    assert longest_within(t, e, LIMIT) == pytest.approx(1.1)
    assert not will_not_pass(t, e, 19.9, LIMIT, 1.0)
    assert will_not_pass(t, e, 19.9, LIMIT, 1.5)


def test_the_reason_names_each_vehicle_its_error_the_limit_its_origin_and_both_remedies():
    w = HoldWatch(LIMIT, 1.0)
    for k in range(130):
        w.add("fp1", k * DT, 0.31 + 0.02 * np.sin(k / 5))
        w.add("fp2", k * DT, 0.05)
        w.add("fa1", k * DT, 0.45)
    now = 129 * DT
    failing = w.failing(now)
    assert [f.vehicle for f in failing] == ["fp1", "fa1"]
    origin = limit_origin(max_tracking_error=None, tracking_tolerance=0.25)
    text = cannot_hold_reason(failing, LIMIT, 1.0, origin, {"px4-sih": ["fp1"]})
    assert text.startswith("fp1, fa1 cannot hold still at their starts: distance from the start over the last 8 s: "
                           "fp1 0.31 m (median; at best 0.29 m, never within the limit), fa1 0.45 m (median; at best 0.45 m")
    assert "the hold limit is 0.125 m (half the mission's tracking_tolerance 0.25 m)" in text
    assert "`gcs-tau tune --profile px4-sih` on the PX4 SIH vehicles (fp1)" in text
    assert "a larger tracking_tolerance" in text and "PAZ large enough" in text
    assert "fp2" not in text
    # a vehicle outside the limit now but not called yet is named too, after them
    w.add("fp3", 12.8, 0.2)
    for k in range(129):
        w.add("fp4", k * DT, 0.05)
    w.add("fp4", 12.9, 0.2)  # outside now, but within most of the window
    others = w.outside(now, but=["fp1", "fa1"], mostly=True)
    assert [f.vehicle for f in others] == ["fp3"] and [f.vehicle for f in w.outside(now, but=["fp1", "fa1"])] == ["fp3", "fp4"]
    text = cannot_hold_reason(failing, LIMIT, 1.0, origin, {"px4-sih": ["fp1", "fp3"]}, others)
    assert "; mostly outside the limit too: fp3 0.20 m (median" in text and "PX4 SIH vehicles (fp1, fp3)" in text
    # the limit from --max-tracking-error: that is what to raise
    origin = limit_origin(max_tracking_error=0.5, tracking_tolerance=0.25)
    assert origin == "half --max-tracking-error 0.5 m"
    assert "a larger --max-tracking-error" in cannot_hold_reason(failing, 0.25, 1.0, origin, {})
    assert "tune" not in cannot_hold_reason(failing, 0.25, 1.0, origin, {})


def test_the_timeout_reason_keeps_its_words_and_says_who_was_where():
    w = HoldWatch(LIMIT, 1.0)
    for k in range(50):
        w.add("uav1", k * DT, 0.02)
        w.add("uav2", k * DT, 0.2)
    origin = limit_origin(max_tracking_error=None, tracking_tolerance=0.25)
    text = timeout_reason(90.0, w, 4.9, {"uav3": "did not reach its start altitude (at -1.4 m from it)"}, origin, {"px4-sih": ["uav2"]})
    assert text.startswith("timeout: climb to the start points and hold there not done within 90 s: uav3 did not reach")
    assert "; outside the hold limit at the end, distance from the start over the last 5 s: uav2 0.20 m (median" in text
    assert "uav1" not in text and "the hold limit is 0.125 m" in text and "tune" in text
