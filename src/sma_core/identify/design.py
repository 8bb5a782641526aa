"""Experiment design: the drive profile that tells two fitted models apart, or pins a parameter.

When the diagnosis cannot tell its two best candidates apart (both worth their
parameters, within :data:`sma_core.identify.diagnose.BIC_MARGIN` of each
other) or a fitted parameter is not identifiable (the shaft inertia ``J`` on
every bench record so far), the next question is what to measure. The answer
is a command profile ``u(t)``, piecewise constant over holds of
:data:`HOLD_S`, within the drive limits ``|u| <= u_max``, keeping both
models' wire temperatures below the temperature limit (the driver's
:data:`sma_core.safety.DEFAULT_TEMPERATURE_LIMIT` less :data:`T_MARGIN`), of
the length the user gives, that maximises

* between two models A, B: the **predicted separation**, the delta BIC a
  record of that profile would put between them when one of them is true,

      D(u) = sum_c (n_c / tau_c) ln(1 + mean_k (yA_c[k] - yB_c[k])^2 / s_c^2)       (E1)

  with ``s_c^2`` the held-out residual variance per channel of the first
  record (noise and what the models still miss), ``tau_c`` its integrated
  autocorrelation time in samples and ``n_c`` the samples of the new record;
  the same formula on the first record's own input is its predicted
  separation, given beside it;
* for one parameter ``p``: its Fisher information in ``ln p``,
  ``I(u) = sum_c sum_k (d y_c[k] / d ln p)^2 / (s_c^2 tau_c)``, so the
  predicted relative standard deviation is ``1 / sqrt(I)`` (E2); below
  :data:`sma_core.identify.fit.UNIDENTIFIABLE_REL_STD` the parameter would be
  identifiable.

The search: a few profiles (the excitation's random steps, square waves of
several periods, full-scale steps) scored, the best improved by coordinate
sweeps (each hold tried at each level of :data:`LEVELS` times ``u_max``), every
evaluation one simulation per model, in the fit's process pool. The profile is
written as a CSV with columns ``t,u`` (s, drive command; ``u`` held from its
``t`` to the next), the command source's format: ``sma-experiment profile``
plays it on the simulated bench, the ``sma_plant`` command source on the plant
or the real DAQ.
"""

from __future__ import annotations

import dataclasses
import io
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..drive import command_from_currents
from ..model import Model
from ..safety import DEFAULT_TEMPERATURE_LIMIT, check_limit
from ..simulate import simulate
from .diagnose import BIC_MARGIN, BIC_VERDICT
from .excitation import random_steps
from .fit import UNIDENTIFIABLE_REL_STD
from .parallel import Pool, model_spec, worker_model
from .problem import PREDICTS, Data

#: Length of one constant piece of the profile, s (about the wires' thermal time constant).
HOLD_S = 1.0
#: Levels each hold may take, as shares of u_max.
LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Margin kept below the wire temperature limit by both models' predictions, degC.
T_MARGIN = 5.0
#: Sample rate of the written profile and of the design's simulations, Hz.
PROFILE_RATE = 100.0
#: Internal step of the design's simulations, s.
DESIGN_DT = 2e-3
#: Coordinate sweeps over the holds.
SWEEPS = 1
#: Hold of the coarse search (the parameter experiment proposed after every diagnosis), s.
COARSE_HOLD_S = 2.0
#: Default length of a proposed experiment, s.
DEFAULT_DURATION = 30.0
#: Relative step of the finite difference in ln p (parameter design).
LN_STEP = 0.05

Progress = Callable[[str], None]


def _predict(model: Model, t: np.ndarray, u: np.ndarray, channels) -> tuple[dict, float]:
    tr = simulate(model, t, u, dt_max=DESIGN_DT)
    peak = float(max(np.max(tr["T_a"]), np.max(tr["T_b"])))
    return {c: tr[PREDICTS[c]] for c in channels}, peak


