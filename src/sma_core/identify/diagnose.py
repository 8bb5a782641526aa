"""Which physical effect is missing: refit with each candidate, score, rank, verdict.

For every candidate effect (``sma_core.effects.CANDIDATES`` not already in the
model, plus any the user gives) the model is refitted with the effect added,
starting from the baseline's optimum, in two steps:

1. *screening*: the effect's own parameters alone (the baseline held), from
   its null value (where every parameter has one: the model starts exactly at
   the baseline) and from its default (see :func:`_starts`); the better start
   is kept;
2. *joint refit*: the baseline's free parameters (those the record
   identifies; the others stay at the baseline's value) and the effect's
   together, from the screened model.

The same joint refit of the baseline alone (the *control*) is the
reference, so a gain that only finishes the baseline's convergence is
credited to nobody.

Each candidate is scored on the held-out segment:

* ``fit_percent`` per channel and the gain over the control;
* ``delta_bic`` (:class:`sma_core.identify.scoring.Scorer`: effective sample
  counts, one reference for all models; < 0: worth its parameters);
* its **signature**: whether the control's error has the shape the effect
  says it explains (``Effect.signature``): its link of the causal chain fails
  in the link tests (:mod:`sma_core.identify.localise`; not held against it when
  the link tests name no link, every link being within their resolution), its
  own channels' error falls by at least half the share of the channel whose
  error falls most, and its correction has the error's shape: it takes away at
  least :data:`SHAPE_SHARE` of the error beyond the noise
  (:func:`sma_core.identify.localise.excess`) of one of its channels.
  Only where none of its channels has an error beyond the noise to take away
  (an excess under half the link tests' resolution) do its regimes decide: the
  error gathers in one of them (concentration > 1) or falls most there when it
  is added (a regime covering more than :data:`INFORMATIVE_REGIME` of the time
  is not tested: it cannot show a concentration).

Rank: by ``delta_bic``. Verdict: the best candidate when its ``delta_bic`` is
below :data:`BIC_VERDICT` (very strong evidence on Kass & Raftery's scale) and
it raises the held-out fit, by at least :data:`MIN_GAIN` percentage points on
some channel (when the baseline's residual is nearly white, n_eff is nearly n
and a gain of a few hundredths of a percent is "significant" without
mattering); ``null`` otherwise: a record the baseline explains
to the noise is given no effect (confidence of a ``null``: high when no
candidate raises the held-out fit by :data:`MIN_GAIN` on any channel, medium
when the best does without paying for its parameters, and low whenever a link
fails: the error is then one no candidate explains). Confidence: ``high`` when the signature is
present and the runner-up is :data:`BIC_MARGIN` or more behind, ``medium``
when one of the two holds, ``low`` otherwise; one level lower when another
candidate worth its parameters gains more mean held-out fit than the verdict
(the two scores disagree). Candidates within
:data:`BIC_MARGIN` of the best are named as not told apart by this record.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..effects import CANDIDATES, Effect, EffectLike, resolve_effect
from ..effects.base import phase_offset
from ..model import Model
from ..rig import RIG_KEYS
from .compare import Comparison, compare
from .fit import PHASE_BASE, FitResult, _Objective, _staged_task, _stages_solver, _transform, uncertainty
from .fit import fit as staged_fit
from .localise import EXCESS_OK, Localisation, excess_by_channel, where_it_fails
from .parallel import Pool, model_spec, worker_data
from .problem import Data
from .progress import Batch
from .progress import Progress as Line
from .rig_prior import findings
from .scoring import Scorer
from .transform import Transform

#: delta BIC below which a candidate is the verdict (very strong evidence).
BIC_VERDICT = -10.0
#: Held-out fit gain (percentage points, on the best channel) a verdict needs: an effect must
#: also matter, not only be detectable (a near-white residual makes tiny gains significant).
MIN_GAIN = 0.05
#: delta BIC gap that separates the best candidate from the runner-up.
BIC_MARGIN = 10.0
#: A signature regime is tested only where it covers at most this share of the held-out time:
#: a regime that covers most of it (one wire is nearly always cold on an antagonistic bench:
#: 95 % of the time on the independent bench) holds most of any error, and its concentration
#: stays near 1 whatever the effect.
INFORMATIVE_REGIME = 0.75
#: Share of the baseline's error beyond the noise (in one of the effect's channels) that the
#: candidate must remove for its correction to have the error's shape (the signature's shape part):
#: most of it. On the independent bench the true effect removes 0.94-1.00 (seeds 10-11).
SHAPE_SHARE = 0.8
#: Residual evaluations of a joint candidate refit (each also costs a Jacobian).
CANDIDATE_NFEV = 15
#: Residual evaluations per stage of a candidate's staged multi-start refit.
STAGED_NFEV = 40
#: Residual evaluations of a screening refit (the candidate's own parameters only).
SCREEN_NFEV = 5
#: Candidates refitted jointly with the baseline after the screening (None: all).
FULL_REFITS: int | None = None

Progress = Callable[[str], None]


@dataclasses.dataclass
class Candidate:
    """One candidate effect, refitted and scored (see the module docstring)."""

    effect: str
    model: Model
    start: str
    fit_percent: dict[str, float]
    fit_gain: dict[str, float]
    bic: float
    delta_bic: float
    k: int
    cost: float
    signature: dict
    evidence: str
    rank: int = 0
    seconds: float = 0.0
    refit: str = ""
    #: the refit's solver outcome (status, converged, message; least_squares.Solution.summary)
    solver: dict = dataclasses.field(default_factory=dict)
    #: the names ``model`` was fitted over (its own parameters, and the baseline's when jointly
    #: refitted); :func:`sma_core.identify.fit.uncertainty` gives their uncertainty
    free: tuple[str, ...] = ()

    @property
    def mean_gain(self) -> float:
        v = [g for g in self.fit_gain.values() if math.isfinite(g)]
        return float(np.mean(v)) if v else math.nan

    @property
    def top_gain(self) -> float:
        """The largest held-out fit gain over the channels, points (0 when none is finite)."""
        return max((g for g in self.fit_gain.values() if math.isfinite(g)), default=0.0)


@dataclasses.dataclass
class Diagnosis:
    """Baseline (the control refit), where it fails, ranked candidates, verdict."""

    baseline: Model
    baseline_fit: FitResult
    comparison: Comparison
    localisation: Localisation
    scorer: Scorer
    bic: float
    k: int
    candidates: list[Candidate]
    verdict: dict
    seconds: float

    def candidate(self, name: str) -> Candidate:
        for c in self.candidates:
            if c.effect == name:
                return c
        raise KeyError(f"no candidate {name!r}; candidates: {[c.effect for c in self.candidates]}")

    def rig_findings(self, data: Data, pool: Pool | None = None) -> list[dict]:
        """The rig constants (:func:`sma_core.identify.rig_prior.findings`) as the model the
        verdict leads to fits them: the named candidate's refit, with its uncertainty at that
        refit (one Jacobian on ``data``, the record this diagnosis was made on), or on a null
        verdict the baseline's fit."""
        named = self.verdict.get("missing_effect")
        if named is None:
            return findings(self.baseline, self.baseline_fit.free, self.baseline_fit.std)
        c = self.candidate(named)
        # a candidate kept from its screening was fitted over its own parameters only; its rig
        # constants are the baseline's, judged at its model all the same
        free = tuple(dict.fromkeys(c.free + tuple(n for n in self.baseline_fit.free
                                                   if n in RIG_KEYS)))
        return findings(c.model, free, uncertainty(data, c.model, free, pool=pool).std)


