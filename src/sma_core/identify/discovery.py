"""Term discovery at the failing link: which term, of a library of physical forms, is missing.

When the ladder's best model still fails a link and no catalogue candidate is
worth its parameters (:mod:`sma_core.identify.unexplained`), the missing term
is looked for in the library of :mod:`sma_core.identify.terms`, in three steps:

1. **Sensitivities.** Every library term of the failing link is one effect
   hook with one coefficient ``a`` (0: the baseline). All of them live in one
   compiled effect (:func:`library_effect`), so the column of term ``j`` is one
   simulation: ``F_j = (r(a_j = probe_j) - r(0)) / probe_j``, with ``r`` the
   scaled fit-segment residual of the link's own test (free-run wire
   temperatures and angle for a thermal failure; the angle **driven by the
   measured temperatures** for a phase, tension or mechanics failure, as the
   link tests of :mod:`sma_core.identify.localise`). The baseline's own free
   parameters get columns too (the fit's Jacobian), and every term column and
   the residual are projected onto their orthogonal complement: a term that only
   does what a re-adjusted baseline parameter does explains nothing.
2. **Sparse regression.** ``min ||P r0 + P F a||`` with few nonzero ``a``:
   sequentially thresholded least squares (pysindy's ``STLSQ``, Brunton,
   Proctor & Kutz 2016) on unit-norm columns, over a path of thresholds; each
   support found is scored by its linearised BIC
   ``n_eff ln(RSS_S / RSS_0) + |S| ln(n_eff)`` (``n_eff = n / tau``, the
   residual's effective sample count, :mod:`sma_core.identify.statistics`);
   at most :data:`MAX_TERMS` terms.
3. **Confirmation inside the full model.** The best supports are written as an
   effect file (:func:`sma_core.identify.terms.effect_source`), loaded as a
   user's ``file.py:Class`` would be, added to the best model and refitted by
   the staged free-run fit (:func:`sma_core.identify.fit.fit`). It is scored as
   a catalogue candidate is: held-out fit % and ``delta BIC`` with the ladder's
   scorer (the same effective sample counts), and it **survives** only when
   ``delta BIC < BIC_VERDICT`` and it raises the held-out fit by
   ``MIN_GAIN`` on some channel (:mod:`sma_core.identify.diagnose`).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..effects import Effect, resolve_effect
from ..model import Model
from .compare import Comparison, compare
from .diagnose import BIC_MARGIN, BIC_VERDICT, MIN_GAIN
from .fit import FitResult, _Objective, fit, phase_anchor
from .parallel import Pool, model_spec, worker_data, worker_model
from .problem import Data
from .scoring import Scorer
from .statistics import integrated_time
from .terms import (
    DOWNSTREAM_LINKS,
    LIBRARY,
    THERMAL_LINKS,
    Term,
    effect_source,
    library_source,
    source_digest,
    terms_for,
)
from .transform import Transform

#: Most terms a discovered effect holds.
MAX_TERMS = 3
#: Thresholds of the STLSQ path, on unit-norm columns and a unit-norm target.
THRESHOLDS = (0.6, 0.4, 0.25, 0.15, 0.1, 0.05, 0.02)
#: Ridge weight of STLSQ (unit-norm columns).
RIDGE = 1e-6
#: A linearised support must be at least this much better than the baseline (linear BIC).
LINEAR_BIC = -10.0
#: Supports confirmed by a full refit (the best of each link, by linear BIC); after one
#: survives, a non-phase support BIC_MARGIN or more behind it (linearised) is skipped.
CONFIRMATIONS = 2
#: Singular values of the baseline's columns below this share of the largest are ignored.
RANK_TOL = 1e-6
#: Residual evaluations per stage of the confirmation refit.
CONFIRM_NFEV = 40

Progress = Callable[[str], None]


def library_path(terms: Sequence[Term] = LIBRARY) -> Path:
    """The library effect's source, written once per machine beside the compiled kernels (the
    same text gives the same path, so numba's disk cache compiles it once)."""
    from ..simulate import _cache_dir
    src = library_source(terms)
    directory = _cache_dir() / "discovery"
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"term_library_{source_digest(src)}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(src)
        tmp.replace(path)
    return path


