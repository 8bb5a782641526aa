"""The controller on the in-process bench: tracking, safe state, resume, refused gains."""

import math

import numpy as np
import pytest

from sma_core.bench import run_closed_loop
from sma_core.control.controller import Controller, Measurement
from sma_core.control.gains import GAINS, checked_gains, gain_names, paper_gains
from sma_core.control.references import Reference
from sma_core.experiments.loop import run_controller
from sma_core.model import Model
from sma_core.rig import Rig

AMPLITUDE = {"position": math.radians(10.0), "torque": 0.0035}


def plant(mode):
    return Model(Rig(k_load=0.02)) if mode == "torque" else Model()


@pytest.mark.parametrize("mode", ["position", "torque"])
@pytest.mark.parametrize("law", ["fl", "smc"])
def test_each_law_tracks_a_slow_sine_with_bounded_error(law, mode):
    A, f = AMPLITUDE[mode], 0.2
    model = plant(mode)
    ref = Reference("sine", amplitude=A, frequency=f, start=0.5)
    run = run_controller(model, Controller(model, law, mode, reference=ref), 0.5 + 2 / f, seed=3)
    last = run.t >= 0.5 + 1 / f                          # the second period
    err = run.output(mode, true=False)[last] - run.signals["reference"][last]
    assert np.sqrt(np.mean(err ** 2)) < 0.03 * A
    assert np.max(np.abs(err)) < 0.08 * A
    assert not run.signals["safe_state"].any() and run.reasons == ()
    assert np.all(np.abs(run.signals["u"]) <= 4.0)


def test_the_papers_position_fl_gains_do_not_track_at_500_hz():
    """K1 = 1e5 on e'': 1e5 * 2 ms = 200 per step, the discrete loop cannot realise it."""
    model = plant("position")
    ref = Reference("sine", amplitude=AMPLITUDE["position"], frequency=0.5, start=0.5)
    gains = {n: paper_gains()[n] for n in gain_names("position", "fl")}
    run = run_controller(model, Controller(model, "fl", "position", gains=gains, reference=ref),
                         4.5, seed=3)
    late = run.t > 2.5
    err = run.output("position", true=False)[late] - run.signals["reference"][late]
    assert np.sqrt(np.mean(err ** 2)) > 0.2 * AMPLITUDE["position"]
    assert run.signals["saturated"][late].mean() > 0.9


def _feed(ctrl, t, theta=0.0, torque=0.0, T=38.0):
    ctrl.observe(Measurement(t, theta, torque, T, T))
    return ctrl.command(t)