def _refit_task(spec, free, anchor, channels, z0, max_nfev):
    tf = _transform(spec, free, anchor)
    if not free:
        r = worker_data().residuals(tf.model, channels)
        return z0, 0.5 * float(r @ r), 1, {"status": 1, "converged": True,
                                           "message": "nothing to fit"}
    obj = _Objective(worker_data(), tf, channels, False, None)
    res = obj.solve(z0, max_nfev)
    return res.x, float(res.cost), int(obj.nfev), res.summary()


def _weight(job, staged: bool) -> float:
    """Expected simulations of a refit, to start the longest first (a staged multi-start fit
    runs several stages and a profile: about a dozen of its budget)."""
    _, free, n = job
    return 12.0 * n * (len(free) + 1) if staged else float(n * (len(free) + 1))


class _Runner:
    """Runs refits ``(start model, free names, max_nfev)`` in the pool or in this process."""

    def __init__(self, data: Data, channels, pool: Pool | None, anchor: float | None):
        self.data, self.channels, self.pool, self.anchor = data, channels, pool, anchor

    def run(self, jobs, staged: Sequence[bool] | None = None, on_done=None,
            first: int | None = None) -> list[tuple[Model, float, float, dict]]:
        """Refit every job; a job marked ``staged`` runs a whole staged multi-start fit.

        Returns ``(model, cost, seconds, solver)`` per job, in job order; ``on_done(k, result)``
        is called as each job finishes. In the pool the longest jobs start first (job
        ``first``, if given, before all: its result is needed to score the others)."""
        staged = list(staged) if staged is not None else [False] * len(jobs)
        specs = [model_spec(m) for m, _, _ in jobs]
        tfs = [Transform(m, free, self.anchor) for m, free, _ in jobs]
        out: list = [None] * len(jobs)
        if self.pool is not None and self.pool.parallel and all(s is not None for s in specs):
            order = sorted(range(len(jobs)), key=lambda k: (k != first, -_weight(jobs[k], staged[k])))
            calls = []
            for k in order:
                spec, tf, (m, free, n), st = specs[k], tfs[k], jobs[k], staged[k]
                if st:
                    calls.append((_staged_task, (spec, tuple(free), n)))
                else:
                    calls.append((_refit_task, (spec, tuple(free), tf.anchor, self.channels,
                                                tf.coordinates(), n)))
            t0 = time.perf_counter()
            for i, o in self.pool.imap_calls(calls):
                k = order[i]
                m, free, n = jobs[k]
                secs = time.perf_counter() - t0
                if staged[k]:
                    out[k] = (m.with_vector(o[0]), o[1], secs, o[2])
                else:
                    out[k] = (tfs[k].to_model(o[0]), o[1], secs, o[3])
                if on_done is not None:
                    on_done(k, out[k])
            return out
        for k, (tf, (m, free, n), st) in enumerate(zip(tfs, jobs, staged)):
            if self.pool is not None:
                self.pool.check()
            ts = time.perf_counter()
            if st:
                res = staged_fit(self.data, m, free, pool=None, max_nfev=n, uncertainty=False)
                out[k] = (res.model, float(res.cost), time.perf_counter() - ts, _stages_solver(res))
            elif not free:
                r = self.data.residuals(m, self.channels)
                out[k] = (m, 0.5 * float(r @ r), time.perf_counter() - ts,
                          {"status": 1, "converged": True, "message": "nothing to fit"})
            else:
                obj = _Objective(self.data, tf, self.channels, False, None)
                res = obj.solve(tf.coordinates(), n)
                out[k] = (tf.to_model(res.x), float(res.cost), time.perf_counter() - ts,
                          res.summary())
            if on_done is not None:
                on_done(k, out[k])
        return out