def library_effect(terms: Sequence[Term] = LIBRARY) -> Effect:
    """Every library term in one effect, all coefficients 0 (the sensitivity kernel)."""
    return resolve_effect(f"{library_path(terms)}:TermLibrary")


def _residual_task(spec, channels, forced):
    return worker_data().residuals(worker_model(spec), channels, forced=forced)


def _residuals(data: Data, models: Sequence[Model], channels, forced, pool: Pool | None):
    specs = [model_spec(m) for m in models]
    if pool is not None and pool.parallel and all(s is not None for s in specs):
        return pool.map(_residual_task, [(s, tuple(channels), forced) for s in specs])
    return [data.residuals(m, channels, forced=forced) for m in models]


def link_test(data: Data, groups: Sequence[str]) -> tuple[tuple[str, ...], bool, str]:
    """Channels and forcing of the residual that tests the failing link ``groups``."""
    mech = tuple(c for c in data.channels if c in ("theta", "torque"))
    if set(groups) & set(DOWNSTREAM_LINKS) and not set(groups) & set(THERMAL_LINKS):
        if data.has_temperatures and mech:
            return mech, True, ("the angle driven by the measured temperatures (fit segment): "
                                "the phase, tension and mechanics links alone")
        return mech or data.channels, False, "the free-run angle (fit segment)"
    return data.channels, False, "every channel, free-run from the currents (fit segment)"


@dataclasses.dataclass
class Support:
    """A set of terms the sparse regression keeps, with its linearised scores."""

    terms: list[Term]
    coefficients: list[float]
    linear_bic: float
    explained: float
    threshold: float

    def to_dict(self) -> dict:
        return {"terms": [t.key for t in self.terms], "coefficients": self.coefficients,
                "linear_delta_bic": self.linear_bic, "explained_share": self.explained,
                "threshold": self.threshold}


def sparse_supports(r0: np.ndarray, F: np.ndarray, B: np.ndarray | None, terms: Sequence[Term],
                    n_eff: float, thresholds: Sequence[float] = THRESHOLDS,
                    max_terms: int = MAX_TERMS) -> tuple[list[Support], list[dict]]:
    """STLSQ over a threshold path on the projected, normalised problem (module docstring).

    Returns the distinct supports (best linear BIC first) and one row per term
    (its column's norm and its coefficient alone)."""
    from pysindy.optimizers import STLSQ
    y = -np.asarray(r0, dtype=float)
    X = np.asarray(F, dtype=float)
    if B is not None and B.size:
        U, S, _ = np.linalg.svd(B, full_matrices=False)
        Q = U[:, S > RANK_TOL * S[0]] if S.size and S[0] > 0 else U[:, :0]
        y = y - Q @ (Q.T @ y)
        X = X - Q @ (Q.T @ X)
    norms = np.linalg.norm(X, axis=0)
    ny = float(np.linalg.norm(y))
    rss0 = ny ** 2
    usable = norms > 1e-9 * max(float(norms.max(initial=0.0)), 1e-300)
    rows = []
    for j, t in enumerate(terms):
        if not usable[j]:
            rows.append({"term": t.key, "form": t.form, "column_norm": 0.0, "alone": None,
                         "alone_explained": 0.0})
            continue
        c = float(X[:, j] @ y) / norms[j] ** 2
        res = y - c * X[:, j]
        rows.append({"term": t.key, "form": t.form, "column_norm": float(norms[j]),
                     "alone": c, "alone_explained": 1.0 - float(res @ res) / rss0 if rss0 else 0.0})
    if ny == 0.0 or not usable.any():
        return [], rows
    idx = np.flatnonzero(usable)
    Xn = X[:, idx] / norms[idx]
    yn = y / ny
    found: dict[tuple[int, ...], Support] = {}
    for thr in thresholds:
        opt = STLSQ(threshold=thr, alpha=RIDGE, max_iter=50, normalize_columns=False)
        opt.fit(Xn, yn)
        coef = np.ravel(opt.coef_)
        sup = tuple(int(idx[k]) for k in np.flatnonzero(coef))
        if not sup or len(sup) > max_terms or sup in found:
            continue
        A = X[:, list(sup)]
        c, *_ = np.linalg.lstsq(A, y, rcond=None)
        res = y - A @ c
        rss = float(res @ res)
        lin = n_eff * math.log(max(rss, 1e-300) / rss0) + len(sup) * math.log(max(n_eff, 2.0))
        found[sup] = Support([terms[j] for j in sup], [float(v) for v in c], lin,
                             1.0 - rss / rss0, thr)
    # each single term too: STLSQ may keep a pair where one term alone does it
    for j in idx:
        if (int(j),) in found:
            continue
        c = rows[j]["alone"]
        res = y - c * X[:, j]
        rss = float(res @ res)
        lin = n_eff * math.log(max(rss, 1e-300) / rss0) + math.log(max(n_eff, 2.0))
        found[(int(j),)] = Support([terms[j]], [float(c)], lin, 1.0 - rss / rss0, math.nan)
    return sorted(found.values(), key=lambda s: s.linear_bic), rows


