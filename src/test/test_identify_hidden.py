"""The hidden-effect suite: records of the simulated bench with an effect the fitter is not told.

One record per candidate effect and a clean one (sma_core.identify.hidden:
each its own seed, its own magnitudes, a baseline moved away from the paper's
values where the fitter starts). The verdict must name the hidden effect (or
nothing, for the clean record) and adding it must raise the held-out fit; two
hidden effects must be found one after the other.
"""

import pytest

from sma_core.effects import EFFECTS
from sma_core.identify.diagnose import BIC_VERDICT, diagnose
from sma_core.identify.fit import fit
from sma_core.identify.hidden import EXPERIMENTS, hidden_record
from sma_core.identify.ladder import climb
from sma_core.identify.parallel import Pool
from sma_core.identify.problem import Data
from sma_core.model import Model

pytestmark = pytest.mark.slow
#: Each test below but the first diagnoses records of this suite's own kernel (one per effect):
#: a study, run on purpose (./sma test -m study: 22 min of the 36 the whole run took here). The
#: default run's evidence is on records the suite did not make (test_identify_truth,
#: test_identify_discovery: the independent bench).
study = pytest.mark.study

#: Seconds of record per experiment (the benchmarks use 150 s).
DURATION = 40.0
SINGLE = [n for n, e in EXPERIMENTS.items() if len(e.effects) == 1]
#: wire_slack never acts on this bench (see sma_core.identify.hidden and the test below): its
#: record is a clean one and the verdict must be null.
INACTIVE = {"wire_slack"}
NAMED = [n for n in SINGLE if n not in INACTIVE]
#: Where the suite falls short on these benches (measured 2026-12-25): a strict xfail fails once
#: fixed.
SHORT = {
    "stress_dependent_transformation": "named tension_saturation (low, delta BIC -17.9; the "
                                       "stress candidate 7.9 behind) since the branch turns "
                                       "with dT/dt (eq. 4): a 0.01 degC/MPa shift only moves "
                                       "the band, where stress-driven reversals of T - shift "
                                       "sigma used to flip the branch; the same at 0.03",
    "thermal_expansion": "null at 'medium': thermal_expansion gains +0.339 % without paying "
                         "for its parameters (delta BIC +2.2) since the rig constants are fitted "
                         "within their tolerances (acd4729, bisected 2026-12-25): the baseline "
                         "takes the mean elongation into the pre-strain (0.0200 -> 0.0193) and "
                         "the wire length (+0.44 %); with the rig file exact (tolerances 0) it "
                         "is named at 'high', delta BIC -46.8, theta +1.10 %",
}
#: The two-effect ladder's shortfall (measured 2026-12-25, also at cac6dbd): both effects are
#: added, then the third diagnosis names stress_dependent_transformation instead of a null.
TWO_SHORT = ("after latent_heat and coulomb_friction the third diagnosis names "
             "stress_dependent_transformation, not a null (also at cac6dbd)")

_CACHE: dict = {}


def diagnosis(name):
    if name not in _CACHE:
        rec = hidden_record(name, DURATION)
        data = Data(rec)
        with Pool(rec, workers=2) as pool:
            res = fit(data, Model(rig=rec.rig), pool=pool)
            _CACHE[name] = (data, res, diagnose(data, res, pool=pool))
    return _CACHE[name]


def test_every_candidate_has_a_hidden_experiment():
    assert set(SINGLE) == set(EFFECTS)
    seeds = [e.seed for e in EXPERIMENTS.values()]
    assert len(set(seeds)) == len(seeds)
    for name in SINGLE:
        params = EXPERIMENTS[name].effects[name]
        defaults = {p.name: p.default for p in EFFECTS[name].parameters}
        assert all(params[k] != defaults[k] for k in params), name


@study
def test_a_clean_record_is_given_no_effect():
    data, res, dg = diagnosis("clean")
    assert dg.verdict["missing_effect"] is None
    assert all(c.delta_bic > BIC_VERDICT for c in dg.candidates)
    assert min(dg.comparison.fit_percent.values()) > 99.0


@study
@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=SHORT[n])) if n in SHORT else n
    for n in NAMED])
def test_the_hidden_effect_is_named_and_adding_it_raises_the_held_out_fit(name):
    data, res, dg = diagnosis(name)
    assert dg.verdict["missing_effect"] == name, dg.verdict
    cand = dg.candidate(name)
    assert cand.rank == 1 and cand.delta_bic < BIC_VERDICT
    channels = [c for c in EFFECTS[name].signature.channels if c in cand.fit_gain]
    assert max(cand.fit_gain[c] for c in channels) > 0.05
    assert cand.mean_gain > 0


@study
@pytest.mark.parametrize("name", [n for n in NAMED if EFFECTS[n].signature.link != "sensor"])
def test_the_link_tests_point_at_the_hidden_effects_link(name):
    """Above the link tests' resolution (EXCESS_OK) the hidden effect's link is named; below
    it no link may be named at all (an error too small to place is never put in the wrong
    link)."""
    from sma_core.identify.localise import EXCESS_OK
    data, res, dg = diagnosis(name)
    loc = dg.localisation
    largest = max(link["excess_error"] for link in loc.links)
    if largest > 2 * EXCESS_OK:
        assert EFFECTS[name].signature.link in loc.faulty, loc.links
    else:
        assert loc.faulty == [] or EFFECTS[name].signature.link in loc.faulty, loc.links


@study
def test_wire_slack_never_acts_on_this_bench_and_is_not_claimed():
    from sma_core.identify.excitation import random_steps
    from sma_core.simulate import simulate, uniform_time
    exp = EXPERIMENTS["wire_slack"]
    with_slack = exp.model()
    without = with_slack.without_effects(["wire_slack"])
    t = uniform_time(DURATION, 500.0)
    u = random_steps(t, seed=exp.seed)
    a, b = simulate(with_slack, t, u), simulate(without, t, u)
    assert min(b["tension_a"].min(), b["tension_b"].min()) > 0.0
    assert abs(a["theta"] - b["theta"]).max() == 0.0
    data, res, dg = diagnosis("wire_slack")
    assert dg.verdict["missing_effect"] is None, dg.verdict


@study
@pytest.mark.xfail(strict=True, reason=TWO_SHORT)
def test_two_hidden_effects_are_found_one_after_the_other():
    exp = EXPERIMENTS["latent_heat+coulomb_friction"]
    rec = hidden_record(exp, DURATION)
    data = Data(rec)
    with Pool(rec, workers=2) as pool:
        ladder = climb(data, Model(rig=rec.rig), max_steps=2, pool=pool)
    added = [r.added for r in ladder.rungs[1:]]
    assert sorted(added) == sorted(exp.effects), added
    for lower, upper in zip(ladder.rungs, ladder.rungs[1:]):
        assert upper.bic < lower.bic
        assert sum(upper.fit_percent.values()) > sum(lower.fit_percent.values())
    assert ladder.rungs[-1].diagnosis.verdict["missing_effect"] is None