def _needs_staged_fit(effect: Effect) -> bool:
    """An effect on the phase law, the tension or the mechanics is refitted by a whole staged
    multi-start fit: the baseline has bent to mimic it (a stress-dependent band looks like a
    wider one; a stiff martensite like a wire that never fully transforms; a dry friction like
    a heavier, less damped shaft: J 1e4 times its value), so the baseline's optimum is a poor
    start."""
    return ("phase_temperature" in type(effect).hooks()
            or type(effect).signature.link in ("phase", "tension", "mechanics"))


def _starts(effect: Effect, base: Model, stress: float) -> list[tuple[str, dict]]:
    """Where a candidate's refit may start: its null values when every parameter has one (the
    model then starts exactly at the baseline), and its defaults (a null value can be a local
    trap: the baseline's parameters have absorbed part of the effect).

    An effect that moves the phase temperature (``phase_temperature`` hook) starts with the
    band moved by the same amount at the record's median wire ``stress`` (Pa), so that at the
    working point it starts where the baseline is; when that band leaves its bounds the
    effect's parameters are moved toward their null values until it fits.
    """
    params = type(effect).parameters
    names = [f"{effect.name}.{p.name}" for p in params]
    null = [p.null for p in params]
    default = np.array([p.default for p in params])
    out = []
    if params and all(v is not None for v in null):
        out.append(("null", dict(zip(names, null))))
    fn = type(effect).hooks().get("phase_temperature")
    if fn is None or not params:
        out.append(("default", dict(zip(names, default.tolist()))))
        return out
    has_null = all(v is not None for v in null)
    frac = 1.0
    while True:
        vec = default if frac == 1.0 else np.array(null, float) + frac * (default - np.array(null, float))
        offset = phase_offset(effect, vec, stress)
        band = {k: base[k] + offset for k in ("A_s", "A_f", "M_s", "M_f")}
        try:
            base.with_parameters(band)
        except ValueError:
            if not has_null or frac < 1e-3:
                break
            frac *= 0.5
            continue
        label = "default" if frac == 1.0 else f"{frac:.2g} x default"
        out.append((label + ", band moved to the working stress",
                    dict(zip(names, vec.tolist()), **band)))
        return out
    out.append(("default", dict(zip(names, default.tolist()))))
    return out


