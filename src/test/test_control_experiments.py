"""Experiment measures (fundamental, cut-off, step), the bang-bang bound, robustness cases,
loop-timing analysis, and the sma-experiment command line."""

import json
import math

import numpy as np
import pytest

from sma_core.cli.experiment import main as experiment
from sma_core.experiments.bang_bang import bang_bang_point
from sma_core.experiments.frequency_response import ControllerSpec, controller_point
from sma_core.experiments.loop_timing import command_latency, loop_timing, meets_targets, sample_use
from sma_core.experiments.response import cutoff, fundamental, step_measures, whole_periods
from sma_core.experiments.robustness import robustness_cases
from sma_core.model import Model


def test_fundamental_recovers_amplitude_and_phase_under_noise_and_offset():
    rng = np.random.default_rng(0)
    t = np.arange(0, 2.0, 0.002)                    # three whole periods at 1.5 Hz
    y = 0.3 + 0.7 * np.sin(2 * np.pi * 1.5 * t - math.radians(40)) + rng.normal(0, 0.01, t.size)
    y += 0.2 * np.sin(2 * np.pi * 4.5 * t)          # a harmonic does not enter the fundamental
    h = fundamental(t, y, 1.5)
    assert h.amplitude == pytest.approx(0.7, abs=2e-3)
    assert h.phase_deg == pytest.approx(-40.0, abs=0.3)
    assert h.mean == pytest.approx(0.3, abs=2e-3)


def test_whole_periods_mask_holds_that_many_periods():
    t = np.arange(0, 10.0, 0.002)
    mask = whole_periods(t, 0.8, 3)
    assert mask.sum() == round(3 / 0.8 / 0.002)
    assert t[mask][-1] == t[-1]


def test_cutoff_interpolates_in_log_frequency():
    f = [0.5, 1.0, 2.0]
    assert cutoff(f, [1.0, 0.8, 0.6]) == pytest.approx(
        math.exp(math.log(1.0) + (0.7071067811865476 - 0.8) / (0.6 - 0.8) * math.log(2.0)))
    assert cutoff(f, [1.0, 0.9, 0.8]) is None
    assert cutoff(f, [0.5, 0.4, 0.3]) == 0.5
    with pytest.raises(ValueError, match="increasing"):
        cutoff([1.0, 0.5], [0.9, 0.5])


def test_step_measures_of_known_responses():
    t = np.arange(0, 5.0, 0.001)
    tau = 0.2
    first = np.where(t >= 1.0, 2.0 * (1 - np.exp(-(t - 1.0) / tau)), 0.0)
    m = step_measures(t, first, 1.0, 0.0, 2.0, band=0.02)
    assert m.settling_time_s == pytest.approx(tau * math.log(50), abs=2e-3)
    assert m.overshoot_percent == 0.0
    assert m.rise_time_s == pytest.approx(tau * math.log(9), abs=2e-3)
    zeta, wn = 0.3, 10.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    x = t - 1.0
    second = np.where(x >= 0, 1 - np.exp(-zeta * wn * x) * (np.cos(wd * x) + zeta * wn / wd
                                                             * np.sin(wd * x)), 0.0)
    m = step_measures(t, second, 1.0, 0.0, 1.0)
    assert m.overshoot_percent == pytest.approx(100 * math.exp(-zeta * math.pi
                                                               / math.sqrt(1 - zeta ** 2)), rel=1e-3)
    never = step_measures(t, 0.5 * first, 1.0, 0.0, 2.0)
    assert never.settling_time_s is None


def test_no_controller_beats_the_bang_bang_bound():
    """At a frequency near the cut-off each law reaches at most the bound's amplitude."""
    plant = Model()
    A, f = math.radians(10.0), 1.2
    bound = bang_bang_point(plant, "position", A, f, seed=1)
    for law in ("fl", "smc"):
        p = controller_point(plant, ControllerSpec(law, "position"), A, f, seed=1)
        assert p.amplitude_ratio <= bound.amplitude_ratio * 1.01, law
        assert p.amplitude_ratio > 0.85 * bound.amplitude_ratio, law   # and gets close to it
    # the bound does not depend on the reference amplitude, its ratio does
    half = bang_bang_point(plant, "position", A / 2, f, seed=1)
    assert half.amplitude_ratio == pytest.approx(2 * bound.amplitude_ratio, rel=1e-9)


def test_robustness_cases_are_twenty_percent_off_one_at_a_time_and_together():
    true = Model()
    cases = robustness_cases(true, ("c", "R", "A_s"), 0.2, seeds=(0, 1))
    assert [c.label for c in cases][:3] == ["nominal", "c +20%", "c -20%"]
    assert len(cases) == 1 + 2 * 3 + 2
    assert cases[1].changes == {"c": pytest.approx(true["c"] * 1.2)}
    assert cases[4].changes == {"R": pytest.approx(true["R"] * 0.8)}
    for c in cases[-2:]:
        assert set(c.changes) == {"c", "R", "A_s"}
        for n, v in c.changes.items():
            assert v / true[n] in (pytest.approx(1.2), pytest.approx(0.8))
    assert robustness_cases(true, ("c",), seeds=(3,))[-1].changes == \
        robustness_cases(true, ("c",), seeds=(3,))[-1].changes          # seeded
    with pytest.raises(KeyError, match="bogus"):
        robustness_cases(true, ("bogus",))


