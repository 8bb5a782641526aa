"""Beyond the catalogue, on records the suite did not make: the verdict, discovery, the experiment.

Records come from the independent bench (test/independent_bench: its own
plant equations, effects, integrator and instruments; it shares no code with
sma_core) with one effect on. The catalogue is withheld from the candidates
(``exclude``: every catalogue effect, so the diagnosis has nothing to name;
the benchmark test/bench/bench_discovery.py runs the whole catalogue minus the
hidden effect on a 150 s record). Then:

* the verdict is "not in the catalogue" and names the link group of the
  hidden effect;
* discovery finds a term of the hidden effect's physical form, and with it
  the held-out fit comes within :data:`FLOOR_MARGIN` points of the bench's
  noise floor (the true model's fit %) on the channels the effect acts on;
* a clean record gets no "not in the catalogue" verdict, discovery on it keeps
  no term, and an experiment is proposed only with its reason;
* the profile designed between two candidates that a short record at half the drive
  range does not tell apart (delta BIC within BIC_MARGIN), played on the simulated
  bench, separates them by more than BIC_MARGIN, the true one first. (On the
  independent bench this holds on some seeds only: test/bench/bench_design.py.)

Cost: the module's six tests took about 70 s on a quiet 2-core machine (2026-12-25: 10-24 s
per hidden effect, a 30 s bench record, one staged fit, the library's sensitivities,
one or two confirmation refits; the library's kernel compiles once per machine); at
load 18-24 (2026-12-18, a slower kernel) the Coulomb case and the design test passed
pytest's 600 s, hence the explicit 1500 s limits. The latent heat case is a study
(``./sma test -m study``): test_identify_discovery_cli's end-to-end run is that case on
another record of the bench, with the same checks (``COVERED``).
"""


import numpy as np
import pytest

from independent_bench import make_record
from sma_core.effects import EFFECTS
from sma_core.experiments.profile import play_profile
from sma_core.identify.design import design_between
from sma_core.identify.diagnose import BIC_MARGIN, BIC_VERDICT, diagnose
from sma_core.identify.discovery import discover
from sma_core.identify.excitation import random_steps
from sma_core.identify.fit import fit
from sma_core.identify.ladder import climb
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.identify.synthetic import simulated_record
from sma_core.identify.unexplained import beyond_catalogue
from sma_core.model import Model
from sma_core.record import load_record
from sma_core.rig import load_rig

pytestmark = pytest.mark.slow

DURATION = 30.0
#: The issue's bar: held-out fit within 0.2 points of the noise floor.
FLOOR_MARGIN = 0.2
#: hidden effect -> (link group word the verdict must name, words of the found term's form,
#: channels the effect acts on)
CASES = {
    "latent_heat": ("heat", ("latent heat",), ("T_a", "T_b")),
    "temperature_sensor_lag": ("heat", ("sensor lag",), ("T_a", "T_b")),
    "coulomb_friction": ("mechanics", ("Coulomb", "Stribeck"), ("theta",)),
    "stress_dependent_transformation": ("phase", ("Clausius-Clapeyron",), ("theta",)),
}
_RUNS: dict = {}


def run_case(name, tmp_path_factory):
    if name not in _RUNS:
        br = make_record(tmp_path_factory.mktemp(name), effects=[] if name == "clean" else [name],
                         seed=5, duration=DURATION)
        rig = load_rig(br.rig)
        rec = load_record([str(br.csv)], rig=rig)
        data = Data(rec)
        with Pool(rec, workers=2) as pool:
            ladder = climb(data, Model(rig), max_steps=0, pool=pool, exclude=list(EFFECTS))
            beyond = beyond_catalogue(data, ladder, pool=pool, design=name == "clean")
            extra = None
            if name == "clean":
                extra = discover(data, ladder.rungs[-1].fit, ["heat", "temperature"],
                                 ladder.scorer, pool=pool)
        _RUNS[name] = (br, data, ladder, beyond, extra)
    return _RUNS[name]


#: Cases whose claim a default test already makes on another record: latent heat is
#: test_identify_discovery_cli's end-to-end run (latent heat on, the whole catalogue withheld,
#: seed 6, 24 s), held there to the same verdict, form, floor and delta-BIC checks.
COVERED = {"latent_heat": "test_identify_discovery_cli::"
                          "test_diagnose_writes_discovery_and_experiment_that_the_suite_can_use"}