@dataclasses.dataclass
class Discovery:
    """What discovery found (see the module docstring); ``survived`` False: no term survives."""

    link: str
    groups: tuple[str, ...]
    test: str
    terms: list[Term]
    coefficients: list[float]
    stds: list[float | None]
    survived: bool
    reason: str
    fit_percent: dict[str, float]
    baseline_fit_percent: dict[str, float]
    delta_bic: float | None
    class_name: str | None
    effect_name: str | None
    source: str | None
    library: list[dict]
    supports: list[dict]
    confirmations: list[dict]
    seconds: float
    model: Model | None = None
    fit: FitResult | None = None
    comparison: Comparison | None = None
    #: the fitted shape parameters of the terms' exact forms (written name -> value)
    shape: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_dict(self, effect_file: str | None) -> dict:
        terms = []
        for t, c, s in zip(self.terms, self.coefficients, self.stds):
            terms.append({"term": t.form, "key": t.key, "hook": t.hook, "expression": t.expr,
                          "exact_expression": t.expression(exact=True),
                          "coefficient": c, "std": s, "unit": t.unit, "link": t.link,
                          "known_as": t.known_as,
                          "shape": {q.name: {"value": self.shape.get(q.name), "unit": q.unit}
                                    for q in t.shape_parameters(exact=True)}})
        known = [t.known_as for t in self.terms if t.known_as]
        return {"link": self.link, "links_tested": list(self.groups), "test": self.test,
                "terms": terms, "survived": self.survived, "reason": self.reason,
                "physical_form": (known[0] if known else
                                  "no known physical form in the library matches it")
                if self.terms else None,
                "fit_percent": dict(self.fit_percent),
                "baseline_fit_percent": dict(self.baseline_fit_percent),
                "delta_bic": self.delta_bic,
                "effect_file": effect_file if self.survived else None,
                "effect_spec": (f"{effect_file}:{self.class_name}"
                                if self.survived and effect_file else None),
                "effect_name": self.effect_name if self.survived else None,
                "library": self.library, "supports": self.supports,
                "confirmations": self.confirmations, "seconds": self.seconds}


def _to_confirm(supports: Sequence[Support], confirmations: int) -> list[Support]:
    """The supports worth a refit: the best (by linearised BIC) of each link, best first.

    One per link, because a linearisation at the fitted baseline ranks the links unfairly:
    the baseline's band has bent to mimic a phase-law effect (a stress-dependent band looks
    like a wide one), so a phase term's sensitivity at 0 explains less than the term does once
    the band is refitted with it, and a dry friction's sticking is far from linear."""
    out, links = [], set()
    for s in supports:
        if s.linear_bic >= LINEAR_BIC:
            continue
        link = s.terms[0].link
        if link in links:
            continue
        links.add(link)
        out.append(s)
    phase = [s for s in out if s.terms[0].link == "phase"]
    keep = out[:confirmations]
    if phase and phase[0] not in keep and keep:
        keep[-1] = phase[0]
    return keep


def _start(data: Data, base: Model, effect: Effect) -> Model:
    """The model the confirmation refit starts from: ``base`` plus ``effect`` at the regression's
    coefficients; an effect that moves the phase temperature starts with the band moved back by
    the same amount at the record's working stress (as a catalogue candidate starts,
    :func:`sma_core.identify.diagnose._starts`), so that it starts where the baseline is."""
    from .diagnose import _starts
    if "phase_temperature" not in type(effect).hooks():
        return base.with_effects([effect])
    starts = _starts(effect, base, data.working_stress(base))
    return base.with_effects([effect]).with_parameters(starts[-1][1])


