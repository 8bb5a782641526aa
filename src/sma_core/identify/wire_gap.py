"""Wire tests: what the catalogue leaves unexplained, and where it lives.

After the wire-test ladder (:func:`sma_core.identify.wire_test.diagnose_wire`)
stops with a cross-validated strain fit below :data:`GOOD_FIT`, two questions
tell a missing stress dependence from a missing shape of the transformation:

* **the per-file ceiling**: the final model fitted to each file *alone* (its
  own band, transformation strain and compliance, in-sample). No term that
  only changes how the law varies *with stress* can do better than this on
  that file; if the ceiling itself is far below 100 %, the error lives in the
  shape of the strain-temperature curve at one stress;
* **where along the curve**: the share of the cross-validated error in the
  transformation band of the branch (heating between the fitted ``A_s`` and
  ``A_f``, cooling between ``M_f`` and ``M_s``, at the file's stress) and in
  the tails outside it.
"""

from __future__ import annotations

import math

import numpy as np

from ..effects.base import phase_offset
from ..record import WireExperiment
from .compare import fit_percent

#: A cross-validated strain fit at or above this needs no explanation, %.
GOOD_FIT = 97.0


def _band_offset(model, stress_mpa: float) -> float:
    return -sum(phase_offset(e, model.effect_vector(e), stress_mpa * 1e6) for e in model.effects)


def wire_gap(exp: WireExperiment, final, effects) -> dict:
    """The "not in the catalogue" verdict of a wire experiment and where its error lives.

    ``final``: the last rung's :class:`~sma_core.identify.wire_test.WireFit`;
    ``effects``: its effects."""
    from .wire_test import fit_wire
    cv = final.fit_percent
    if cv >= GOOD_FIT:
        return {"not_in_catalogue": False,
                "reason": f"the cross-validated strain fit is {cv:.2f} % (>= {GOOD_FIT:g} %)"}
    ceilings = {}
    for w in exp:
        one = fit_wire(WireExperiment((w,)), effects, start={k: final.model.values[k] for k in
                                                              ("A_s", "A_f", "M_s", "M_f")},
                       cross_validate=False)
        ceilings[w.source] = one.fit_percent
    v = final.model.values
    inside, total = 0.0, 0.0
    for w, p in zip(exp, final.predictions):
        e = w.strain - p
        top = int(np.argmax(w.T))
        heating = np.arange(len(w)) <= top
        off = _band_offset(final.model, w.nominal_stress)
        T = w.T - off
        band = np.where(heating, (T > v["A_s"]) & (T < v["A_f"]), (T > v["M_f"]) & (T < v["M_s"]))
        inside += float(e[band] @ e[band])
        total += float(e @ e)
    share_in = inside / total if total > 0 else math.nan
    best = max(ceilings.values())
    text = (f"the cross-validated strain fit stops at {cv:.2f} % with no applicable catalogue "
            f"candidate left. Fitted to each file alone (its own band, transformation strain and "
            f"compliance), the same law reaches only {min(ceilings.values()):.2f}-{best:.2f} %: "
            f"no term that changes how the law varies with stress can pass that, so most of "
            f"the {100 - cv:.1f} % is in the shape of each strain-temperature curve at its own "
            f"stress: {share_in:.0%} of the cross-validated error lies inside the fitted bands "
            f"and {1 - share_in:.0%} outside them (the strain keeps changing through the "
            "martensite below A_s and through the austenite above A_f, on both branches); the "
            "sigmoid of eq. 4 does not have the shape of this wire's transformation, which no "
            "stress dependence in the catalogue or the library can change")
    return {"not_in_catalogue": True, "link": "phase", "fit_percent": {"strain": cv},
            "per_file_ceiling": ceilings, "share_of_error_in_band": share_in,
            "share_of_error_in_tails": 1 - share_in if math.isfinite(share_in) else None,
            "reason": text,
            "discovery": ("the discovery's term library acts on the actuator's hooks; no "
                          "wire-test term was tried")}