def test_loop_timing_of_known_instants():
    period = 0.002
    t = np.arange(1000) * period
    t[500:] += 0.003                      # one late wake-up of 3 ms: a period of 5 ms
    t = np.delete(t, [700, 701])          # two periods missed: one interval of 6 ms
    r = loop_timing(t, period, cpu_s=0.5, wall_s=2.0)
    assert r["callbacks"] == 998
    assert r["missed_periods"] == round(0.005 / period) - 1 + 2
    assert r["period_error_ms"]["max"] == pytest.approx(4.0)
    assert r["period_error_ms"]["p50"] == pytest.approx(0.0, abs=1e-9)
    assert r["mean_rate_hz"] == pytest.approx(997 / (t[-1] - t[0]))
    assert r["cpu_share"] == 0.25
    assert r["rate_error_percent"] == pytest.approx(100 * (997 / (t[-1] - t[0]) * period - 1))
    assert meets_targets(r) == {   # 0.4 % slow: within 1 %, not 0.1 %
        "quiet": {"rate": False, "period_error_p99": True, "no_missed_period": False},
        "load": {"rate": True, "period_error_p99": True}}
    slow = loop_timing(np.arange(1000) * 0.00202, period)        # 1 % slow, 20 us late each
    assert slow["missed_periods"] == 0
    assert meets_targets(slow) == {
        "quiet": {"rate": False, "period_error_p99": True, "no_missed_period": True},
        "load": {"rate": True, "period_error_p99": True}}
    with pytest.raises(ValueError, match="increasing"):
        loop_timing([0.0, 0.002, 0.001], period)


def test_sample_use_and_command_latency_of_known_runs():
    """Periods without a new sample, samples no period used, and the latency over a run from
    the driver's drive reports (counts since start, figures per report)."""
    q = [0, 0, 5, 6, 6, 7, 10, 11, 3]            # none yet x2, a repeat, 2 skipped, a restart
    use = sample_use(q, safe=[True, True] + [False] * 7)
    assert use == {"periods": 7, "repeated": 1, "skipped": 2, "backwards": 1, "safe_periods": 2}
    first = {"commands_answering_a_sample": "100", "commands_over_1_ms": "7"}
    reports = [{"commands_answering_a_sample": str(100 + 500 * k),
                "commands_over_1_ms": str(7 + 2 * k), "command_latency_p50_ms": "0.300",
                "command_latency_p99_ms": f"{0.5 + 0.1 * k:.3f}",
                "command_latency_max_ms": f"{1.0 + k:.3f}"} for k in (1, 2, 3)]
    lat = command_latency(first, reports)
    assert lat["commands"] == 1500 and lat["over_limit"] == 6
    assert lat["p99_ms"] == pytest.approx(0.8) and lat["max_ms"] == pytest.approx(4.0)
    r = loop_timing(np.arange(100) * 0.002, 0.002)
    r["samples"], r["command_latency"] = use, lat
    met = meets_targets(r)["load"]
    assert met["latency_p99"] and not met["new_sample_every_period"] and not met["no_safe_state"]
    lat["over_limit"] = 16                       # 16 of 1500 over 1 ms: p99 over it
    assert not meets_targets(r)["quiet"]["latency_p99"]


def test_cli_bandwidth_writes_its_figures(tmp_path):
    out = tmp_path / "bw"
    assert experiment(["bandwidth", "--law", "smc", "--mode", "position", "--frequencies",
                       "1.0,1.4", "--refine", "1", "--out", str(out)]) == 0
    data = json.loads((out / "bandwidth.json").read_text())
    for key in ("cutoff_hz", "bound_cutoff_hz", "points", "bound_points", "fraction_of_bound"):
        assert key in data
    assert len(data["points"]) == 3 and 1.0 < data["cutoff_hz"] < 1.4
    assert all(p["amplitude_ratio"] <= p["bound_amplitude_ratio"] * 1.01 for p in data["points"])
    assert (out / "bandwidth.png").stat().st_size > 10000


def test_cli_step_writes_settling_time_and_overshoot(tmp_path):
    assert experiment(["step", "--law", "smc", "--duration", "2.5", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "step.json").read_text())
    assert 0.2 < data["settling_time_s"] < 2.0 and data["overshoot"] >= 0.0
    assert data["paper_settling_time_s"] == 0.6
    assert (tmp_path / "step.png").exists()


def test_cli_robustness_writes_its_table(tmp_path):
    assert experiment(["robustness", "--laws", "smc", "--parameters", "c", "--seeds", "1",
                       "--frequencies", "1.0,1.4", "--refine", "0", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert [c["label"] for c in data["cases"]] == ["nominal", "c +20%", "c -20%", "all, seed 0"]
    assert data["summary"]["smc"]["worst_rms_error_ratio"] >= \
        data["summary"]["smc"]["nominal_rms_error_ratio"]


@pytest.mark.parametrize("argv, message", [
    (["bandwidth", "--mode", "torque", "--rig", "rigs/default.yaml", "--out", "X"], "k_load"),
    (["bandwidth", "--amplitude", "-3", "--out", "X"], "--amplitude"),
    (["bandwidth", "--gain", "position.smc.lambda=-1", "--out", "X"], "position.smc.lambda"),
    (["bandwidth", "--gain", "lambda", "--out", "X"], "NAME=VALUE"),
    (["bandwidth", "--rig", "no/such/rig.yaml", "--out", "X"], "cannot read"),
    (["bandwidth", "--frequencies", "a,b", "--out", "X"], "--frequencies"),
    (["step", "--band", "2", "--out", "X"], "--band"),
    (["robustness", "--laws", "pid", "--out", "X"], "pid"),
])
def test_cli_bad_arguments_exit_2_naming_them(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path.parent)
    (tmp_path.parent / "rigs").mkdir(exist_ok=True)
    (tmp_path.parent / "rigs" / "default.yaml").write_text("k_load: 0.0\n")
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert experiment(argv) == 2
    assert message in capsys.readouterr().err
    assert not any((tmp_path / "X").glob("*.json")) if (tmp_path / "X").exists() else True