def _between_task(spec_a, spec_b, t, u, channels, s2, tau, rate, t_max):
    """(E1) for one profile; -inf when a model's wire passes ``t_max``."""
    ya, pa = _predict(worker_model(spec_a), t, u, channels)
    yb, pb = _predict(worker_model(spec_b), t, u, channels)
    if max(pa, pb) > t_max:
        return -math.inf, max(pa, pb)
    n = t.size * rate / PROFILE_RATE
    return float(sum(n / tau[c] * math.log1p(float(np.mean((ya[c] - yb[c]) ** 2)) / s2[c])
                     for c in channels)), max(pa, pb)


def _information_task(spec, name, t, u, channels, s2, tau, rate, t_max):
    """(E2): Fisher information of ln p for one profile; -inf past ``t_max``."""
    m = worker_model(spec)
    y0, p0 = _predict(m, t, u, channels)
    if p0 > t_max:
        return -math.inf, p0
    v = m[name]
    up = m.with_parameters({name: min(v * math.exp(LN_STEP), m.spec(name).upper)})
    y1, p1 = _predict(up, t, u, channels)
    h = math.log(up[name] / v)
    ratio = rate / PROFILE_RATE
    return float(sum(ratio * float(np.sum(((y1[c] - y0[c]) / h) ** 2)) / (s2[c] * tau[c])
                     for c in channels)), max(p0, p1)


class _Evaluator:
    def __init__(self, task, head: tuple, tail: tuple, pool: Pool | None):
        self.task, self.head, self.tail, self.pool = task, head, tail, pool
        self.count = 0

    def __call__(self, t, profiles: Sequence[np.ndarray]) -> list[tuple[float, float]]:
        self.count += len(profiles)
        items = [self.head + (t, u) + self.tail for u in profiles]
        if self.pool is not None and self.pool.parallel:
            return self.pool.map(self.task, items)
        from .parallel import _WORKER
        _WORKER.setdefault("models", {})
        return [self.task(*it) for it in items]


def _expand(levels: np.ndarray, n: int, per: int) -> np.ndarray:
    return np.repeat(levels, per)[:n]