def wire_discovery(exp: WireExperiment, final, n_eff: float, bic_final: float,
                   workdir, progress=None) -> tuple[dict, str | None]:
    """The discovery library's terms that act through a wire-test hook, each added to the
    final model: fitted to every file (in-sample) first, the best then cross-validated by file
    and scored with the ladder's BIC. Returns the report's ``discovery`` section and the
    source of the surviving effect (None when no term survives)."""
    from pathlib import Path

    from ..effects import resolve_effect
    from .diagnose import BIC_VERDICT, MIN_GAIN
    from .discovery import _names
    from .terms import LIBRARY, effect_source
    from .wire_test import WIRE_HOOKS, _bic, fit_wire
    say = progress or (lambda _m: None)
    have = [e.name for e in final.model.effects]
    # a strain a xi is the transformation strain eps_L of eq. W1 again: not a new term here
    terms = [t for t in LIBRARY if t.hook in WIRE_HOOKS and t.key != "elongation_phase"
             and not (t.key == "phase_stress_shift" and "stress_dependent_transformation" in have)]
    rows = []
    for t in terms:
        cls, name = _names([t])
        src = effect_source(cls, name, [t], [t.probe], exact=True,
                            header="a wire-test term of the discovery library")
        path = Path(workdir) / f"{name}.py"
        path.write_text(src)
        f = fit_wire(exp, list(final.model.effects) + [resolve_effect(f"{path}:{cls}")],
                     cross_validate=False)
        inside = fit_percent(np.concatenate([w.strain for w in exp]), np.concatenate(f.predictions))
        rows.append({"term": t.form, "key": t.key, "in_sample_fit_percent": inside,
                     "_fit": f, "_term": t, "_names": (cls, name)})
        say(f"  wire-test term {t.key}: in-sample strain fit {inside:.2f} %")
    base_in = fit_percent(np.concatenate([w.strain for w in exp]),
                          np.concatenate(getattr(final, "in_sample", final.predictions)))
    best = max(rows, key=lambda r: r["in_sample_fit_percent"])
    t = best["_term"]
    cls, name = best["_names"]
    f0 = best["_fit"]
    key = f"{name}.{t.key}"
    cv = fit_wire(exp, list(final.model.effects) + list(f0.model.effects[-1:]),
                  start={k: f0.model.values[k] for k in ("A_s", "A_f", "M_s", "M_f")})
    d_bic = _bic(exp, cv, n_eff) - bic_final
    gain = cv.fit_percent - final.fit_percent
    ok = d_bic < BIC_VERDICT and gain >= MIN_GAIN
    coef = cv.model.values.get(key)
    say(f"  wire-test term {t.key}: cross-validated strain fit {cv.fit_percent:.2f} %, delta BIC "
        f"{d_bic:+.1f}" + (" (survives)" if ok else " (does not survive)"))
    section = {
        "link": "phase", "test": "isobaric strain, leave-one-file-out cross-validation",
        "terms": [{"term": t.form, "key": t.key, "hook": t.hook, "coefficient": coef,
                   "std": cv.std.get(key), "unit": t.unit, "link": t.link,
                   "known_as": t.known_as}],
        "survived": ok, "fit_percent": {"strain": cv.fit_percent},
        "baseline_fit_percent": {"strain": final.fit_percent}, "delta_bic": d_bic,
        "physical_form": t.known_as or "no known physical form in the library matches it",
        "effect_file": "discovered.py" if ok else None,
        "effect_spec": f"discovered.py:{cls}" if ok else None,
        "effect_name": name if ok else None,
        "library": [{"term": r["term"], "key": r["key"],
                     "in_sample_fit_percent": r["in_sample_fit_percent"]} for r in rows],
        "baseline_in_sample_fit_percent": base_in,
        "reason": (f"{t.form} {'survives' if ok else 'is the best library term but does not '}"
                   f"{'' if ok else 'survive'}: cross-validated strain fit "
                   f"{final.fit_percent:.2f} % -> {cv.fit_percent:.2f} %, delta BIC {d_bic:+.1f}"
                   + ("" if ok else f" (a term needs < {BIC_VERDICT:g} and a gain of "
                                    f"{MIN_GAIN:g} %)"))}
    src = effect_source(cls, name, [t], [coef], stds=[cv.std.get(key)], exact=True,
                        header="found by term discovery on the wire tests") if ok else None
    return section, src


__all__ = ["GOOD_FIT", "wire_discovery", "wire_gap"]
