"""The paper's claims about the tau guidance laws (section 3), over many random cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_tau.core import tau

S_INNER = np.linspace(1e-3, 1.0 - 1e-3, 401)


def k_in(law: str, margin: float = 1e-3):
    rng = tau.K_RANGE[law]
    hi = rng.high if rng.high_closed else rng.high - margin
    return st.floats(min_value=rng.low + 0.02, max_value=hi)


laws = st.sampled_from(tau.LAWS)


@st.composite
def law_and_k(draw):
    law = draw(laws)
    return law, draw(k_in(law))


def test_admissible_ranges_are_the_papers():
    assert str(tau.K_RANGE["tau-g"]) == "(0, 0.5)"
    assert str(tau.K_RANGE["tau-j"]) == "(0, 0.5)"
    assert str(tau.K_RANGE["tau-h"]) == "(0, 1]"


@pytest.mark.parametrize(
    "law,k", [("tau-g", 0.5), ("tau-g", 0.0), ("tau-j", 0.6), ("tau-h", 1.01), ("tau-h", -0.2), ("tau-h", 0.0)]
)
def test_k_outside_range_is_a_value_error_naming_law_k_and_range(law, k):
    with pytest.raises(ValueError) as err:
        tau.gap(law, [0.0, 1.0], 5.0, 10.0, k)
    msg = str(err.value)
    assert law in msg and f"{k:g}" in msg and str(tau.K_RANGE[law]) in msg


def test_k_range_edges():
    tau.check_k("tau-h", 1.0)  # closed at 1
    tau.check_k("tau-g", 0.4999)
    with pytest.raises(ValueError):
        tau.check_k("tau-g", 0.5)


def test_unknown_law_is_rejected():
    with pytest.raises(ValueError, match="unknown tau law"):
        tau.coupled_gap("tau-x", 0.5, 0.3)


@settings(max_examples=200, deadline=None)
@given(law_and_k())
def test_start_state_zero_velocity_and_acceleration_as_claimed(lk):
    law, k = lk
    g, dg, ddg = tau.coupled_gap(law, 0.0, k)
    assert g == 1.0
    assert dg == 0.0
    if law == "tau-g":
        # tau-G starts with a non-zero acceleration (its drawback, section 3.2): -2/k
        assert ddg == pytest.approx(-2.0 / k, rel=1e-12)
    else:
        assert ddg == 0.0


@settings(max_examples=200, deadline=None)
@given(law_and_k(), st.floats(min_value=-50, max_value=50), st.floats(min_value=0.5, max_value=60))
def test_exactly_at_rest_at_T_and_finite_everywhere(lk, x0, T):
    law, k = lk
    t = np.concatenate([np.linspace(0.0, T, 1001), T - np.logspace(-15, -1, 50) * T, [T]])
    x, xd, xdd = tau.gap(law, t, T, x0, k)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(xd)) and np.all(np.isfinite(xdd))
    assert x[-1] == 0.0 and xd[-1] == 0.0 and xdd[-1] == 0.0


@settings(max_examples=100, deadline=None)
@given(law_and_k())
def test_gap_rate_and_acceleration_tend_to_zero_at_T(lk):
    law, k = lk
    e = np.logspace(-3, -9, 13)  # distance to the end, in units of T
    g, dg, ddg = tau.coupled_gap(law, 1.0 - e, k)
    # each decays like a positive power of e over the last decades of the approach
    for arr in (np.abs(g), np.abs(dg), np.abs(ddg)):
        live = arr > 1e-290  # not yet underflowed
        a = arr[live]
        assert np.all(a[1:] < a[:-1])
        if a.size >= 2:
            slope = np.polyfit(np.log(e[live]), np.log(a), 1)[0]
            assert slope > 0.0


@settings(max_examples=50, deadline=None)
@given(st.floats(min_value=0.51, max_value=0.95))
def test_tau_g_acceleration_does_not_vanish_for_k_above_half(k):
    e = np.logspace(-2, -8, 10)
    _, _, ddg = tau.coupled_gap("tau-g", 1.0 - e, k, check=False)
    assert np.all(np.abs(ddg[1:]) >= np.abs(ddg[:-1]) * 0.999)  # grows towards the end
    assert abs(ddg[-1]) > 1.0


@settings(max_examples=200, deadline=None)
@given(law_and_k(), st.floats(min_value=0.5, max_value=60))
def test_the_coupling_holds_along_the_whole_trajectory(lk, T):
    law, k = lk
    t = S_INNER * T
    x, xd, _ = tau.gap(law, t, T, 10.0, k)
    ok = np.abs(xd) > 1e-9  # where the rate has not underflowed
    tau_x = x[ok] / xd[ok]
    tau_i = tau.intrinsic_tau(law, t, T)[ok]
    np.testing.assert_allclose(tau_x / tau_i, k, rtol=1e-7)


@settings(max_examples=100, deadline=None)
@given(law_and_k(), st.floats(min_value=1.0, max_value=30))
def test_closed_form_derivatives_agree_with_finite_differences(lk, T):
    law, k = lk
    t = np.linspace(0.02, 0.98, 49) * T
    h = 1e-5 * T
    _, xd, xdd = tau.gap(law, t, T, 7.0, k)
    xp, xdp, _ = tau.gap(law, t + h, T, 7.0, k)
    xm, xdm, _ = tau.gap(law, t - h, T, 7.0, k)
    scale_v = np.max(np.abs(xd)) + 1e-12
    scale_a = np.max(np.abs(xdd)) + 1e-12
    np.testing.assert_allclose((xp - xm) / (2 * h), xd, atol=1e-5 * scale_v)
    np.testing.assert_allclose((xdp - xdm) / (2 * h), xdd, atol=1e-4 * scale_a)


def test_intrinsic_gaps_match_the_paper_formulas():
    T = 5.0
    t = np.linspace(0.1, 4.9, 25)
    s = t / T
    g, _, _ = tau.intrinsic("tau-g", s)
    np.testing.assert_allclose(g, (T**2 - t**2) / T**2)  # G/G0 of Eq. 2
    j, _, _ = tau.intrinsic("tau-j", s)
    np.testing.assert_allclose(j, (T**3 - t**3) / T**3)  # J/J0 of Eq. 5
    h, dh, ddh = tau.intrinsic("tau-h", s)
    np.testing.assert_allclose(h, np.sin(2 * np.pi * t / T) / (2 * np.pi) - t / T + 1, atol=1e-15)  # Eq. 6
    np.testing.assert_allclose(dh / T, (np.cos(2 * np.pi * t / T) - 1) / T, atol=1e-15)
    np.testing.assert_allclose(ddh / T**2, -2 * np.pi / T**2 * np.sin(2 * np.pi * t / T), atol=1e-14)
    np.testing.assert_allclose(tau.intrinsic_tau("tau-g", t, T), 0.5 * (t - T**2 / t))  # Eq. 2


def test_tau_g_closed_form_is_eq_4_and_tau_j_acceleration_is_eq_5():
    T, x0, k = 5.0, 10.0, 0.3
    t = np.linspace(0.0, 4.99, 60)
    x, xd, _ = tau.gap("tau-g", t, T, x0, k)
    np.testing.assert_allclose(x, x0 / T ** (2 / k) * (T**2 - t**2) ** (1 / k))
    # Eq. 4's velocity with the dimensionally consistent T^(2/k) (the printed T^(3/k) is a typo)
    np.testing.assert_allclose(xd, -2 * x0 * t / (k * T ** (2 / k)) * (T**2 - t**2) ** ((1 - k) / k), atol=1e-12)
    _, _, xdd_j = tau.gap("tau-j", t, T, x0, k)
    expected = 3 * x0 * t / (k * T ** (3 / k)) * ((3 - k) / k * t**3 - 2 * T**3) * (T**3 - t**3) ** ((1 - 2 * k) / k)
    np.testing.assert_allclose(xdd_j, expected, rtol=1e-9, atol=1e-12)


def test_tau_h_closed_form_is_eq_7():
    T, x0, k = 5.0, 10.0, 0.8
    t = np.linspace(0.0, 4.9, 50)
    H = np.sin(2 * np.pi * t / T) / (2 * np.pi) - t / T + 1
    Hd = (np.cos(2 * np.pi * t / T) - 1) / T
    Hdd = -2 * np.pi / T**2 * np.sin(2 * np.pi * t / T)
    x, xd, xdd = tau.gap("tau-h", t, T, x0, k)
    np.testing.assert_allclose(x, x0 * H ** (1 / k), rtol=1e-12)
    np.testing.assert_allclose(xd, x0 / k * Hd * H ** ((1 - k) / k), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(xdd, x0 / k * H ** ((1 - 2 * k) / k) * ((1 - k) / k * Hd**2 + H * Hdd), rtol=1e-9, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(law_and_k())
def test_zero_gap_stays_zero(lk):
    law, k = lk
    x, xd, xdd = tau.gap(law, np.linspace(0, 3, 31), 3.0, 0.0, k)
    assert not x.any() and not xd.any() and not xdd.any()


def test_vectorised_over_time_and_coefficients():
    s = np.linspace(0, 1, 7)[:, None]
    k = np.array([0.2, 0.5, 1.0])[None, :]
    g, dg, ddg = tau.coupled_gap("tau-h", s, k)
    assert g.shape == dg.shape == ddg.shape == (7, 3)
    for j in range(3):
        np.testing.assert_array_equal(g[:, j], tau.coupled_gap("tau-h", s[:, 0], k[0, j])[0])


@settings(max_examples=30, deadline=None)
@given(law_and_k())
def test_peak_factors_are_the_true_maxima(lk):
    law, k = lk
    pv, pa = tau.peak_factors(law, k)
    s = np.linspace(0.0, 1.0, 200001)
    _, dg, ddg = tau.coupled_gap(law, s, k)
    dense_v, dense_a = np.max(np.abs(dg)), np.max(np.abs(ddg))
    # never below a very dense sample, and not above it by more than the sampling error
    assert dense_v <= pv * (1 + 1e-12) and pv <= dense_v * (1 + 1e-6)
    assert dense_a <= pa * (1 + 1e-12) and pa <= dense_a * (1 + 1e-6)
    sv, sa = tau.peak_factors_sampled(law, np.array([k]))
    assert pv * (1 - 5e-4) <= sv[0] <= pv * (1 + 1e-12)
    assert pa * (1 - 5e-4) <= sa[0] <= pa * (1 + 1e-12)


@pytest.mark.parametrize("law", tau.LAWS)
def test_gap_only_evaluation_is_the_intrinsic_gap_bit_for_bit(law):
    s = np.concatenate([np.linspace(0, 1, 2000), 1 - np.logspace(-1, -15, 60), np.logspace(-15, -1, 60)])
    assert np.array_equal(tau.intrinsic_gap(law, s), tau.intrinsic(law, s)[0])
    assert np.array_equal(tau.intrinsic_gap(law, s.reshape(-1, 4)), tau.intrinsic(law, s)[0].reshape(-1, 4))
    # a non-contiguous s (a transposed view) gets the same values, the end series included
    assert np.array_equal(tau.intrinsic_gap(law, s.reshape(4, -1).T), tau.intrinsic(law, s)[0].reshape(4, -1).T)


@pytest.mark.parametrize("law", tau.LAWS)
def test_a_k_below_the_floor_is_refused_with_its_value(law):
    with pytest.raises(ValueError, match=r"k=1e-300 is below 0.001"):
        tau.check_k(law, [0.5 * tau.K_RANGE[law].high, 1e-300])
    tau.check_k(law, [tau.K_FLOOR])