@pytest.mark.timeout(1500)
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.study) if n in COVERED else n
                                  for n in CASES])
def test_a_withheld_effect_is_not_in_the_catalogue_and_discovery_finds_its_form(
        name, tmp_path_factory):
    br, data, ladder, beyond, _ = run_case(name, tmp_path_factory)
    group, words, chans = CASES[name]
    v = beyond.verdict
    assert v["not_in_catalogue"], v
    assert group in v["links"], v
    d = beyond.discovery
    assert d is not None and d.survived, d.reason
    forms = " ".join(t.known_as or "" for t in d.terms)
    assert any(w in forms for w in words), (forms, [t.key for t in d.terms])
    for c in chans:
        assert d.fit_percent[c] >= br.noise_floor[c] - FLOOR_MARGIN, (c, d.fit_percent,
                                                                      br.noise_floor)
    assert d.delta_bic < -10
    src = d.source
    assert f"class {d.class_name}(Effect)" in src and "Parameter(" in src


@pytest.mark.timeout(1500)
def test_a_clean_record_gets_no_discovery_and_no_experiment_without_a_reason(tmp_path_factory):
    br, data, ladder, beyond, extra = run_case("clean", tmp_path_factory)
    assert not beyond.verdict["not_in_catalogue"], beyond.verdict
    assert beyond.discovery is None
    assert extra is not None and not extra.survived, extra.reason
    exp = beyond.experiment
    if exp is not None:
        assert exp["why"] and exp["kind"] == "parameter"
        assert exp["parameter"] in exp["why"]


def _weak_record(model, duration, seed):
    t = np.arange(int(duration * 500)) / 500.0
    u = 0.5 * random_steps(t, seed=seed, u_max=model["u_max"])
    return simulated_record(model, duration=duration, u=u, seed=seed)


def _separation(rec, names):
    data = Data(rec)
    with Pool(rec, workers=2) as pool:
        base = fit(data, Model(rec.rig), pool=pool)
        dg = diagnose(data, base, candidates=list(names), pool=pool)
    a, b = dg.candidate(names[0]), dg.candidate(names[1])
    return data, dg, a, b


@pytest.mark.timeout(1500)
def test_the_designed_profile_separates_two_candidates_the_first_record_did_not_tell_apart(
        tmp_path):
    """A first record too short and weak to tell the two best heat candidates apart: 5 s at half
    the drive range, the wires never reaching the band (A_s 70 degC), so neither candidate is
    worth its parameters and their delta BIC are within BIC_MARGIN of each other. The profile
    designed between them (16 s), played on the simulated bench, must separate them by more
    than BIC_MARGIN, the true one first and worth its parameters."""
    truth = Model(effects=["latent_heat"], parameters={"latent_heat.delta_H": 20e3, "A_s": 70.0,
                                                       "A_f": 130.0, "M_s": 100.0, "M_f": 35.0})
    names = ("latent_heat", "phase_dependent_resistance")
    first = _weak_record(truth, 5.0, seed=33)
    assert np.max(first["T_a"]) < truth["A_s"] and np.max(first["T_b"]) < truth["A_s"]
    data, dg, a, b = _separation(first, names)
    gap1 = abs(a.delta_bic - b.delta_bic)
    assert gap1 < BIC_MARGIN, (a.delta_bic, b.delta_bic)
    best, other = sorted((a, b), key=lambda c: c.delta_bic)
    from sma_core.identify.compare import compare
    with Pool(first, workers=2) as pool:
        d = design_between(data, best.model, other.model, [best.effect, other.effect],
                           compare(data, best.model), dg.scorer, duration=16.0, pool=pool)
    assert d.predicted > d.first_record + BIC_MARGIN, (d.predicted, d.first_record)
    assert np.max(np.abs(d.u)) <= truth["u_max"] and d.peak_temperature < 125.0
    path = tmp_path / "profile.csv"
    path.write_text(d.csv())
    from sma_core.experiments.profile import load_profile
    second = play_profile(truth, load_profile(path, u_max=truth["u_max"]), seed=34)
    _, _, a2, b2 = _separation(second, names)
    assert abs(a2.delta_bic - b2.delta_bic) > BIC_MARGIN, (a2.delta_bic, b2.delta_bic)
    winner = min((a2, b2), key=lambda c: c.delta_bic)
    assert winner.effect == "latent_heat" and winner.delta_bic < BIC_VERDICT, (a2.delta_bic,
                                                                              b2.delta_bic)