def signature_check(effect: Effect, loc: Localisation, control: Comparison,
                    cand: Comparison) -> dict:
    """Is the control's error shaped as the effect's signature says? (see the module docstring)."""
    sig = type(effect).signature
    chans = [c for c in sig.channels if c in control.channels]
    # the link part: the link tests must name the effect's link; when they name none (every
    # link within their resolution) they neither confirm nor refute it
    link_ok = sig.link in loc.faulty if sig.link != "sensor" and loc.faulty else None
    # the regime part, in the regimes that can show a concentration on this record: one that
    # covers most of the time (a cold wire on an antagonistic bench) holds most of any error
    spans = {(row["channel"], row["region"]): row["share_of_time"] for row in loc.regimes}
    regimes = [r for r in sig.regimes
               if any(spans.get((c, r), 1.0) <= INFORMATIVE_REGIME for c in chans)]
    concentrations = [loc.concentration(c, r) for c in chans for r in regimes]
    concentrations = [x for x in concentrations if x is not None and math.isfinite(x)]
    conc = float(np.max(concentrations)) if concentrations else math.nan
    # where adding the effect lowers the error: share of the reduction inside the signature regimes
    rss_c, rss_k = control.rss(), cand.rss()
    rel = {c: 1.0 - rss_k[c] / rss_c[c] if rss_c[c] > 0 else 0.0 for c in control.channels}
    chan_ok = bool(chans) and max(rel[c] for c in chans) >= 0.5 * max(max(rel.values()), 1e-12)
    shares = []
    for c in chans:
        drop = control.residual(c) ** 2 - cand.residual(c) ** 2
        total = float(np.sum(drop))
        if total <= 0:
            continue
        for r in regimes:
            m = np.concatenate([mk[r][c][p.segment("held-out")]
                                for p, mk in zip(control.data.pieces, loc.masks)])
            if m.mean() > 0:
                shares.append((float(np.sum(drop[m])) / total) / float(m.mean()))
    gain_conc = float(np.max(shares)) if shares else math.nan
    # the shape part: the share of the control's error beyond the noise that the candidate's
    # correction removes, 1 - e_k^2 / e_c^2 (localise.excess), in the effect's channels whose
    # excess is above half the link tests' resolution; it decides, and the regimes only where
    # no such channel has an error to take away
    before, after = excess_by_channel(control), excess_by_channel(cand)
    explained = {c: 1.0 - (after[c] / before[c]) ** 2 for c in chans
                 if math.isfinite(before[c]) and math.isfinite(after[c]) and before[c] > EXCESS_OK / 2}
    shape = max(explained.values(), default=math.nan)
    where = (not regimes or (math.isfinite(conc) and conc > 1.0)
             or (math.isfinite(gain_conc) and gain_conc > 1.0))
    present = (link_ok is not False) and chan_ok and (
        shape >= SHAPE_SHARE if math.isfinite(shape) else where)
    return {"link": sig.link, "link_fails": link_ok, "channels": chans, "regimes": list(sig.regimes),
            "regimes_tested": regimes,
            "error_concentration": conc, "gain_concentration": gain_conc,
            "excess_explained": explained, "shape": shape,
            "relative_error_drop": rel, "channels_match": chan_ok, "present": bool(present),
            "text": sig.text}


