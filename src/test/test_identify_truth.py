"""The diagnosis on records the suite did not make: the independent bench, judged by its truth.

Records come from the independent bench (test/independent_bench: its own plant
equations, effects, integrator, instruments and drive programs; it imports
nothing of sma_core, test/test_independent_bench.py checks so). The suite sees
only what a lab would give it, the spec's CSV and a nominal rig YAML, loaded as
a user's files; its true constants are off that file by a lab's tolerances
(``rig_error=1.0``: R, h, wire length and pre-strain each off by half to all of
3 %, 20 %, 1 %, 10 %, of random sign) and its catalogue effect, if any, is the
bench's own implementation at a realistic size. The whole catalogue is offered.
Each case asserts, against what the truth allows:

* the verdict: the hidden effect, or none on a clean record;
* the link: when the link tests name a link (beyond their 2 % resolution), it is
  the effect's own (a heat-balance effect is a heat-link finding), and a clean
  record fails none;
* the signature: present for the named effect;
* the held-out fit of the model the verdict leads to (the named candidate's refit,
  or the baseline on a clean record) within :data:`FLOOR_MARGIN` points of the
  bench's noise floor on every channel (the fit % of the true model's noiseless
  readings against the same record, which the bench computes);
* the rig constants, with the uncertainty of that model's fit
  (:meth:`~sma_core.identify.diagnose.Diagnosis.rig_findings`): none is "off"
  (each truth is within one tolerance of the file; a fit just outside it, by less
  than twice its standard deviation, is "at the edge"), and each the record
  measures comes back within :data:`RIG_CLOSE` tolerances of its truth.

Cost: a 30 s record and one diagnosis (12 candidates refitted on 2 workers) per
case: 16 and 15 s in the fresh-clone CI of 2026-12-25 (57 and 71 s on 2026-12-24,
beside a benchmark on the same 2 cores). The two cases are the situation of every
user (a nominal rig, clean or with the effect the paper left out); every
catalogue effect on the benchmark's first seed is a study (``./sma test -m
study``), and over several seeds the benchmark
test/bench/bench_confusion.py (its numbers in docs/identification.md).
"""

import pytest

from independent_bench import CASES as BENCH_CASES
from independent_bench import case_seed, make_record
from sma_core.effects import EFFECTS
from sma_core.identify.diagnose import BIC_VERDICT, MIN_GAIN
from sma_core.identify.ladder import climb
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.model import Model
from sma_core.record import load_record
from sma_core.rig import load_rig

pytestmark = pytest.mark.slow

DURATION = 30.0
#: Held-out fit within this many points of the noise floor (issue 16's bar).
FLOOR_MARGIN = 0.2
#: A rig constant the record measures (its standard deviation under half its tolerance)
#: comes back within this many tolerances of its truth.
RIG_CLOSE = 0.5

#: case -> (make_record arguments, the effect the verdict must name or None)
CASES = {
    "clean, rig off": (dict(seed=11, rig_error=1.0), None),
    "latent heat, rig off": (dict(seed=12, rig_error=1.0, effects=["latent_heat"]),
                             "latent_heat"),
}
#: The study (``./sma test -m study``): every case of test/bench/bench_confusion.py on its
#: first seed, the same records (40 s, rig off).
STUDY = {name: (dict(seed=case_seed(name, 1), rig_error=1.0, duration=40.0,
                     effects=[] if name == "clean" else [name]), None if name == "clean" else name)
         for name in BENCH_CASES}
#: Where the suite falls short on these records (case -> reason): not passed off as passing,
#: and a strict xfail fails once it is fixed. None since 2026-12-25 (the last three were rig
#: constants judged without their uncertainty).
SHORT: dict[str, str] = {}
_RUNS: dict = {}


