"""The in-process simulated bench (sma_core.bench): same tick as the plant node."""

import math

import numpy as np
import pytest

from sma_core.bench import SimulatedDAQ, run_closed_loop, run_open_loop, sine_command
from sma_core.model import Model
from sma_core.safety import SafetyBits, SafetyLimits
from sma_core.simulate import simulate

MODEL = Model()
RATE = 500.0


def test_open_loop_with_ideal_sensors_is_the_whole_record_simulation():
    u = sine_command(3.0, 0.5)
    rec = run_open_loop(MODEL, u, 4.0, RATE, noise=False, safety=False)
    ref = simulate(MODEL, rec.t, np.array([u(t) for t in rec.t]))
    for c in ("theta", "T_a", "T_b", "xi_a", "xi_b"):
        np.testing.assert_allclose(rec.true[c], ref[c], rtol=0, atol=1e-9 * max(1, np.abs(ref[c]).max()))
    np.testing.assert_allclose(rec.theta, ref["theta_meas"], atol=1e-12)
    assert np.ptp(rec.theta) > 0.1


def test_a_noisy_run_replays_from_its_recorded_currents():
    rec = run_open_loop(MODEL, sine_command(2.0, 1.0), 2.0, RATE, seed=4, safety=False)
    replay = simulate(MODEL, rec.t, currents=rec.currents)
    np.testing.assert_allclose(replay["theta"], rec.true["theta"], atol=1e-12)
    resid = rec.theta - replay["theta_meas"]
    assert 0 < np.std(resid) < 3e-4          # the potentiometer's noise and step, nothing else


def test_seed_reproduces_and_changes_the_noise():
    runs = [run_open_loop(MODEL, sine_command(), 0.5, RATE, seed=s) for s in (1, 1, 2)]
    np.testing.assert_array_equal(runs[0].T_a, runs[1].T_a)
    assert not np.array_equal(runs[0].T_a, runs[2].T_a)


def test_command_delay_one_applies_the_reply_at_the_next_tick():
    outputs = []

    def controller(t, sample):
        outputs.append(round(t * 1000) / 1000)    # u = t, distinct every tick
        return outputs[-1]

    rec = run_closed_loop(MODEL, controller, 0.2, RATE, noise=False)
    assert rec.safety[0] == SafetyBits.STALE_COMMAND and math.isnan(rec.u[0])
    np.testing.assert_allclose(rec.u[1:], np.array(outputs[:-1]))
    rec0 = run_closed_loop(MODEL, lambda t, s: round(t * 1000) / 1000, 0.2, RATE, noise=False,
                           command_delay=0)
    np.testing.assert_allclose(rec0.u, np.round(rec0.t * 1000) / 1000)
    assert np.all(rec0.safety == 0)


def test_watchdog_cuts_the_currents_after_the_timeout():
    timeout = 0.05
    rec = run_closed_loop(MODEL, lambda t, s: 1.0 if t < 1.0 else None, 1.5, RATE, noise=False,
                          safety=SafetyLimits(command_timeout=timeout))
    k_last = int(round(1.0 * RATE)) - 1          # last reply computed at t < 1.0
    t_received = rec.t[k_last + 1]                # handed to the driver at the next tick
    cut = np.flatnonzero(rec.safety & SafetyBits.STALE_COMMAND)
    cut = cut[cut > 10]
    assert rec.t[cut[0]] - t_received == pytest.approx(timeout, abs=1e-9)
    assert np.all(rec.i_a[cut] == 0) and np.all(rec.i_b[cut] == 0)
    assert np.all(rec.true["i_a"][cut] == 0.0)
    assert np.all(rec.safety[1:cut[0]] == 0)


def test_over_temperature_cuts_and_hysteresis_restores():
    limits = SafetyLimits(temperature_limit=60.0, temperature_hysteresis=5.0)
    rec = run_closed_loop(MODEL, lambda t, s: 4.0, 6.0, RATE, safety=limits, seed=2)
    hot = (rec.safety & SafetyBits.OVER_TEMPERATURE) != 0
    assert hot.any() and (~hot[1:]).any()
    k = int(np.flatnonzero(hot)[0])
    assert rec.T_a[k] > 60.0 and np.all(rec.T_a[1:k] <= 60.0)
    assert rec.i_a[k] == pytest.approx(0.0, abs=1e-3) and math.isnan(rec.u[k])
    back = k + int(np.flatnonzero(~hot[k:])[0])
    assert rec.T_a[back] < 55.0 and np.all(rec.T_a[k:back] >= 55.0)
    assert rec.true["T_a"].max() < 62.0               # the cut holds the wire near the limit


def test_nan_command_is_refused_and_reported_next_tick():
    rec = run_closed_loop(MODEL, lambda t, s: math.nan if 0.1 <= t < 0.12 else 0.5, 0.3, RATE,
                          noise=False)
    bad = (rec.safety & SafetyBits.INVALID_COMMAND) != 0
    np.testing.assert_array_equal(np.flatnonzero(bad), np.arange(51, 61))
    assert np.all(rec.true["i_a"][bad] == 0) and np.all(np.isnan(rec.u_requested[bad]))
    assert rec.safety[61] == 0 and rec.u[61] == 0.5


def test_to_record_follows_the_contract_rules_for_a_cut_drive():
    """The in-process bench's record is made by the one samples -> Record conversion: the
    first tick is cut (no command yet), so the input is the measured currents and u is kept
    as the extra column u_applied (NaN there); an enabled stretch has u as its input."""
    rec = run_closed_loop(MODEL, lambda t, s: 1.0, 0.1, RATE)
    assert rec.safety[0] != 0 and np.isnan(rec.u[0])
    whole = rec.to_record()
    assert "u" not in whole.channel_names and {"i_a", "i_b", "theta"} <= set(whole.channel_names)
    assert np.isnan(whole["u_applied"][0]) and np.all(whole["u_applied"][1:] == 1.0)
    assert any("drive was cut" in n for n in whole.meta["notes"])
    np.testing.assert_array_equal(whole["safety"], rec.safety)
    r = rec.segment(1, len(rec)).to_record()
    assert len(r) == len(rec) - 1 and set(r.channel_names) >= {"u", "theta", "T_a", "i_a"}
    np.testing.assert_allclose(r.t, rec.t[1:], atol=1e-9)   # time kept as it is
    assert r.meta["lost_samples"] == 0


def test_simulated_daq_refuses_advance_before_a_decision():
    daq = SimulatedDAQ(MODEL)
    with pytest.raises(RuntimeError, match="before sample"):
        daq.advance()
    s = daq.sample()
    assert s["sequence"] == 0 and s["safety"] == SafetyBits.STALE_COMMAND
    daq.advance()
    assert daq.k == 1 and daq.time == pytest.approx(0.002)


def test_bad_arguments():
    with pytest.raises(ValueError, match="duration"):
        run_closed_loop(MODEL, lambda t, s: 0.0, -1.0)
    with pytest.raises(ValueError, match="command_delay"):
        run_closed_loop(MODEL, lambda t, s: 0.0, 1.0, command_delay=2)
    with pytest.raises(ValueError, match="one value per sample"):
        run_open_loop(MODEL, np.zeros(3), 1.0)
    with pytest.raises(TypeError, match="safety"):
        run_closed_loop(MODEL, lambda t, s: 0.0, 1.0, safety="yes")
