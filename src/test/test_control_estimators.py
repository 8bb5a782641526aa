"""Differentiator, phase estimator and references of the controller."""

import math

import numpy as np
import pytest

from sma_core.control.differentiator import LowPassDifferentiator
from sma_core.control.phase_estimate import PhaseEstimator
from sma_core.control.references import Reference, SampledReference
from sma_core.model import Model
from sma_core.phase import heating_curve, martensite_fraction


def test_differentiator_gives_the_exact_slope_of_a_ramp_after_its_transient():
    d = LowPassDifferentiator(25.0, 500.0)
    t = np.arange(1000) / 500.0
    out = np.array([d.update(2.0 * v + 1.0) for v in t])
    assert out[-1, 1] == pytest.approx(2.0, rel=1e-9)
    assert abs(out[-1, 2]) < 1e-6
    # the value lags by the documented group delay 3 / w
    assert (2.0 * t[-1] + 1.0) - out[-1, 0] == pytest.approx(2.0 * d.group_delay, rel=1e-6)


def test_differentiator_derivatives_of_a_sine_are_the_delayed_true_ones():
    d = LowPassDifferentiator(25.0, 500.0)
    t = np.arange(2500) / 500.0
    w = 2 * np.pi * 1.0
    out = np.array([d.update(math.sin(w * v)) for v in t])
    late = t > 1.0
    td = t[late] - d.group_delay
    # at f/f_c = 0.04 the gain error of (1 + s/w)^-3 is below 0.3 %
    assert np.max(np.abs(out[late, 1] - w * np.cos(w * td))) < 0.01 * w
    assert np.max(np.abs(out[late, 2] + w * w * np.sin(w * td))) < 0.02 * w * w


def test_differentiator_attenuates_noise_above_its_cutoff():
    rng = np.random.default_rng(0)
    d = LowPassDifferentiator(10.0, 500.0)
    out = np.array([d.update(v) for v in rng.normal(0, 1e-3, 5000)])
    # white noise of 1e-3 differentiated raw would give ~1e-3 * 500 * sqrt(2) = 0.7 rad/s
    assert np.std(out[500:, 1]) < 0.1 * 0.7


def test_differentiator_reset_restarts_at_rest():
    d = LowPassDifferentiator(25.0, 500.0)
    for k in range(100):
        d.update(0.01 * k)
    d.reset(3.0)
    assert d.state == (3.0, 0.0, 0.0)
    value, rate, acc = d.update(3.0)
    assert (value, rate, acc) == pytest.approx((3.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("cutoff, rate", [(0.0, 500.0), (250.0, 500.0), (-1.0, 500.0),
                                          (10.0, 0.0), (math.nan, 500.0)])
def test_differentiator_bad_settings_are_refused(cutoff, rate):
    with pytest.raises(ValueError, match="differentiator"):
        LowPassDifferentiator(cutoff, rate)


def test_differentiator_refuses_nan():
    with pytest.raises(ValueError, match="not finite"):
        LowPassDifferentiator(10.0, 500.0).update(math.nan)


def test_phase_estimator_follows_the_phase_law_with_branch_memory():
    m = Model()
    T = np.concatenate([np.linspace(40, 120, 200), np.linspace(120, 70, 120),
                        np.linspace(70, 100, 80)])
    est = PhaseEstimator(m, deadband=0.0)
    xa = np.array([est.update(v, 40.0).xi_a for v in T])
    ref = martensite_fraction(T, m["A_s"], m["A_f"], m["M_s"], m["M_f"])
    assert np.max(np.abs(xa - ref)) < 1e-12


def test_phase_estimator_deadband_keeps_the_branch_under_noise():
    m = Model()
    rng = np.random.default_rng(1)
    T = np.linspace(60, 110, 2000) + rng.normal(0, 0.1, 2000)   # heating, 0.1 degC noise
    major = np.array([heating_curve(v, m["A_s"], m["A_f"]) for v in T])
    noisy = PhaseEstimator(m, deadband=0.0)
    kept = PhaseEstimator(m, deadband=0.6)
    x0 = np.array([noisy.update(v, 40.0).xi_a for v in T])
    x1 = np.array([kept.update(v, 40.0).xi_a for v in T])
    # with the deadband no noise reversal is taken: xi stays on the major heating curve
    assert np.max(np.abs(x1 - major)) < 1e-12
    # without it every noise reversal starts a minor loop and xi drifts off the curve
    assert np.max(np.abs(x0 - major)) > 0.1


def test_phase_estimator_refuses_bad_input():
    with pytest.raises(ValueError, match="deadband"):
        PhaseEstimator(Model(), deadband=-1.0)
    with pytest.raises(ValueError, match="finite"):
        PhaseEstimator(Model()).update(math.nan, 30.0)


@pytest.mark.parametrize("ref", [
    Reference("sine", amplitude=0.2, frequency=0.7, offset=0.05, start=0.3),
    Reference("chirp", amplitude=0.1, frequency=0.2, frequency_end=2.0, sweep_duration=5.0),
    Reference("chirp", amplitude=0.1, frequency=1.5, frequency_end=0.5, sweep_duration=2.0),
])
def test_reference_derivatives_are_the_derivatives_of_its_value(ref):
    h = 1e-5
    for t in np.linspace(0.5, 7.0, 23):
        r = ref(t)
        rp, rm = ref(t + h), ref(t - h)
        for k in range(3):
            assert r[k + 1] == pytest.approx((rp[k] - rm[k]) / (2 * h), rel=1e-4, abs=1e-6)


def test_step_square_and_chirp_values():
    step = Reference("step", amplitude=0.2, offset=0.1, start=1.0)
    assert step(0.99) == (0.1, 0.0, 0.0, 0.0) and step(1.0)[0] == pytest.approx(0.3)
    sq = Reference("square", amplitude=0.2, frequency=1.0)
    assert sq(0.25)[0] == 0.2 and sq(0.75)[0] == -0.2 and sq(0.75)[1:] == (0.0, 0.0, 0.0)
    ch = Reference("chirp", amplitude=1.0, frequency=0.5, frequency_end=1.5, sweep_duration=10.0)
    assert ch.frequency_at(0.0) == 0.5 and ch.frequency_at(5.0) == 1.0 and ch.frequency_at(20.0) == 1.5
    # after the sweep the chirp is a sine at f1, continuous at the end of the sweep
    assert ch(10.0 - 1e-9)[0] == pytest.approx(ch(10.0 + 1e-9)[0], abs=1e-6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="ramp"), "kind"), (dict(kind="sine", frequency=0.0), "frequency"),
    (dict(kind="chirp", frequency_end=-1.0), "frequency_end"),
    (dict(kind="chirp", sweep_duration=0.0), "sweep_duration"),
    (dict(kind="sine", amplitude=math.nan), "amplitude"),
])
def test_bad_references_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Reference(**kwargs)


def test_sampled_reference_holds_its_value_and_estimates_its_rate():
    ref = SampledReference(500.0, cutoff_hz=5.0)
    out = []
    for k in range(2000):
        ref.set(0.001 * k)          # a ramp of 0.5 /s arriving at 500 Hz
        out.append(ref(k / 500.0))
    assert out[-1][0] == pytest.approx(1.999)
    assert out[-1][1] == pytest.approx(0.5, rel=1e-3)
    with pytest.raises(ValueError):
        ref.set(math.inf)