def _names(terms: Sequence[Term]) -> tuple[str, str]:
    key = terms[0].key
    camel = "".join(w.capitalize() for w in re.split(r"[_\W]+", key) if w)
    return f"Discovered{camel}", f"discovered_{key}"


def discover(data: Data, best: FitResult, groups: Sequence[str], scorer: Scorer, *,
             pool: Pool | None = None, progress: Progress | None = None,
             workdir: str | Path | None = None, record: str = "the record",
             max_terms: int = MAX_TERMS, confirmations: int = CONFIRMATIONS) -> Discovery:
    """Find the missing term at the failing link ``groups`` (link names) of ``best``.

    ``scorer``: the ladder's scorer (its effective sample counts make the
    confirmation's delta BIC comparable with the catalogue candidates');
    ``workdir``: where the candidate effect files are written while they are
    refitted (default: a temporary directory).
    """
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    groups = tuple(groups)
    terms = terms_for(groups)
    channels, forced, test = link_test(data, groups)
    base = best.model
    base_comp = compare(data, base)
    k0 = len(best.free)
    bic0 = scorer.bic(base_comp, k0)
    lib = library_effect(terms)
    with_lib = base.with_effects([lib])
    say(f"discovery: {len(terms)} library term(s) for the {'/'.join(groups)} link(s), "
        f"residual of {test}")
    probes = [with_lib.with_parameters({f"term_library.{t.key}": t.probe}) for t in terms]
    outs = _residuals(data, [with_lib] + probes, channels, forced, pool)
    r0 = outs[0]
    F = np.column_stack([(r - r0) / t.probe for r, t in zip(outs[1:], terms)])
    # the baseline's own parameters: columns projected out (a term must do what they cannot)
    free = tuple(n for n in best.free if best.identifiable.get(n, True))
    B = None
    if free:
        tf = Transform(base, free, phase_anchor(data, base))
        obj = _Objective(data, tf, channels, forced, pool)
        B = obj.jac(tf.coordinates())
    n_eff = r0.size / integrated_time(r0)
    supports, rows = sparse_supports(r0, F, B, terms, n_eff, max_terms=max_terms)
    for row in rows:
        row["known_as"] = next(t.known_as for t in terms if t.key == row["term"])
    say("discovery: linearised supports " + "; ".join(
        f"{'+'.join(t.key for t in s.terms)} (lin. dBIC {s.linear_bic:+.1f}, "
        f"{s.explained:.0%} explained)" for s in supports[:3]))
    base_fit = base_comp.fit_percent
    tries = _to_confirm(supports, confirmations)
    result = Discovery(link="/".join(groups), groups=groups, test=test, terms=[], coefficients=[],
                       stds=[], survived=False, reason="", fit_percent={},
                       baseline_fit_percent=base_fit, delta_bic=None, class_name=None,
                       effect_name=None, source=None, library=rows,
                       supports=[s.to_dict() for s in supports[:8]], confirmations=[],
                       seconds=0.0)
    if not tries:
        result.reason = (f"no library term explains the residual of {test}: the best, "
                         + (f"{'+'.join(t.key for t in supports[0].terms)}, has a linearised "
                            f"delta BIC of {supports[0].linear_bic:+.1f} (needs < {LINEAR_BIC:g})"
                            if supports else "none, moves it at all"))
        result.seconds = time.perf_counter() - t0
        say(f"discovery: {result.reason}")
        return result
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="sma-discovery-")
        workdir = tmp.name
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    best_try = None
    try:
        for k, sup in enumerate(tries):
            phase = any(t.hook == "phase_temperature" for t in sup.terms)
            if best_try is not None and best_try[0] and not phase and \
                    sup.linear_bic - tries[0].linear_bic >= BIC_MARGIN:
                continue
            cls_name, eff_name = _names(sup.terms)
            values = [t.parameter(c, exact=True).default for c, t in zip(sup.coefficients,
                                                                          sup.terms)]
            src = effect_source(cls_name, eff_name, sup.terms, values, exact=True,
                                header=f"found by term discovery on {record}")
            path = workdir / f"candidate_{k}_{source_digest(src)}.py"
            path.write_text(src)
            eff = resolve_effect(f"{path}:{cls_name}")
            start = _start(data, base, eff)
            names = tuple(best.free) + tuple(f"{eff_name}.{q.name}"
                                             for q in type(eff).parameters)
            say(f"discovery: confirming {'+'.join(t.key for t in sup.terms)} by a free-run refit")
            try:
                res = fit(data, start, names, pool=pool, max_nfev=CONFIRM_NFEV)
            except (ValueError, FloatingPointError) as exc:
                result.confirmations.append({"terms": [t.key for t in sup.terms],
                                             "survived": False, "error": str(exc)})
                say(f"discovery: {'+'.join(t.key for t in sup.terms)}: the refit failed: {exc}")
                continue
            comp = compare(data, res.model)
            fp = comp.fit_percent
            d_bic = scorer.bic(comp, len(res.free)) - bic0
            gains = {c: fp[c] - base_fit[c] for c in fp}
            top = max((g for g in gains.values() if math.isfinite(g)), default=0.0)
            ok = d_bic < BIC_VERDICT and top >= MIN_GAIN and float(np.mean(list(gains.values()))) > 0
            coefs = [res.model[f"{eff_name}.{t.key}"] for t in sup.terms]
            stds = [res.std.get(f"{eff_name}.{t.key}") for t in sup.terms]
            shapes = {q.name: res.model[f"{eff_name}.{q.name}"] for t in sup.terms
                      for q in t.shape_parameters(exact=True)}
            result.confirmations.append({"terms": [t.key for t in sup.terms],
                                         "coefficients": coefs, "shape": shapes,
                                         "fit_percent": fp,
                                         "delta_bic": d_bic, "survived": ok,
                                         "seconds": res.seconds})
            say(f"discovery: {'+'.join(t.key for t in sup.terms)}: held-out fit "
                + ", ".join(f"{c} {v:.2f}" for c, v in fp.items()) + f", delta BIC {d_bic:+.1f}"
                + (" (survives)" if ok else " (does not survive)"))
            if best_try is None or (ok and not best_try[0]) or (ok == best_try[0]
                                                               and d_bic < best_try[1]):
                best_try = (ok, d_bic, sup, res, comp, coefs, stds, shapes, cls_name, eff_name)
    finally:
        if tmp is not None:
            tmp.cleanup()
    if best_try is None:
        result.reason = ("no library support could be refitted: "
                         + "; ".join(c.get("error", "") for c in result.confirmations))
        result.seconds = time.perf_counter() - t0
        return result
    ok, d_bic, sup, res, comp, coefs, stds, shapes, cls_name, eff_name = best_try
    result.terms, result.coefficients, result.stds = list(sup.terms), coefs, stds
    result.shape = shapes
    result.survived, result.delta_bic = ok, d_bic
    result.fit_percent = comp.fit_percent
    result.link = max((t.link for t in sup.terms), key=[t.link for t in sup.terms].count)
    result.class_name, result.effect_name = cls_name, eff_name
    result.model, result.fit, result.comparison = res.model, res, comp
    result.source = effect_source(cls_name, eff_name, sup.terms, coefs, stds=stds, exact=True,
                                  shapes=shapes,
                                  shape_stds={n: res.std.get(f"{eff_name}.{n}") for n in shapes},
                                  header=f"found by term discovery on {record}")
    named = [t.known_as for t in sup.terms if t.known_as]
    if ok:
        result.reason = (f"{' + '.join(t.form for t in sup.terms)} survives the free-run refit: "
                         f"delta BIC {d_bic:+.1f}" + (f"; it has the form of {named[0]}"
                                                      if named else ""))
    else:
        result.reason = (f"the best library support, {'+'.join(t.key for t in sup.terms)}, does "
                         f"not survive the free-run refit (delta BIC {d_bic:+.1f}, a term needs "
                         f"< {BIC_VERDICT:g} and a held-out gain of {MIN_GAIN:g} %)")
    result.seconds = time.perf_counter() - t0
    return result


__all__ = ["CONFIRMATIONS", "Discovery", "LINEAR_BIC", "MAX_TERMS", "Support", "discover",
           "library_effect", "link_test", "sparse_supports"]