def _evidence(name: str, cand: Candidate, control_fit: dict[str, float]) -> str:
    best = max(cand.fit_gain, key=lambda c: cand.fit_gain[c] if math.isfinite(cand.fit_gain[c]) else -1e9)
    s = cand.signature
    parts = [f"adding {name} moves the held-out fit of {best} from {control_fit[best]:.2f} % to "
             f"{cand.fit_percent[best]:.2f} %; delta BIC {cand.delta_bic:+.1f}"]
    if math.isfinite(s["error_concentration"]) and s["regimes"]:
        parts.append(f"the baseline's {'/'.join(s['channels']) or 'output'} error is "
                     f"{s['error_concentration']:.2f}x concentrated in "
                     f"{'/'.join(s['regimes'])} (signature: {s['link']} link)")
    if s.get("excess_explained"):
        ch = max(s["excess_explained"], key=s["excess_explained"].get)
        parts.append(f"it takes away {s['excess_explained'][ch]:.0%} of the baseline's {ch} "
                     "error beyond the noise")
    parts.append("signature present" if s["present"] else "signature not present")
    return "; ".join(parts) + "."


def diagnose(data: Data, baseline: FitResult, *, candidates: Sequence[EffectLike] | None = None,
             extra: Sequence[EffectLike] = (), pool: Pool | None = None,
             progress: Progress | None = None, max_nfev: int = CANDIDATE_NFEV) -> Diagnosis:
    """Refit with each candidate effect added and name the missing one (module docstring).

    Parameters
    ----------
    data : the record (fit / held-out segments).
    baseline : the fit of the current model (its effects stay; candidates are added to it).
    candidates : effects to try (default every one of ``CANDIDATES`` not in the model).
    extra : more effects to try (a user's own classes or ``"file.py:Class"``).
    pool : a Pool holding the same record: candidates are refitted in parallel.
    progress : called with one line per finished candidate.
    """
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    base = baseline.model
    if candidates is None:
        candidates = [c for c in CANDIDATES if c.name not in base.effect_names]
    effects = [resolve_effect(c) for c in list(candidates) + list(extra)]
    seen = set(base.effect_names)
    effects = [e for e in effects if not (e.name in seen or seen.add(e.name))]
    # parameters the record does not determine stay at the baseline's value in the refits, except
    # the band: a band end can look unidentifiable because the baseline pushed it to a bound
    held = [n for n in baseline.free if not baseline.identifiable.get(n, True)
            and n not in PHASE_BASE]
    free0 = tuple(n for n in baseline.free if n not in held)
    channels = data.channels

    # 1. screening: each candidate's own parameters only, the baseline held, from each start
    start_comp = compare(data, base)
    area = np.pi * base["wire_diameter"] ** 2 / 4.0
    stress = float(np.median(np.concatenate(
        [np.concatenate([tr["tension_a"][:p.cut], tr["tension_b"][:p.cut]])
         for p, tr in zip(data.pieces, start_comp.trajectories)]))) / area
    runner = _Runner(data, channels, pool, stress)
    screen = []
    for e in effects:
        for label, vals in _starts(e, base, stress):
            m = base.with_effects([e]).with_parameters(vals)
            own = tuple(n for n in m.names if n.startswith(e.name + "."))
            screen.append((e, label, m, own))
    say(Line(f"diagnosis: screening {len(effects)} candidate(s) (their own parameters, "
                 "baseline held)", stage="screening", done=0, total=len(screen)))
    screening = Batch("screening", len(screen), say)
    outs = runner.run([(m, own, SCREEN_NFEV) for e, label, m, own in screen],
                      on_done=lambda k, o: screening.step(
                          f"  screened {screen[k][0].name} from its {screen[k][1]}: cost "
                          f"{o[1]:.4g}", screen[k][0].name))
    screened = {}
    for (e, label, m, own), (m_fit, cost, secs, solver) in zip(screen, outs):
        prev = screened.get(e.name)
        if prev is None or cost < prev[4]:
            screened[e.name] = (e, label, m_fit, own, cost, secs + (prev[5] if prev else 0.0),
                                "own parameters, baseline held", solver)
    # 2. joint refit of every candidate from its best start, and of the baseline alone (control)
    order = sorted(screened, key=lambda n: screened[n][4])[:FULL_REFITS]
    say(Line(f"diagnosis: joint refit of {', '.join(order)} and of the baseline alone "
                 "(control)", stage="candidates", done=0, total=len(order) + 1))
    # the control gets the staged refits' budget, so that no candidate is credited with a
    # better convergence of the baseline's own parameters (e.g. C on the temperatures)
    jobs = [(base, free0, STAGED_NFEV)]
    for name in order:
        e, label, m_fit, own, cost, secs, _, _ = screened[name]
        staged_job = _needs_staged_fit(e)
        jobs.append((m_fit, (tuple(baseline.free) if staged_job else free0) + own,
                     STAGED_NFEV if staged_job else max_nfev))
    staged = [False] + [_needs_staged_fit(screened[name][0]) for name in order]
    results = dict(screened)
    refits = Batch("candidates", len(jobs), say)
    ref: dict = {}              # the control's comparison, localisation and scorer, once done
    waiting: dict = {}          # candidates refitted before the control
    scored: dict[str, Candidate] = {}

    def score(name: str) -> Candidate:
        e, label, m, free, cost, secs, how, solver = results[name]
        comp = compare(data, m)
        fp = comp.fit_percent
        k = ref["k0"] + len(type(e).parameters)
        b = ref["scorer"].bic(comp, k)
        sig = signature_check(e, ref["loc"], ref["control"], comp)
        control_fit = ref["control"].fit_percent
        cand = Candidate(effect=name, model=m, start=label, fit_percent=fp,
                         fit_gain={c: fp[c] - control_fit[c] for c in fp}, bic=b,
                         delta_bic=b - ref["bic0"], k=k, cost=cost, signature=sig, evidence="",
                         seconds=secs, refit=how, solver=solver, free=tuple(free))
        cand.evidence = _evidence(name, cand, control_fit)
        scored[name] = cand
        return cand

    def refitted(name: str, out) -> None:
        m_fit, cost, secs, solver = out
        e, label, _, own, cost0, secs0, _, _ = screened[name]
        if cost <= cost0:
            how = ("staged multi-start: thermal, phase (temperature-driven), mechanics, joint"
                   if _needs_staged_fit(e) else "joint: baseline and own parameters")
            results[name] = (e, label, m_fit, jobs[1 + order.index(name)][1], cost, secs0 + secs,
                             how, solver)
        cand = score(name)
        refits.step(f"  {name}: delta BIC {cand.delta_bic:+.1f}, mean fit gain "
                    f"{cand.mean_gain:+.2f} %", name)

    def done(k: int, out) -> None:
        if k > 0:
            if ref:
                refitted(order[k - 1], out)
            else:
                waiting[order[k - 1]] = out
            return
        control_model, control_cost, _, _ = out
        if control_cost > baseline.cost:
            control_model = base
            control = start_comp
        else:
            control = compare(data, control_model)
        loc = where_it_fails(data, control_model, control)
        scorer = Scorer(control)
        k0 = len(baseline.free)
        ref.update(model=control_model, control=control, loc=loc, scorer=scorer, k0=k0,
                   bic0=scorer.bic(control, k0))
        refits.step("  control (the baseline alone) refitted: held-out fit % "
                    + ", ".join(f"{c} {v:.2f}" for c, v in control.fit_percent.items()), "control")
        for name, o in list(waiting.items()):
            refitted(name, o)
        waiting.clear()

    runner.run(jobs, staged, on_done=done, first=0)
    for name in results:
        if name not in scored:
            score(name)
    control_model, control, loc, scorer = ref["model"], ref["control"], ref["loc"], ref["scorer"]
    bic0, k0 = ref["bic0"], ref["k0"]
    cands: list[Candidate] = [scored[name] for name in results]
    cands.sort(key=lambda c: c.delta_bic)
    for i, c in enumerate(cands, start=1):
        c.rank = i
    verdict = _verdict(cands, loc)
    return Diagnosis(baseline=control_model, baseline_fit=baseline, comparison=control,
                     localisation=loc, scorer=scorer, bic=bic0, k=k0, candidates=cands,
                     verdict=verdict, seconds=time.perf_counter() - t0)


