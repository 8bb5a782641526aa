"""The verdict rule and its confidence levels (sma_core.identify.diagnose._verdict), on
scored candidates made by hand: the rule a user reads in docs/identification.md, and
the null's levels re-chosen from the measured frequencies of the independent bench."""

from types import SimpleNamespace

from sma_core.identify.diagnose import BIC_VERDICT, MIN_GAIN, Candidate, _verdict


def cand(effect, delta_bic, gains, signature=False):
    return Candidate(effect=effect, model=None, start="null", fit_percent={},
                     fit_gain=dict(zip(("theta", "T_a", "T_b"), gains)), bic=0.0,
                     delta_bic=delta_bic, k=1, cost=0.0, signature={"present": signature},
                     evidence="")


def loc(*faulty):
    """What the verdict reads of the link tests: the links that fail."""
    return SimpleNamespace(faulty=list(faulty))


def test_a_null_is_high_below_the_gain_floor_whatever_its_delta_bic():
    """At the noise floor ΔBIC says little: -305 for a 0.004 % gain on a clean record."""
    v = _verdict([cand("stress_dependent_transformation", -305.1, (0.004, 0.0, 0.001))], loc())
    assert v["missing_effect"] is None and v["confidence"] == "high", v
    assert _verdict([cand("wire_slack", 0.0, (0.0, 0.0, 0.0))])["confidence"] == "high"


def test_a_null_whose_best_clears_the_gain_floor_without_paying_is_medium():
    v = _verdict([cand("stress_dependent_transformation", -3.3, (0.47, 0.0, 0.0))], loc())
    assert v["missing_effect"] is None and v["confidence"] == "medium", v
    assert 0.47 >= MIN_GAIN > 0.0 and -3.3 > BIC_VERDICT


def test_a_null_is_medium_when_any_candidate_clears_the_gain_floor_not_only_the_best():
    """Independent bench, stress_dependent_transformation seed 3001 (2026-12-25): the effect
    gained 0.49 % on theta at delta BIC +2.2 and ranked third, behind wire_slack (0.0, no
    gain); read from the best alone the null was "high"."""
    cands = [cand("wire_slack", 0.0, (0.0, 0.0, 0.0)),
             cand("tension_saturation", 0.25, (0.03, 0.0, 0.0)),
             cand("stress_dependent_transformation", 2.2, (0.49, 0.0, 0.0))]
    v = _verdict(cands, loc())
    assert v["missing_effect"] is None and v["confidence"] == "medium", v
    assert "stress_dependent_transformation gains +0.490 %" in v["reason"], v
    assert _verdict(cands[:2], loc())["confidence"] == "high"


def test_a_null_with_a_failing_link_is_low_and_says_so():
    v = _verdict([cand("wire_slack", 0.0, (0.0, 0.0, 0.0))], loc("phase", "mechanics"))
    assert v["confidence"] == "low" and "phase/mechanics links fail" in v["reason"], v


def test_a_named_verdict_needs_both_scores_and_its_level_counts_signature_and_margin():
    best, runner = cand("latent_heat", -40.0, (0.1, 0.4, 0.5), signature=True), \
        cand("tablet_dynamics", -20.0, (0.0, 0.2, 0.2))
    v = _verdict([best, runner], loc("heat"))
    assert v["missing_effect"] == "latent_heat" and v["confidence"] == "high", v
    assert v["margin"] == 20.0 and v["indistinguishable_from"] == []
    close = cand("tablet_dynamics", -35.0, (0.0, 0.2, 0.2))
    v = _verdict([best, close], loc("heat"))
    assert v["confidence"] == "medium" and v["indistinguishable_from"] == ["tablet_dynamics"]
    nosig = cand("latent_heat", -40.0, (0.1, 0.4, 0.5))
    assert _verdict([nosig, close], loc("heat"))["confidence"] == "low"
    weak = cand("latent_heat", -40.0, (0.01, 0.02, 0.04), signature=True)   # under 0.05 %
    assert _verdict([weak], loc())["missing_effect"] is None
    assert _verdict([best], loc("heat"))["margin"] is None           # no runner-up


def test_a_rival_that_gains_more_held_out_fit_lowers_the_confidence_a_level():
    """Out of sample (docs/identification.md): sensor_offset seed 10005 was named
    stress_dependent_transformation at "high" (delta BIC -241.6, runner-up 11.3 behind,
    signature present) while sensor_offset itself, worth its parameters at -229.4, gained
    5.68 % of held-out fit against the verdict's 0.31 %. The scores disagree: "medium"."""
    best = cand("stress_dependent_transformation", -241.6, (0.31, 0.0, 0.0), signature=True)
    runner = cand("thermal_expansion", -230.3, (0.61, 0.0, 0.0))
    rival = cand("sensor_offset", -229.4, (5.68, 0.0, 0.0), signature=True)
    v = _verdict([best, runner, rival], loc("phase", "tension", "mechanics"))
    assert v["missing_effect"] == "stress_dependent_transformation"
    assert v["confidence"] == "medium" and "sensor_offset" in v["reason"], v
    # rivals that gain less, or are not worth their parameters, change nothing
    smaller = cand("thermal_expansion", -230.3, (0.1, 0.0, 0.0))
    unpaid = cand("sensor_offset", -5.0, (5.68, 0.0, 0.0))
    assert _verdict([best, smaller, unpaid], loc("phase"))["confidence"] == "high"


def test_the_signature_shape_is_the_share_of_the_error_beyond_the_noise_taken_away():
    """A constant angle offset is an error everywhere: no regime concentrates it (the
    regime part of the signature cannot see it), and yet the candidate that reads it takes
    away all of the error beyond the noise; one that reads a fifth of it takes away
    1 - 0.8^2 = 36 %, under SHAPE_SHARE: its correction does not have the error's shape, and
    the regimes do not decide for it (its channel has an error beyond the noise)."""
    import numpy as np

    from sma_core.effects import resolve_effect
    from sma_core.identify.compare import compare
    from sma_core.identify.diagnose import SHAPE_SHARE, signature_check
    from sma_core.identify.localise import EXCESS_OK, excess_by_channel, where_it_fails
    from sma_core.identify.problem import Data
    from sma_core.identify.synthetic import simulated_record
    from sma_core.model import Model
    from sma_core.rig import Rig

    offset = 0.01  # rad, ten times the potentiometer's noise
    effect = resolve_effect("sensor_offset")
    true = Model(Rig()).with_effects([effect]).with_parameters({"sensor_offset.theta_offset": offset})
    data = Data(simulated_record(true, duration=10.0, seed=4))
    base = Model(Rig())
    control = compare(data, base)
    loc = where_it_fails(data, base, control)
    ex = excess_by_channel(control)
    assert ex["theta"] > 10 * EXCESS_OK and ex["T_a"] < EXCESS_OK / 2, ex
    conc = [loc.concentration("theta", r) for r in effect.signature.regimes]
    assert max(c for c in conc if np.isfinite(c)) <= 1.0, conc

    def check(fraction):
        m = base.with_effects([effect]).with_parameters(
            {"sensor_offset.theta_offset": fraction * offset})
        return signature_check(effect, loc, control, compare(data, m))

    whole, fifth = check(1.0), check(0.2)
    assert whole["excess_explained"]["theta"] > 0.99 and whole["present"], whole
    assert whole["gain_concentration"] <= 1.0, whole  # present by its shape alone
    assert abs(fifth["excess_explained"]["theta"] - 0.36) < 0.02, fifth
    assert fifth["shape"] < SHAPE_SHARE and not fifth["present"], fifth
    assert "T_a" not in whole["excess_explained"]  # not an error of its channels to take away
