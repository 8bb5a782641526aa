"""Identification building blocks: coordinates, statistics, fit %, regimes, report writing."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.identify.compare import fit_percent
from sma_core.identify.problem import noise_level
from sma_core.identify.report import clean, write_report
from sma_core.identify.rig_prior import findings
from sma_core.identify.statistics import (
    bic,
    cross_correlation,
    effective_samples,
    integrated_time,
    least_squares_covariance,
    whiteness,
)
from sma_core.identify.transform import MIN_BAND, Transform
from sma_core.model import DEFAULT_FREE, Model
from sma_core.phase import PhaseTracker
from sma_core.rig import Rig


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-50, 50, allow_nan=False), min_size=len(DEFAULT_FREE),
                max_size=len(DEFAULT_FREE)))
def test_every_point_of_the_box_keeps_the_band_order(z):
    tf = Transform(Model(), DEFAULT_FREE)
    z = np.clip(np.array(z), tf.lower, tf.upper)
    v = tf.values(z)
    assert v["A_s"] < v["A_f"] and v["M_f"] < v["M_s"]
    tf.to_model(z)  # the model accepts every point (bounds and ordering)


def test_coordinates_round_trip_and_log_scale():
    m = Model(parameters={"A_s": 55.0, "A_f": 90.0, "M_s": 70.0, "M_f": 40.0, "J": 3e-6})
    tf = Transform(m, DEFAULT_FREE)
    back = tf.values(tf.coordinates())
    for name in DEFAULT_FREE:
        assert back[name] == pytest.approx(m[name], rel=1e-12)
    kinds = {c.name: c.kind for c in tf.coords}
    assert kinds["J"] == "log" and kinds["A_f"] == "width" and kinds["M_s"] == "width"


def test_a_free_band_end_stays_beside_the_held_one():
    m = Model()
    tf = Transform(m, ["A_s"])
    assert tf.values(tf.upper)["A_s"] <= m["A_f"] - MIN_BAND
    tf = Transform(m, ["M_s"])
    assert tf.values(tf.lower)["M_s"] >= m["M_f"] + MIN_BAND


def test_jacobian_of_the_coordinates_matches_finite_differences():
    tf = Transform(Model(), DEFAULT_FREE)
    z = tf.coordinates()
    D = tf.jacobian(z)
    h = 1e-7
    base = tf.values(z)
    for j in range(z.size):
        zj = z.copy()
        zj[j] += h
        vj = tf.values(zj)
        col = np.array([(vj[n] - base[n]) / h for n in tf.free])
        np.testing.assert_allclose(D[:, j], col, rtol=1e-4, atol=1e-9)


def test_fit_percent_as_matlab_compare():
    y = np.sin(np.linspace(0, 10, 1000))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    assert fit_percent(y, 0.5 * y) == pytest.approx(100 * (1 - np.linalg.norm(0.5 * y) /
                                                           np.linalg.norm(y - y.mean())))
    assert math.isnan(fit_percent(np.ones(5), np.ones(5)))


def test_noise_level_of_a_smooth_signal_plus_white_noise():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 10, 5000)
    y = np.sin(t) + 0.05 * rng.standard_normal(t.size)
    assert noise_level(y) == pytest.approx(0.05, rel=0.1)


def test_effective_samples_of_white_and_ar1_series():
    rng = np.random.default_rng(1)
    e = rng.standard_normal(20000)
    assert effective_samples(e) == pytest.approx(20000, rel=0.1)
    a = 0.9
    x = np.empty(20000)
    x[0] = 0.0
    for k in range(1, x.size):
        x[k] = a * x[k - 1] + e[k]
    # AR(1): tau = (1 + a) / (1 - a) = 19
    assert integrated_time(x) == pytest.approx(19.0, rel=0.25)


def test_whiteness_and_cross_correlation_tests():
    rng = np.random.default_rng(2)
    e = rng.standard_normal(5000)
    assert whiteness(e, 30)["white"]
    smooth = np.convolve(e, np.ones(20) / 20, mode="same")
    assert not whiteness(smooth, 30)["white"]
    u = rng.standard_normal(5000)
    assert cross_correlation(e, u, 20)["independent"]
    leaky = e + np.roll(u, 3)
    x = cross_correlation(leaky, u, 20)
    assert not x["independent"]
    assert x["lags"][np.argmax(np.abs(x["r"]))] == 3


def test_the_covariance_keeps_a_trade_between_columns_of_different_units():
    """Two nearly dependent columns, one 400 times the other's size (an angle gain against a
    pre-strain): their trade is a real direction with a large variance, not a null one.
    Without the columns scaled, its singular value is 2e-5 of the largest and a relative
    cut-off of 1e-4 drops it, giving both a standard deviation 100 times too small."""
    rng = np.random.default_rng(3)
    a = rng.standard_normal(2000)
    J = np.column_stack([400.0 * a, a + 0.003 * rng.standard_normal(2000)])
    exact = np.linalg.inv(J.T @ J)
    cov, null = least_squares_covariance(J, 1.0, 1e-4)
    assert null.shape == (0, 2)
    assert np.allclose(cov, exact, rtol=1e-8)
    _, S, _ = np.linalg.svd(J)
    assert S[1] / S[0] < 1e-4
    # a column of zeros (a parameter no channel sees) is a null direction; the rest is kept
    cov, null = least_squares_covariance(np.column_stack([J, np.zeros(2000)]), 1.0, 1e-4)
    assert np.allclose(np.abs(null), [[0.0, 0.0, 1.0]])
    assert np.allclose(cov[:2, :2], exact, rtol=1e-8) and cov[2, 2] == 0.0


def test_a_rig_constant_just_outside_its_tolerance_is_at_the_edge_not_off():
    """Off means outside the tolerance by more than twice the record's standard deviation."""
    rig = Rig()
    s = rig.tolerance("R")

    def said(dev, sd):
        m = Model(rig=rig).with_parameters({"R": rig.R + dev * s})
        (f,) = findings(m, ["R"], {"R": sd * s})
        return f["off"], f["edge"]

    assert said(0.5, 0.01) == (False, False)
    assert said(1.05, 0.1) == (False, True)       # outside by 0.05, its sd 0.1
    assert said(-1.5, 0.2) == (True, False)       # outside by 0.5, beyond 2 sd
    assert said(1.5, 0.3) == (False, True)
    (f,) = findings(Model(rig=rig).with_parameters({"R": rig.R + 1.05 * s}), ["R"], {})
    assert f["off"] and not f["edge"]             # no uncertainty: the tolerance alone