def _verdict(cands: list[Candidate], loc: Localisation | None = None) -> dict:
    if not cands:
        return {"missing_effect": None, "confidence": "high", "reason": "no candidate to try"}
    best = cands[0]
    top_gain = best.top_gain
    worth = best.delta_bic < BIC_VERDICT and best.mean_gain > 0 and top_gain >= MIN_GAIN
    if not worth:
        # A null's confidence, measured (docs/identification.md, "The independent bench"):
        # on records at the noise floor ΔBIC says little (to -305 on clean records, for
        # gains under 0.005 %), while a best candidate that clears the gain floor without
        # paying for its parameters is what the one missed effect of the kind looked like.
        # Any candidate's gain counts, not only the best-ranked one's: a candidate that gains
        # without paying may rank below one that gains nothing (delta BIC 0)
        gainer = max(cands, key=lambda c: c.top_gain)
        conf = "medium" if gainer.top_gain >= MIN_GAIN else "high"
        reason = (f"no candidate is worth its parameters: the best, {best.effect}, has "
                  f"delta BIC {best.delta_bic:+.1f} (a verdict needs < {BIC_VERDICT:g}) "
                  f"and a held-out fit gain of {top_gain:+.3f} % at most (a verdict "
                  f"needs {MIN_GAIN:g} % on some channel)")
        if gainer is not best and gainer.top_gain >= MIN_GAIN:
            reason += (f"; {gainer.effect} gains {gainer.top_gain:+.3f} % without paying for its "
                       f"parameters (delta BIC {gainer.delta_bic:+.1f})")
        if loc is not None and loc.faulty:
            # the baseline does not explain the record and no candidate does: "nothing is
            # missing" is then not what the record says (see sma_core.identify.unexplained)
            conf = "low"
            reason += (f"; but the {'/'.join(loc.faulty)} links fail beyond the noise, so the "
                       "error is one no candidate explains, not none")
        return {"missing_effect": None, "confidence": conf, "reason": reason,
                "indistinguishable_from": []}
    runner = cands[1] if len(cands) > 1 else None
    margin = (runner.delta_bic - best.delta_bic) if runner is not None else math.inf
    close = [c.effect for c in cands[1:] if c.delta_bic < BIC_VERDICT
             and c.delta_bic - best.delta_bic < BIC_MARGIN]
    sig = best.signature["present"]
    score = int(sig) + int(margin >= BIC_MARGIN)
    # the two scores must agree: a rival worth its parameters that gains more held-out fit
    # than the verdict (delta BIC weighs the held-out residual's effective samples, the gain
    # the error a user sees) lowers the confidence one level
    rival = max((c for c in cands[1:] if c.delta_bic < BIC_VERDICT), key=lambda c: c.mean_gain,
                default=None)
    disagree = rival is not None and rival.mean_gain > best.mean_gain
    confidence = {2: "high", 1: "medium", 0: "low"}[max(score - int(disagree), 0)]
    reason = (f"{best.effect}: delta BIC {best.delta_bic:+.1f}, mean held-out fit gain "
              f"{best.mean_gain:+.2f} %, signature {'present' if sig else 'absent'}; runner-up "
              + (f"{runner.effect} {margin:.1f} behind" if runner is not None else "none"))
    if close:
        reason += f"; not told apart from {', '.join(close)} by this record"
    if disagree:
        reason += (f"; but {rival.effect} (delta BIC {rival.delta_bic:+.1f}) gains more held-out "
                   f"fit, {rival.mean_gain:+.2f} %: the scores disagree")
    return {"missing_effect": best.effect, "confidence": confidence, "reason": reason,
            "delta_bic": best.delta_bic, "margin": margin if math.isfinite(margin) else None,
            "indistinguishable_from": close}


__all__ = ["BIC_MARGIN", "BIC_VERDICT", "Candidate", "Diagnosis", "diagnose", "signature_check"]
