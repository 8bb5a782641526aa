"""The fitter on records of the simulated bench whose parameters it is not told."""

import numpy as np
import pytest

from sma_core.identify.compare import compare
from sma_core.identify.fit import fit
from sma_core.identify.hidden import EXPERIMENTS, HiddenExperiment, hidden_record
from sma_core.identify.problem import Data
from sma_core.identify.rig_prior import findings
from sma_core.model import DEFAULT_FREE, Model
from sma_core.record import Record

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def clean():
    rec = hidden_record("clean", duration=40.0)
    data = Data(rec)
    return rec, data, fit(data, Model(rig=rec.rig))


def test_the_baseline_fit_recovers_the_bench_from_the_papers_values(clean):
    rec, data, res = clean
    truth = EXPERIMENTS["clean"].model()
    start = Model()
    for name in ("A_s", "A_f", "M_f", "C", "c"):
        assert abs(res.model[name] - truth[name]) < 0.1 * abs(start[name] - truth[name]), name
    assert res.model["A_s"] == pytest.approx(truth["A_s"], abs=0.5)
    assert res.model["A_f"] == pytest.approx(truth["A_f"], abs=1.0)
    assert res.model["C"] == pytest.approx(truth["C"], rel=0.01)
    assert res.model["c"] == pytest.approx(truth["c"], rel=0.02)
    fits = compare(data, res.model).fit_percent
    assert min(fits.values()) > 99.0


def test_stages_lower_the_cost_and_every_figure_is_held_out(clean):
    rec, data, res = clean
    assert [s["stage"] for s in res.stages] == ["thermal", "phase", "mechanics", "joint"]
    for s in res.stages:
        assert s["cost"] <= s["cost_start"] + 1e-12
    seg = data.describe_segments()["pieces"][0]
    assert seg["fit"][1] < seg["held_out"][0]


def test_the_inertia_is_flagged_as_not_identifiable(clean):
    _, _, res = clean
    assert not res.identifiable["J"]
    assert any(w.startswith("J =") for w in res.warnings)
    assert res.identifiable["A_s"] and res.identifiable["C"]
    assert res.std["A_s"] < 1.0


def test_the_fit_sees_the_fit_segment_only():
    rec = hidden_record("clean", duration=20.0)
    spoiled = {k: np.array(v) for k, v in rec.channels.items()}
    cut = int(0.8 * len(rec))
    spoiled["theta"][cut:] += 0.3
    spoiled["T_a"][cut:] += 20.0
    other = Record(rec.t, spoiled, sources=["spoiled"], rig=rec.rig)
    start = Model(rig=rec.rig)
    a = fit(Data(rec), start, ["C", "c"], staged=False)
    b = fit(Data(other), start, ["C", "c"], staged=False)
    assert a.model["C"] == b.model["C"] and a.model["c"] == b.model["c"]


def test_a_rig_constant_can_be_freed():
    exp = HiddenExperiment("resistance", {}, seed=31, rig={"R": 32.5})
    rec = hidden_record(exp, duration=30.0)
    start = Model()  # default rig: R = 30 ohm/m
    res = fit(Data(rec), start, list(DEFAULT_FREE) + ["R"])
    assert res.model["R"] == pytest.approx(32.5, rel=0.01)
    # 2.5 ohm/m is beyond R's tolerance (0.9 ohm/m): the prior yields to the record, which
    # names the constant off
    said = {f["name"]: f for f in findings(res.model, res.free, res.std)}
    assert said["R"]["off"] and said["R"]["deviation_in_tolerances"] > 2.0
    assert not said["h"]["off"]


def test_a_poor_start_does_not_decide(clean):
    rec, data, good = clean
    bad = Model(rig=rec.rig, parameters={"A_s": 110.0, "A_f": 200.0, "M_s": 60.0, "M_f": 5.0})
    res = fit(data, bad)
    assert res.model["A_s"] == pytest.approx(good.model["A_s"], abs=1.0)
    assert res.model["M_f"] == pytest.approx(good.model["M_f"], abs=1.0)


def test_the_fits_step_resolves_a_dry_frictions_pole(clean):
    """A friction's smoothed sign is a fast pole, (T_c + T_s) / v_c over the inertia: the fit's
    step shrinks to resolve it, and the angle at that step agrees with a 20 us reference where
    the 2 ms step of a frictionless model does not."""
    from sma_core.identify.problem import FIT_DT_MAX
    rec, data, _ = clean
    base = Model(rig=rec.rig)
    assert base.torque_slope() == 0.0 and data.dt_max(base) == pytest.approx(FIT_DT_MAX)
    sharp = Model(rig=rec.rig, effects=["coulomb_friction"]).with_parameters({
        "coulomb_friction.torque": 3e-3, "coulomb_friction.stiction": 1e-3,
        "coulomb_friction.stribeck_velocity": 0.05, "coulomb_friction.creep_velocity": 0.01})
    assert sharp.torque_slope() == pytest.approx(4e-3 / 0.01, rel=1e-3)   # N m s
    inertia = sharp["J"] + sharp["mass"] * sharp["beam_length"] ** 2
    step = data.dt_max(sharp)
    assert step == pytest.approx(2.5 * inertia / (sharp["c"] + sharp.torque_slope()))
    assert step < FIT_DT_MAX / 3
    piece = data.pieces[0]
    ref = data.simulate(sharp, piece, dt_max=2e-5)["theta"]
    err = {dt: float(np.max(np.abs(data.simulate(sharp, piece, dt_max=dt)["theta"] - ref)))
           for dt in (step, FIT_DT_MAX)}
    scale = float(np.ptp(ref))
    assert err[step] < 1e-3 * scale < err[FIT_DT_MAX], (err, scale)