def test_bic_prefers_the_smaller_model_at_equal_error():
    assert bic(1.0, 100, 3, 50.0) < bic(1.0, 100, 4, 50.0)
    assert bic(0.5, 100, 4, 50.0) < bic(1.0, 100, 3, 50.0)


def test_deadband_phase_law_equals_the_phase_tracker():
    from sma_core.identify.wire_test import deadband_fraction
    rng = np.random.default_rng(3)
    T = np.concatenate([np.linspace(30, 140, 300), np.linspace(140, 30, 300)])
    T = T + 0.4 * rng.standard_normal(T.size)
    tr = PhaseTracker(60.0, 90.0, 75.0, 35.0, deadband=1.0)
    expected = np.array([tr.update(float(x))[0] for x in T])
    np.testing.assert_allclose(deadband_fraction(T, 60.0, 90.0, 75.0, 35.0, 1.0), expected)


def test_report_json_is_clean():
    out = clean({"a": np.float64(np.nan), "b": [np.int64(3), np.inf], "c": np.array([1.0, 2.0]),
                 "d": np.bool_(True)})
    assert out == {"a": None, "b": [3, None], "c": [1.0, 2.0], "d": True}
    json.dumps(out, allow_nan=False)


def test_report_directory_is_replaced_whole_or_not_at_all(tmp_path):
    out = tmp_path / "rep"
    write_report(out, {"record": "r", "baseline": {"effects": [], "fit_percent": {}},
                       "segments": {"text": ""}})
    assert json.loads((out / "report.json").read_text())["record"] == "r"
    bad = {"record": "r2", "baseline": {"effects": [], "fit_percent": {}},
           "segments": {"text": ""}, "x": object()}
    with pytest.raises(TypeError):
        write_report(out, bad)
    assert json.loads((out / "report.json").read_text())["record"] == "r"
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]


def test_report_refuses_to_replace_a_foreign_directory(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(FileExistsError):
        write_report(tmp_path / "mine", {"record": "r", "baseline": {}, "segments": {"text": ""}})
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "x"
