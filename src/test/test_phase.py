"""The phase law (eq. 4): continuity through reversals and minor loops, bounds, monotonicity."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.phase import PhaseTracker, cooling_curve, heating_curve, martensite_fraction, sigmoid

PAPER = dict(A_s=62.23, A_f=143.0, M_s=107.49, M_f=29.86)
FLEXINOL = dict(A_s=68.0, A_f=78.0, M_s=52.0, M_f=42.0)
# Largest |dxi/dT| of either branch: 6.2 / (4 * narrowest band), 1/degC.
def max_slope(p):
    return 6.2 / (4 * min(p["A_f"] - p["A_s"], p["M_s"] - p["M_f"]))


def test_sigmoid_values():
    assert sigmoid(0.0) == 0.5
    assert sigmoid(800.0) == 0.0
    assert math.isclose(sigmoid(-3.1), 1 / (1 + math.exp(-3.1)))


def test_major_curves_at_band_edges():
    # 6.2/(A_f - A_s) (T - mid) = -3.1 at T = A_s: 95.7 % martensite; 4.3 % at A_f.
    assert math.isclose(heating_curve(62.23, 62.23, 143.0), 1 / (1 + math.exp(-3.1)))
    assert math.isclose(heating_curve(143.0, 62.23, 143.0), 1 / (1 + math.exp(3.1)))
    assert math.isclose(cooling_curve(29.86, 107.49, 29.86), 1 / (1 + math.exp(-3.1)))


def test_major_loop_hand_values():
    # Heat from cold to 150 degC then cool to 20 degC: the major loop.
    T = np.concatenate([np.linspace(20, 150, 1301), np.linspace(150, 20, 1301)[1:]])
    xi = martensite_fraction(T, **PAPER)
    k_a = 6.2 / (143.0 - 62.23)
    assert math.isclose(xi[650], 1 / (1 + math.exp(k_a * (85.0 - (62.23 + 143.0) / 2))), rel_tol=1e-12)
    # On the way down the cooling branch starts at (150, xi(150)) with xi_A set for continuity.
    s_m = cooling_curve(150.0, 107.49, 29.86)
    xi_A = (xi[1300] - s_m) / (1 - s_m)
    expected = (1 - xi_A) * cooling_curve(60.0, 107.49, 29.86) + xi_A
    assert math.isclose(xi[1300 + 900], expected, rel_tol=1e-12)


def _jumps(T, xi, p):
    """Largest step of xi beyond what the branch slopes allow for the temperature step."""
    dT = np.abs(np.diff(T))
    dxi = np.abs(np.diff(xi))
    return float(np.max(dxi - max_slope(p) * dT))


@pytest.mark.parametrize("params", [PAPER, FLEXINOL])
def test_continuous_through_reversals_and_minor_loops(params):
    # Decaying oscillation around the middle of the band: many reversals, nested minor loops.
    t = np.linspace(0, 60, 30001)
    mid = (params["A_s"] + params["M_f"] + params["A_f"] + params["M_s"]) / 4
    T = mid + 45 * np.exp(-t / 25) * np.sin(2 * np.pi * 0.4 * t) + 3 * np.sin(2 * np.pi * 2.3 * t)
    xi = martensite_fraction(T, **params)
    reversals = np.count_nonzero(np.diff(np.sign(np.diff(T))) != 0)
    assert reversals > 50
    assert _jumps(T, xi, params) <= 1e-12
    assert np.all((xi >= 0) & (xi <= 1))


temperature_walks = st.lists(st.floats(-6.0, 6.0, allow_nan=False), min_size=2, max_size=300)


@settings(max_examples=200, deadline=None)
@given(steps=temperature_walks, start=st.floats(10.0, 160.0))
def test_property_continuous_bounded_monotone(steps, start):
    T = np.clip(start + np.cumsum(steps), -20.0, 200.0)
    for params in (PAPER, FLEXINOL):
        xi = martensite_fraction(T, **params)
        assert np.all((xi >= 0.0) & (xi <= 1.0))
        assert _jumps(T, xi, params) <= 1e-9
        dT, dxi = np.diff(T), np.diff(xi)
        # Heating never makes martensite, cooling never makes austenite.
        assert np.all(dxi[dT > 0] <= 1e-12)
        assert np.all(dxi[dT < 0] >= -1e-12)


def test_tracker_matches_array_law_without_deadband():
    T = 60 + 30 * np.sin(np.linspace(0, 12, 400))
    tracker = PhaseTracker(**PAPER)
    online = np.array([tracker.update(v)[0] for v in T])
    np.testing.assert_allclose(online, martensite_fraction(T, **PAPER), atol=1e-14)


def test_tracker_deadband_ignores_noise():
    rng = np.random.default_rng(3)
    T = 90 + rng.normal(0, 0.05, 500)
    tracker = PhaseTracker(**PAPER, deadband=0.5)
    xi = np.array([tracker.update(v)[0] for v in T])
    assert tracker.direction == 1.0
    assert np.ptp(xi) < 0.01


@pytest.mark.parametrize("bad", [dict(A_s=80.0, A_f=70.0), dict(M_s=20.0, M_f=30.0)])
def test_ordering_is_enforced(bad):
    params = dict(PAPER, **bad)
    with pytest.raises(ValueError, match="need"):
        martensite_fraction(np.array([20.0, 30.0]), **params)


def test_nan_temperature_is_refused():
    with pytest.raises(ValueError, match="NaN"):
        martensite_fraction(np.array([20.0, np.nan]), **PAPER)