def diagnose_record(br, max_steps=0):
    """The bench's files loaded as a user's, the ladder climbed on them from the rig file's
    model; the ladder and the rig findings of its last diagnosis's verdict."""
    rig = load_rig(br.rig)
    rec = load_record([str(br.csv)], rig=rig)
    data = Data(rec)
    with Pool(rec, workers=2) as pool:
        ladder = climb(data, Model(rig), max_steps=max_steps, pool=pool)
        said = ladder.rungs[-1].diagnosis.rig_findings(data, pool)
    return ladder, said


def run_case(name, tmp_path_factory):
    if name not in _RUNS:
        kw, expect = {**CASES, **STUDY}[name]
        br = make_record(tmp_path_factory.mktemp("truth"), **{"duration": DURATION, **kw})
        ladder, said = diagnose_record(br)
        _RUNS[name] = (br, ladder.rungs[-1].diagnosis, expect, said)
    return _RUNS[name]


def check(name, tmp_path_factory):
    br, dg, expect, said = run_case(name, tmp_path_factory)
    v, loc = dg.verdict, dg.localisation
    assert v["missing_effect"] == expect, v
    if expect is None:
        assert loc.faulty == [], loc.summary
        assert all(c.delta_bic > BIC_VERDICT or max(c.fit_gain.values()) < MIN_GAIN
                   for c in dg.candidates)
        fits = dg.comparison.fit_percent
    else:
        cand = dg.candidate(expect)
        link = EFFECTS[expect].signature.link
        if link != "sensor" and loc.faulty:
            # the link tests name a link only beyond their resolution; then it is the effect's
            assert link in loc.faulty, (link, loc.faulty, loc.summary)
        assert cand.signature["present"], cand.signature
        assert v["confidence"] == "high", v
        fits = cand.fit_percent
    for c, floor in br.noise_floor.items():
        assert fits[c] >= floor - FLOOR_MARGIN, (c, fits, br.noise_floor)
    assert [f["name"] for f in said if f["off"]] == [], said
    truth = br.truth["constants"]
    for f in said:
        if f["measured_by_record"]:
            assert abs(f["fitted"] - truth[f["name"]]) <= RIG_CLOSE * f["tolerance"], (f, truth)


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("name", list(CASES))
def test_the_diagnosis_finds_what_the_bench_holds(name, tmp_path_factory):
    check(name, tmp_path_factory)


@pytest.mark.study
@pytest.mark.timeout(1200)
@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=SHORT[n])) if n in SHORT else n
    for n in STUDY])
def test_the_diagnosis_finds_what_the_bench_holds_across_the_catalogue(name, tmp_path_factory):
    check(name, tmp_path_factory)


#: Two effects at once (the study): the bench's value -> the suite's parameter that carries it.
TWO = {"latent_heat": ("delta_H", "latent_heat.delta_H"),
       "coulomb_friction": ("kinetic", "coulomb_friction.torque")}


@pytest.mark.study
@pytest.mark.timeout(1800)
def test_two_effects_at_once_are_found_one_after_the_other(tmp_path):
    """Latent heat and Coulomb friction on one record (seed 33, 40 s, rig off): the ladder adds
    both, in either order, each rung lowering the BIC, and stops at a null; the last rung is
    at the noise floor, no rig constant off, each effect's size within 2 % of the bench's."""
    br = make_record(tmp_path, effects=list(TWO), seed=33, rig_error=1.0, duration=40.0)
    ladder, said = diagnose_record(br, max_steps=2)
    rungs = ladder.rungs
    assert sorted(r.added for r in rungs[1:]) == sorted(TWO), [r.added for r in rungs]
    assert all(b.bic < a.bic for a, b in zip(rungs, rungs[1:])), [r.bic for r in rungs]
    last = rungs[-1]
    assert last.diagnosis.verdict["missing_effect"] is None, last.diagnosis.verdict
    for c, floor in br.noise_floor.items():
        assert last.fit_percent[c] >= floor - FLOOR_MARGIN, (c, last.fit_percent, br.noise_floor)
    assert [f["name"] for f in said if f["off"]] == [], said
    for effect, (truth, name) in TWO.items():
        assert last.fit.model[name] == pytest.approx(br.truth["effects"][effect][truth], rel=0.02)
