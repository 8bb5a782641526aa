"""Sensor noise and ADC quantisation (sma_core.sensors, eq. S1)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.sensors import DEFAULT_CHANNELS, SENSOR_CHANNELS, ChannelSpec, Sensors, quantise

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


def _obs(theta=0.1, torque=0.001, T_a=40.0, T_b=30.0, i_a=0.5, i_b=0.3):
    return {"theta_meas": theta, "torque_meas": torque, "T_a_meas": T_a, "T_b_meas": T_b,
            "i_a": i_a, "i_b": i_b, "theta": 99.0, "T_a": 99.0, "T_b": 99.0}


def test_default_resolutions_are_the_documented_converters():
    assert DEFAULT_CHANNELS["theta"].step == pytest.approx(2 * math.pi / 2 ** 16)
    assert DEFAULT_CHANNELS["T_a"].step == 0.1
    assert DEFAULT_CHANNELS["T_b"].step == 0.1
    assert DEFAULT_CHANNELS["i_a"].step == pytest.approx(2.0 / 2 ** 16)
    assert DEFAULT_CHANNELS["torque"].step == pytest.approx(0.1 / 2 ** 16)
    for spec in DEFAULT_CHANNELS.values():
        assert spec.source and spec.noise_std > 0


@settings(max_examples=200, deadline=None)
@given(y=finite, which=st.sampled_from(SENSOR_CHANNELS))
def test_quantised_reading_is_on_the_grid_within_half_a_step(y, which):
    spec = DEFAULT_CHANNELS[which]
    q = float(quantise(y, spec.lower, spec.upper, spec.step))
    assert spec.lower <= q <= spec.upper
    codes = (q - spec.lower) / spec.step
    assert abs(codes - round(codes)) < 1e-6
    clipped = min(max(y, spec.lower), spec.upper)
    assert abs(q - clipped) <= spec.step / 2 + 1e-9


def test_rails_saturate_and_nan_stays_nan():
    spec = DEFAULT_CHANNELS["T_a"]
    assert float(quantise(1e4, spec.lower, spec.upper, spec.step)) == spec.upper
    assert float(quantise(-1e4, spec.lower, spec.upper, spec.step)) == spec.lower
    assert math.isnan(float(quantise(np.nan, spec.lower, spec.upper, spec.step)))
    s = Sensors(noise=False)
    assert s.read(_obs(T_a=500.0))["T_a"] == spec.upper
    assert math.isnan(s.read(_obs(T_a=math.nan))["T_a"])


def test_reading_takes_the_sensor_outputs_not_the_true_states():
    r = Sensors(noise=False, quantise=False).read(_obs())
    assert r == {"theta": 0.1, "torque": 0.001, "T_a": 40.0, "T_b": 30.0, "i_a": 0.5, "i_b": 0.3}


def test_same_seed_same_readings_other_seed_other_readings():
    a = [Sensors(seed=7).read(_obs()) for _ in range(2)]
    assert a[0] == a[1]
    b = Sensors(seed=8).read(_obs())
    assert b != a[0]


def test_noise_statistics_match_each_channel():
    s = Sensors(seed=3, quantise=False)
    n = 20000
    rows = [s.read(_obs()) for _ in range(n)]
    for c in SENSOR_CHANNELS:
        x = np.array([r[c] for r in rows])
        true = Sensors(noise=False, quantise=False).read(_obs())[c]
        std = DEFAULT_CHANNELS[c].noise_std
        assert abs(x.mean() - true) < 4 * std / math.sqrt(n)
        # sample std of n normals: relative standard error 1/sqrt(2n) = 0.5 %; allow 4 of them
        assert abs(x.std() / std - 1) < 4 / math.sqrt(2 * n)


def test_read_arrays_matches_the_noise_free_scalar_path():
    traj = {"theta": np.linspace(-1, 1, 50), "torque": np.zeros(50), "T_a": np.full(50, 42.04),
            "T_b": np.full(50, 30.0), "i_a": np.full(50, 0.4), "i_b": np.full(50, 0.4)}
    s = Sensors(noise=False)
    arrays = s.read_arrays(traj)
    for k in (0, 17, 49):
        one = s.read({c: traj[c][k] for c in traj})
        for c in SENSOR_CHANNELS:
            assert arrays[c][k] == pytest.approx(one[c], abs=1e-12)
    assert np.all(arrays["T_a"] == pytest.approx(42.0))


def test_no_load_cell_reads_nan_torque():
    r = Sensors(seed=1, load_cell=False).read(_obs())
    assert math.isnan(r["torque"]) and math.isfinite(r["theta"])


def test_subset_readings_draw_from_one_stream_in_order():
    s1, s2 = Sensors(seed=5, quantise=False), Sensors(seed=5, quantise=False)
    first = s1.read(_obs(), ("T_a",))
    second = s1.read(_obs(), ("theta",))
    both = s2.read(_obs(), ("T_a", "theta"))
    assert set(first) == {"T_a"} and set(second) == {"theta"}
    assert first["T_a"] == both["T_a"] and second["theta"] == both["theta"]
    assert first["T_a"] != 40.0


def test_bad_channel_specs_are_refused():
    with pytest.raises(ValueError, match="range"):
        ChannelSpec("x", "-", 1.0, 0.0, 0.1, 0.0, "")
    with pytest.raises(ValueError, match="noise_std"):
        ChannelSpec("x", "-", 0.0, 1.0, 0.1, -1.0, "")
    with pytest.raises(KeyError, match="unknown sensor channel 'pressure'"):
        Sensors({"pressure": DEFAULT_CHANNELS["T_a"]})
    with pytest.raises(KeyError, match="unknown sensor channel"):
        Sensors().read(_obs(), ("pressure",))
