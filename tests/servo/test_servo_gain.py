"""Adaptive gain (eq. 3.5) against ViSP's vpAdaptiveGain, and the continuity term."""

import math

import numpy as np
import pytest

from servo.config import AdaptiveGainConfig
from servo.gain import AdaptiveGain, continuity_term, visp_adaptive_gain

X = np.array([0.0, 0.01, 0.05, 0.1, 0.3, 1.0, 3.0])


def test_visp_defaults_curve() -> None:
    g = AdaptiveGain(AdaptiveGainConfig.visp_default())
    a, c = 1.666 - 0.1666, 0.1666
    b = 1.666 / a
    expected = a * np.exp(-b * X) + c
    np.testing.assert_allclose([g(x) for x in X], expected, rtol=1e-14)
    np.testing.assert_allclose(g(0.0), 1.666, rtol=1e-14)  # lambda(0)
    assert g(1e6) == pytest.approx(0.1666, rel=1e-12)  # lambda(inf)
    h = 1e-7
    assert (g(h) - g(0.0)) / h == pytest.approx(-1.666, rel=1e-5)  # slope at 0 (ViSP sign)
    np.testing.assert_allclose(
        [g(x) for x in X], visp_adaptive_gain(X, 1.666, 0.1666, 1.666), rtol=1e-15
    )


def test_thesis_fig_7_17_setting_decreasing_gain() -> None:
    """(0.6, 0.1, 3): a > 0, both semantics agree with ViSP."""
    for sem in ("visp", "monotone"):
        g = AdaptiveGain(AdaptiveGainConfig(0.6, 0.1, 3.0, semantics=sem))
        expected = 0.5 * np.exp(-6.0 * X) + 0.1
        np.testing.assert_allclose([g(x) for x in X], expected, rtol=1e-14)
        assert g.is_positive


def test_thesis_final_setting_visp_semantics_turns_negative() -> None:
    """(0.02, 0.07, 3) in ViSP: b = 3 / -0.05 = -60, the gain crosses 0 at ln(1.4)/60."""
    cfg = AdaptiveGainConfig(0.02, 0.07, 3.0, semantics="visp")
    g = AdaptiveGain(cfg)
    assert g.a == pytest.approx(-0.05) and g.b == pytest.approx(-60.0)
    expected = -0.05 * np.exp(60.0 * X[:4]) + 0.07
    np.testing.assert_allclose([g(x) for x in X[:4]], expected, rtol=1e-12)
    np.testing.assert_allclose([g(x) for x in X], visp_adaptive_gain(X, 0.02, 0.07, 3.0))
    x_star = math.log(0.07 / 0.05) / 60.0
    assert g.zero_crossing == pytest.approx(x_star, rel=1e-12)
    assert g(x_star) == pytest.approx(0.0, abs=1e-15)
    assert g(0.1) < -10.0  # a servo would push away from the goal
    assert not g.is_positive


def test_thesis_final_setting_monotone_semantics_rises_to_lambda_inf() -> None:
    g = AdaptiveGain(AdaptiveGainConfig(0.02, 0.07, 3.0))
    assert g.b == pytest.approx(60.0)
    expected = -0.05 * np.exp(-60.0 * X) + 0.07
    vals = np.array([g(x) for x in X])
    np.testing.assert_allclose(vals, expected, rtol=1e-14)
    assert vals[0] == pytest.approx(0.02) and g(1e3) == pytest.approx(0.07)
    assert np.all(np.diff(vals[:5]) > 0) and np.all(np.diff(vals) >= 0)  # monotone
    h = 1e-8
    assert (g(h) - g(0.0)) / h == pytest.approx(3.0, rel=1e-5)  # |slope| = lambda'_0
    assert g.is_positive and math.isinf(g.zero_crossing)


def test_constant_and_vector_argument() -> None:
    g = AdaptiveGain(AdaptiveGainConfig.constant(0.04))  # section 7.1 static gain
    assert g.b == 0.0
    np.testing.assert_allclose([g(x) for x in X], 0.04, rtol=0)
    g = AdaptiveGain(AdaptiveGainConfig(0.6, 0.1, 3.0))
    v = np.array([0.02, -0.3, 0.1])
    assert g(v) == g(0.3)  # infinity norm, as vpAdaptiveGain::operator()(vpColVector)


def test_continuity_term_cancels_initial_command_and_decays_with_mu() -> None:
    e1 = np.array([0.2, -0.1, 0.05])
    lam = 0.5
    np.testing.assert_allclose(-lam * e1 + continuity_term(lam, e1, 0.0, 4.0), 0.0, atol=0)
    np.testing.assert_allclose(
        continuity_term(lam, e1, 0.5, 4.0), lam * e1 * math.exp(-2.0), rtol=1e-14
    )
    np.testing.assert_allclose(continuity_term(lam, e1, -1.0, 4.0), lam * e1)  # clamps t


def test_visp_semantics_overflow_to_minus_infinity_like_visp() -> None:
    """lambda_0 < lambda_inf in ViSP semantics: ``a exp(|b| x)`` overflows at a large error;
    ViSP's double arithmetic gives -inf there, and so does :meth:`AdaptiveGain.value`
    (it raised OverflowError, issue 16)."""
    g = AdaptiveGain(AdaptiveGainConfig(0.02, 0.07, 3.0, semantics="visp"))  # b = -60
    assert g.value(1e3) == -math.inf and g(np.array([0.0, -1e3])) == -math.inf
    with np.errstate(over="ignore"):
        assert visp_adaptive_gain(1e3, 0.02, 0.07, 3.0) == -math.inf
    np.testing.assert_allclose(g.value(0.001), visp_adaptive_gain(0.001, 0.02, 0.07, 3.0), rtol=0)