def _search(evaluate: _Evaluator, duration: float, u_max: float, seed: int,
            say: Progress, hold: float = HOLD_S, levels_grid=LEVELS
            ) -> tuple[np.ndarray, np.ndarray, float, float]:
    t = np.arange(int(round(duration * PROFILE_RATE))) / PROFILE_RATE
    per = int(round(hold * PROFILE_RATE))
    holds = int(math.ceil(t.size / per))
    starts = []
    rs = random_steps(np.arange(holds) * hold, seed=seed, u_max=u_max)
    starts.append(np.clip(rs, -u_max, u_max))
    for period in (2, 4, 8):
        k = np.arange(holds)
        starts.append(np.where((k // max(period // 2, 1)) % 2 == 0, u_max, -u_max).astype(float))
    starts.append(np.full(holds, u_max))
    starts.append(np.full(holds, -u_max))
    scores = evaluate(t, [_expand(s, t.size, per) for s in starts])
    best = int(np.argmax([s for s, _ in scores]))
    levels, (score, peak) = starts[best].copy(), scores[best]
    grid = [f * u_max for f in levels_grid]
    for sweep in range(SWEEPS):
        for j in range(holds):
            trials = []
            for g in grid:
                if g == levels[j]:
                    continue
                cand = levels.copy()
                cand[j] = g
                trials.append(cand)
            outs = evaluate(t, [_expand(c, t.size, per) for c in trials])
            k = int(np.argmax([s for s, _ in outs]))
            if outs[k][0] > score:
                levels, (score, peak) = trials[k], outs[k]
        say(f"design: sweep {sweep + 1}: score {score:.4g}")
    return t, _expand(levels, t.size, per), score, peak


def _residual_stats(data: Data, comparison, scorer) -> tuple[dict, dict]:
    s2 = {c: max(float(np.var(comparison.residual(c))), data.noise[c] ** 2, 1e-300)
          for c in comparison.channels}
    tau = {c: max(float(scorer.tau.get(c, 1.0)), 1.0) for c in comparison.channels}
    return s2, tau


@dataclasses.dataclass
class Design:
    """A designed command profile and what it is predicted to do."""

    kind: str
    why: str
    t: np.ndarray
    u: np.ndarray
    predicted: float
    first_record: float
    peak_temperature: float
    duration: float
    limits: dict
    names: list[str]
    evaluations: int
    seconds: float

    def csv(self) -> str:
        out = io.StringIO()
        out.write("t,u\n")
        for tk, uk in zip(self.t, self.u):
            out.write(f"{tk:.4f},{uk:.6g}\n")
        return out.getvalue()

    def to_dict(self, profile_file: str) -> dict:
        d = {"why": self.why, "kind": self.kind, "profile_file": profile_file,
             "duration": self.duration, "limits": self.limits,
             "predicted_peak_temperature": self.peak_temperature,
             "evaluations": self.evaluations, "seconds": self.seconds,
             "profile_format": "CSV t,u: time (s), drive command (u held until the next t)",
             "play": f"sma-experiment profile --profile {profile_file} --out <dir>"}
        if self.kind == "between":
            d.update(between=self.names, predicted_separation=self.predicted,
                     first_record_separation=self.first_record, threshold=BIC_MARGIN,
                     separates=bool(self.predicted > BIC_MARGIN),
                     separation_unit="predicted delta BIC between the two models (eq. E1)")
        else:
            d.update(parameter=self.names[0], predicted_separation=self.predicted,
                     first_record_separation=self.first_record,
                     predicted_relative_std=self.predicted,
                     first_record_relative_std=self.first_record,
                     identifiable=bool(self.predicted <= UNIDENTIFIABLE_REL_STD),
                     separation_unit="predicted relative standard deviation of the parameter "
                                     "(eq. E2)")
        return d


def _limits(model: Model, temperature_limit: float | None) -> dict:
    lim = (DEFAULT_TEMPERATURE_LIMIT if temperature_limit is None
           else check_limit("temperature_limit", temperature_limit))
    return {"u_max": float(model["u_max"]), "temperature_limit": lim, "margin": T_MARGIN}


def design_between(data: Data, model_a: Model, model_b: Model, names: Sequence[str],
                   comparison, scorer, *, duration: float = DEFAULT_DURATION,
                   temperature_limit: float | None = None, pool: Pool | None = None,
                   progress: Progress | None = None, seed: int = 0, why: str = "") -> Design:
    """The profile that best separates two fitted models (eq. E1; module docstring).

    ``comparison``, ``scorer``: the first record's held-out comparison of the
    better model and the scorer of its diagnosis (residual variance, tau)."""
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    _check_duration(duration)
    limits = _limits(model_a, temperature_limit)
    channels = tuple(c for c in comparison.channels)
    s2, tau = _residual_stats(data, comparison, scorer)
    rate = data.pieces[0].rate
    spec_a, spec_b = model_spec(model_a), model_spec(model_b)
    t_max = limits["temperature_limit"] - T_MARGIN
    ev = _Evaluator(_between_task, (spec_a, spec_b), (channels, s2, tau, rate, t_max), pool)
    first = _first_record_score(data, model_a, lambda t, u: ev(t, [u])[0][0])
    say(f"design: separating {names[0]} from {names[1]} ({duration:g} s; the first record's "
        f"predicted separation {first:.1f})")
    t, u, score, peak = _search(ev, duration, limits["u_max"], seed, say)
    return Design("between", why or f"{names[0]} and {names[1]} are not told apart by the record",
                  t, u, score, first, peak, float(duration), limits, list(names), ev.count,
                  time.perf_counter() - t0)


def design_parameter(data: Data, model: Model, name: str, comparison, scorer, *,
                     duration: float = DEFAULT_DURATION, temperature_limit: float | None = None,
                     pool: Pool | None = None, progress: Progress | None = None, seed: int = 0,
                     why: str = "", coarse: bool = False) -> Design:
    """The profile that best identifies ``name`` (eq. E2): the smallest predicted relative std.

    ``coarse``: holds of :data:`COARSE_HOLD_S` at +-u_max only (the proposal made after every
    diagnosis, a quarter of the evaluations of the full search)."""
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    _check_duration(duration)
    model.index(name)
    limits = _limits(model, temperature_limit)
    channels = tuple(comparison.channels)
    s2, tau = _residual_stats(data, comparison, scorer)
    rate = data.pieces[0].rate
    t_max = limits["temperature_limit"] - T_MARGIN
    ev = _Evaluator(_information_task, (model_spec(model), name), (channels, s2, tau, rate, t_max),
                    pool)
    info_first = _first_record_score(data, model, lambda t, u: ev(t, [u])[0][0])
    say(f"design: identifying {name} ({duration:g} s)")
    t, u, info, peak = (_search(ev, duration, limits["u_max"], seed, say, COARSE_HOLD_S,
                                (-1.0, 1.0)) if coarse else
                        _search(ev, duration, limits["u_max"], seed, say))
    rel = 1.0 / math.sqrt(info) if info > 0 else math.inf
    rel_first = 1.0 / math.sqrt(info_first) if info_first > 0 else math.inf
    return Design("parameter", why or f"{name} is not identifiable from the record", t, u, rel,
                  rel_first, peak, float(duration), limits, [name], ev.count,
                  time.perf_counter() - t0)


def _check_duration(duration: float) -> None:
    if not (math.isfinite(duration) and HOLD_S <= duration <= 3600.0):
        raise ValueError(f"the experiment's duration must be between {HOLD_S:g} s and 3600 s, "
                         f"got {duration!r}")


def _first_record_score(data: Data, model: Model, score: Callable) -> float:
    """The design's score of the first record's own input (its first piece, resampled): its
    drive command, or the command its currents were driven by (a record that logs the currents
    only, as a bag of the driver's samples does)."""
    p = data.pieces[0]
    u_rec = p.u
    if u_rec is None and "currents" in p.inputs:
        u_rec = command_from_currents(*p.inputs["currents"], model.rig_with_values())
    if u_rec is None:
        return math.nan
    t = np.arange(int((p.t[-1] - p.t[0]) * PROFILE_RATE)) / PROFILE_RATE
    u = u_rec[np.searchsorted(p.t - p.t[0], t, side="right") - 1]
    return float(score(t, u))


def propose(data: Data, ladder, *, pool: Pool | None = None, progress: Progress | None = None,
            duration: float | None = None, temperature_limit: float | None = None
            ) -> tuple[dict, dict[str, str]] | None:
    """The next experiment the ladder calls for, or None (module docstring): between the two
    best candidates of the first diagnosis that did not tell them apart, else for the first
    parameter the best model's fit flags as not identifiable. Returns the report's
    ``experiment`` section and the files to write (the profile CSV)."""
    say = progress or (lambda _m: None)
    duration = DEFAULT_DURATION if duration is None else duration
    for rung in ladder.rungs:
        dg = rung.diagnosis
        if dg is None or len(dg.candidates) < 2:
            continue
        a, b = dg.candidates[0], dg.candidates[1]
        if a.delta_bic < BIC_VERDICT and b.delta_bic - a.delta_bic < BIC_MARGIN:
            why = (f"the two best candidates, {a.effect} (delta BIC {a.delta_bic:+.1f}) and "
                   f"{b.effect} ({b.delta_bic:+.1f}), are within {BIC_MARGIN:g} of each other: "
                   "the record does not tell them apart")
            d = design_between(data, a.model, b.model, [a.effect, b.effect],
                               compare_of(data, a.model), dg.scorer, duration=duration,
                               temperature_limit=temperature_limit, pool=pool, progress=say,
                               why=why)
            return d.to_dict("experiment_profile.csv"), {"experiment_profile.csv": d.csv()}
    last = ladder.rungs[-1]
    flagged = [n for n in last.fit.free if not last.fit.identifiable.get(n, True)]
    if not flagged:
        return None
    name = "J" if "J" in flagged else flagged[0]
    why = (f"{name} is not identifiable from the record (the fit's warning: "
           + next((w for w in last.fit.warnings if w.startswith(name + " ")), "flagged") + ")")
    scorer = ladder.scorer if last.diagnosis is None else last.diagnosis.scorer
    d = design_parameter(data, last.fit.model, name, last.comparison, scorer, duration=duration,
                         temperature_limit=temperature_limit, pool=pool, progress=say, why=why,
                         coarse=True)
    return d.to_dict("experiment_profile.csv"), {"experiment_profile.csv": d.csv()}


def compare_of(data: Data, model: Model):
    from .compare import compare
    return compare(data, model)


__all__ = ["DEFAULT_DURATION", "Design", "HOLD_S", "design_between", "design_parameter",
           "propose"]