def test_stale_measurement_puts_the_output_in_the_safe_state_and_good_data_resumes():
    ctrl = Controller(Model(), "smc", "position",
                      reference=Reference("sine", amplitude=0.1, frequency=0.5))
    period = ctrl.period
    for k in range(200):
        step = _feed(ctrl, k * period, theta=0.01 * math.sin(k * period))
        assert not step.safe_state and math.isfinite(step.u)
    last = 199 * period
    limit = ctrl.settings["stale_periods"] * period
    assert not ctrl.command(last + limit * 0.9).safe_state
    stale = ctrl.command(last + limit * 1.5)
    assert stale.safe_state and math.isnan(stale.u) and "stale" in stale.reason
    assert f"{limit * 1.5 * 1e3:.1f} ms" in stale.reason     # how long it has been, in the reason
    # good data again: the loop resumes with the differentiator restarted at rest
    t = last + 0.5
    step = _feed(ctrl, t, theta=0.05)
    assert not step.safe_state and step.reason == "" and math.isfinite(step.u)
    # (before the gap the angle was moving; a restart at rest at 0.05 rad shows no rate)
    assert ctrl.diff.state == pytest.approx((0.05, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("channel", ["theta", "T_a", "T_b"])
def test_invalid_measurement_puts_the_output_in_the_safe_state(channel):
    ctrl = Controller(Model(), "fl", "position")
    for k in range(10):
        _feed(ctrl, k * ctrl.period)
    values = dict(time=10 * ctrl.period, theta=0.0, torque=0.0, T_a=38.0, T_b=38.0)
    values[channel] = math.nan
    ctrl.observe(Measurement(**values))
    step = ctrl.command(values["time"])
    assert step.safe_state and channel in step.reason and math.isnan(step.u)
    assert not _feed(ctrl, 11 * ctrl.period).safe_state


def test_missing_torque_matters_only_in_torque_mode():
    pos = Controller(Model(Rig(k_load=0.02)), "fl", "position")
    tor = Controller(Model(Rig(k_load=0.02)), "fl", "torque")
    for c in (pos, tor):
        c.observe(Measurement(0.0, 0.0, math.nan, 38.0, 38.0))
    assert not pos.command(0.0).safe_state
    step = tor.command(0.0)
    assert step.safe_state and "torque" in step.reason


def test_no_measurement_yet_is_the_safe_state():
    step = Controller(Model(), "smc", "position").command(0.0)
    assert step.safe_state and step.reason == "no measurement yet"


def test_in_closed_loop_a_gap_in_the_samples_stops_the_commands_and_tracking_resumes():
    model = plant("position")
    A = AMPLITUDE["position"]
    ref = Reference("sine", amplitude=A, frequency=0.25, start=0.5)
    ctrl = Controller(model, "smc", "position", reference=ref)
    sent = []

    def callback(t, sample):
        if not 4.0 <= t < 4.5:                    # the samples stop arriving for 0.5 s
            ctrl.observe(Measurement(t, sample["theta"], sample["torque"], sample["T_a"],
                                     sample["T_b"]))
        step = ctrl.command(t)
        sent.append((t, step.safe_state, step.reason, step.reference))
        return None if step.safe_state else step.u

    rec = run_closed_loop(model, callback, 12.0, seed=4)
    t = rec.t
    safe = np.array([s[1] for s in sent])
    gap = (t >= 4.0 + (ctrl.settings["stale_periods"] + 1) * ctrl.period) & (t < 4.5)
    assert safe[gap].all()
    assert any("stale" in s[2] for s in sent)
    # the driver's watchdog cut the drive while the controller was silent
    assert (rec["safety"][(t > 4.2) & (t < 4.5)] & 1).all()
    # tracking resumes: after the gap the output is back on the reference
    late = t > 8.0
    ref_values = np.array([s[3] for s in sent])
    err = rec["theta"][late] - ref_values[late]
    assert not safe[t >= 4.5].any()
    assert np.sqrt(np.mean(err ** 2)) < 0.03 * A


def test_bad_gains_are_refused_with_their_reason_and_nothing_changes():
    ctrl = Controller(Model(), "fl", "position")
    before = ctrl.gains
    with pytest.raises(ValueError, match=r"position\.fl\.K2 = -1"):
        ctrl.set_gains({"position.fl.K1": 50.0, "position.fl.K2": -1.0})
    assert ctrl.gains == before
    with pytest.raises(ValueError, match="unknown gain"):
        ctrl.set_gains({"position.fl.K4": 1.0})
    with pytest.raises(ValueError, match="finite"):
        ctrl.set_gains({"position.fl.K1": math.nan})
    with pytest.raises(ValueError, match="number"):
        ctrl.set_gains({"position.fl.K1": "fast"})
    ctrl.set_gains({"position.fl.K1": 50.0})
    assert ctrl.gains["position.fl.K1"] == 50.0


@pytest.mark.parametrize("kwargs, match", [
    (dict(law="pid"), "law"), (dict(mode="speed"), "mode"),
    (dict(settings={"rate_hz": 0.0}), "rate_hz"), (dict(settings={"bogus": 1.0}), "unknown"),
    (dict(settings={"differentiator_hz": 400.0}), "cutoff_hz"),
    (dict(mode="torque"), "k_load"),
])
def test_bad_configuration_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Controller(Model(), **kwargs)


def test_every_default_gain_is_inside_its_range_and_paper_values_are_given():
    for name, spec in GAINS.items():
        assert spec.lower <= spec.default <= spec.upper, name
        assert spec.paper is not None, name
    assert checked_gains() == {n: s.default for n, s in GAINS.items()}


def test_printed_fl_gain_ordering_hurwitz():
    """s^3 + K1 s^2 + K2 s + K3 with the printed (1e5, 100, 1) is Hurwitz; reversed it is not."""
    printed = np.roots([1.0, 1e5, 100.0, 1.0])
    reversed_ = np.roots([1.0, 1.0, 100.0, 1e5])
    assert np.all(printed.real < 0)
    assert np.any(reversed_.real > 0)
    # the printed ordering's slow pair: |s| ~ 3e-3 rad/s
    assert np.min(np.abs(printed)) == pytest.approx(math.sqrt(1e-5), rel=1e-3)
