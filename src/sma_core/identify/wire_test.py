"""Wire tests: the phase law (and the effects acting on it) fitted to isobaric cycles of one wire.

A wire held at a constant stress and cycled in temperature shows its
martensite fraction through its strain (0 = austenite length at that
stress). The wire-test model::

    T_p    = T, passed through every effect's ``phase_temperature`` hook
             (stress in Pa, reference stress 0: the fitted A_s, A_f, M_s, M_f
             are the zero-stress temperatures)
    xi     = phase law of eq. 4 with branch memory (sma_core.phase), the branch
             changing only when T_p moves more than DEADBAND degC (the files'
             temperature readings wobble by a few tenths)
    strain = xi (eps_L + sigma (1/E_m - 1/E_a))  + thermal part            (W1)

``eps_L`` is the recoverable transformation strain, ``1/E_m - 1/E_a`` the
extra compliance of martensite over austenite (``sigma`` in Pa, ``E_a`` of
the rig) and the thermal part ``-elongation_hook(0, T, xi, 1, T_ref)`` for an
effect with an ``elongation`` hook (thermal expansion; zero in the baseline).
The same effect classes and hook functions as the actuator model are called
(plain Python calls of the hooks, so a user's effect works here unchanged).

The baseline has **one** set of transformation temperatures for every stress.
Held-out figures come from leave-one-file-out cross-validation: each file is
predicted by the model fitted to the other files, and fit % is computed on
those predictions (per file and pooled). Candidates are the effects that have
a hook this model uses (``phase_temperature``, ``elongation``); the others act
on links a wire test does not have (heat balance, shaft) and are listed as
not applicable. BIC as in :mod:`sma_core.identify.scoring` on the pooled
cross-validated residual with its effective sample count.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numba
import numpy as np

from ..effects import CANDIDATES, Effect, EffectLike, Parameter, resolve_effect, resolve_effects
from ..effects.base import PHASE_REFERENCE_STRESS
from ..model import PAPER_PARAMETERS
from ..phase import (
    COOLING,
    HEATING,
    branch_fraction,
    check_transformation_temperatures,
    initial_branch,
    reversal_constants,
)
from ..record import WireExperiment
from ..rig import Rig
from .compare import fit_percent
from .diagnose import BIC_MARGIN, BIC_VERDICT
from .least_squares import forward_difference, solve
from .statistics import integrated_time, least_squares_covariance
from .transform import Transform

#: Hooks the wire-test model uses.
WIRE_HOOKS = ("phase_temperature", "elongation")
#: Temperature change (degC) that reverses the branch of the phase law in a wire test.
DEADBAND = 1.0
#: Reference temperature of the thermal part, degC.
T_REF = 24.0
#: Band starts of the multi-start (A_s, A_f, M_s, M_f), degC, besides the data-driven one.
STARTS = ((68.0, 78.0, 52.0, 42.0), (50.0, 100.0, 80.0, 30.0))
#: The wire-test model's own parameters (eq. W1); the band's are the actuator model's.
WIRE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("eps_L", 0.01, 0.0, 0.1, "-", "recoverable transformation strain (a wire test "
              "starts from the largest strain it shows)"),
    Parameter("compliance", 0.0, -0.1, 0.1, "1/GPa",
              "extra compliance of martensite over austenite, 1/E_m - 1/E_a (Flexinol: 0.02)"),
)
_SPECS = {p.name: p for p in PAPER_PARAMETERS if p.name in ("A_s", "A_f", "M_s", "M_f")}
_SPECS.update({p.name: p for p in WIRE_PARAMETERS})
BASE_NAMES = ("A_s", "A_f", "M_s", "M_f", "eps_L", "compliance")
UNITS = {n: _SPECS[n].unit for n in BASE_NAMES}

Progress = Callable[[str], None]


def applicable(effect: Effect) -> bool:
    """True when the effect acts through a hook of the wire-test model."""
    return any(h in WIRE_HOOKS for h in type(effect).hooks())


@numba.njit(cache=True)
def _deadband_fraction(T, deadband, direction, xi_M, xi_A, A_s, A_f, M_s, M_f, out):
    """xi along T with branch memory; the branch reverses only past ``deadband`` (as PhaseTracker)."""
    T_ref = T[0]
    for k in range(T.shape[0]):
        if abs(T[k] - T_ref) > deadband:
            sign = HEATING if T[k] > T_ref else COOLING
            if sign != direction:
                xi_r, _ = branch_fraction(T_ref, direction, xi_M, xi_A, A_s, A_f, M_s, M_f)
                xi_M, xi_A = reversal_constants(T_ref, xi_r, sign, xi_M, xi_A, A_s, A_f, M_s, M_f)
                direction = sign
            T_ref = T[k]
        out[k], _ = branch_fraction(T[k], direction, xi_M, xi_A, A_s, A_f, M_s, M_f)


def deadband_fraction(T, A_s, A_f, M_s, M_f, deadband: float = DEADBAND) -> np.ndarray:
    """Martensite fraction along ``T`` (degC), from cold, the branch reversing only when T moves
    more than ``deadband`` degC (the logic of :class:`sma_core.phase.PhaseTracker`, compiled)."""
    T = np.ascontiguousarray(T, dtype=float)
    check_transformation_temperatures(A_s, A_f, M_s, M_f)
    direction, xi_M, xi_A = initial_branch(float(T[0]), A_s, A_f, M_s, M_f, None)
    out = np.empty_like(T)
    _deadband_fraction(T, float(deadband), direction, xi_M, xi_A, A_s, A_f, M_s, M_f, out)
    return out


def _call_hook(fn, *args):
    """A hook on arrays: vectorised when it allows, else sample by sample."""
    try:
        out = fn(*args)
        if np.shape(out) == np.shape(args[0]):
            return np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        pass
    n = np.size(args[0])
    bc = [np.broadcast_to(a, (n,)) if np.ndim(a) else a for a in args[:-1]]
    return np.array([fn(*[b[k] if np.ndim(b) else b for b in bc], args[-1]) for k in range(n)])


@dataclasses.dataclass
class WireModel:
    """Baseline wire-test parameters plus effects (values by name, effect params ``"<e>.<p>"``).

    It answers what :class:`~sma_core.identify.transform.Transform` asks of a model (``names``,
    ``index``, ``spec``, ``[name]``, ``effects``, ``with_parameters``), so a wire test is fitted
    in the same coordinates and bounds as a record: the band's bounds are those of
    :data:`sma_core.model.PAPER_PARAMETERS`."""

    effects: tuple[Effect, ...]
    values: dict[str, float]
    E_a: float

    @property
    def names(self) -> tuple[str, ...]:
        return BASE_NAMES + tuple(f"{e.name}.{p.name}" for e in self.effects
                                  for p in type(e).parameters)

    def spec(self, name: str) -> Parameter:
        if name in _SPECS:
            return _SPECS[name]
        for e in self.effects:
            for p in type(e).parameters:
                if name == f"{e.name}.{p.name}":
                    return p
        raise KeyError(f"unknown wire-test parameter {name!r}; the model has {', '.join(self.names)}")

    def index(self, name: str) -> int:
        self.spec(name)
        return self.names.index(name)

    def __getitem__(self, name: str) -> float:
        return float(self.values[name])

    def with_parameters(self, values: dict[str, float]) -> WireModel:
        return dataclasses.replace(self, values=dict(self.values, **values))

    def effect_vector(self, e: Effect) -> np.ndarray:
        return np.array([self.values[f"{e.name}.{p.name}"] for p in type(e).parameters])

    def strain(self, T: np.ndarray, stress_mpa: np.ndarray) -> np.ndarray:
        """Eq. W1 along one test's temperature history."""
        v = self.values
        sigma = np.asarray(stress_mpa, dtype=float) * 1e6
        Tp = np.asarray(T, dtype=float)
        for e in self.effects:
            fn = type(e).hooks().get("phase_temperature")
            if fn is not None:
                Tp = _call_hook(fn, Tp, sigma, PHASE_REFERENCE_STRESS, 0.0, self.effect_vector(e))
        xi = deadband_fraction(Tp, v["A_s"], v["A_f"], v["M_s"], v["M_f"])
        out = xi * (v["eps_L"] + sigma * v["compliance"] * 1e-9)
        for e in self.effects:
            fn = type(e).hooks().get("elongation")
            if fn is not None:
                out = out - _call_hook(fn, np.zeros_like(out), np.asarray(T, float), xi, 1.0,
                                       T_REF, 0.0, self.effect_vector(e))
        return out


@dataclasses.dataclass
class WireFit:
    model: WireModel
    std: dict[str, float]
    cost: float
    predictions: list[np.ndarray]          # cross-validated (held-out) strain per test
    in_sample: list[np.ndarray]            # fitted model's strain per test
    fit_percent: float                     # pooled held-out
    fit_percent_per_test: list[float]
    seconds: float
    #: the solver's status of the fit to every file (:meth:`least_squares.Solution.summary`)
    solver: dict = dataclasses.field(default_factory=dict)

    @property
    def k(self) -> int:
        return len(self.model.names)


def _guess(exp: WireExperiment) -> dict:
    """A data-driven band: where the strain crosses half its range on heating and on cooling."""
    heat, cool, eps = [], [], []
    for w in exp:
        top = int(np.argmax(w.T))
        half = 0.5 * (np.max(w.strain) + np.min(w.strain))
        h = w.T[:top + 1][np.argmin(np.abs(w.strain[:top + 1] - half))]
        c = w.T[top:][np.argmin(np.abs(w.strain[top:] - half))]
        heat.append(h)
        cool.append(c)
        eps.append(np.max(w.strain))
    h, c = float(np.median(heat)), float(np.median(cool))
    return {"A_s": h - 10.0, "A_f": h + 10.0, "M_s": c + 10.0, "M_f": c - 10.0,
            "eps_L": float(np.median(eps)), "compliance": 0.0}


def _fit_tests(tests, model: WireModel, starts: Sequence[dict], scale: float):
    """Eq. W1 fitted to ``tests`` from each start (the suite's least-squares core, in the
    coordinates of :class:`~sma_core.identify.transform.Transform`); the best fit, its cost,
    the Transform and the solution."""
    tf = Transform(model, model.names)

    def res(z):
        m = tf.to_model(z)
        return np.concatenate([(m.strain(w.T, w.stress) - w.strain) / scale for w in tests])

    best = None
    for s in starts:
        z0 = tf.coordinates(model.with_parameters(dict(model.values, **s)))
        r = solve(res, z0, tf.lower, tf.upper, max_nfev=200)
        if best is None or r.cost < best.cost:
            best = r
    return tf.to_model(best.x), float(best.cost), tf, best


def fit_wire(exp: WireExperiment, effects: Sequence[EffectLike] = (), *, rig: Rig | None = None,
             start: dict | None = None, cross_validate: bool = True) -> WireFit:
    """Fit eq. W1 (with ``effects``) to every test of ``exp`` together; cross-validate by file."""
    t0 = time.perf_counter()
    rig = rig or Rig()
    effs = tuple(resolve_effects(effects))
    for e in effs:
        if not applicable(e):
            raise ValueError(f"effect {e.name!r} has no hook the wire-test model uses "
                             f"({', '.join(WIRE_HOOKS)})")
    values = dict(_guess(exp))
    for e in effs:
        for p in type(e).parameters:
            values[f"{e.name}.{p.name}"] = p.null if p.null is not None else p.default
    model = WireModel(effs, values, rig.E_a)
    tests = list(exp)
    scale = float(np.std(np.concatenate([w.strain for w in tests])))
    starts = [{}] + [dict(zip(("A_s", "A_f", "M_s", "M_f"), s)) for s in STARTS]
    if start:
        starts.insert(0, dict(start))
    if effs:
        starts += [dict(s, **{f"{e.name}.{p.name}": p.default for e in effs
                              for p in type(e).parameters}) for s in starts[:2]]
    fitted, cost, tf, res = _fit_tests(tests, model, starts, scale)
    # uncertainty: cov = s^2 (J^T J)^-1 tau in the coordinates, mapped to the parameters
    J = res.jac
    if J is None:
        J = forward_difference(lambda z: np.concatenate(
            [(tf.to_model(z).strain(w.T, w.stress) - w.strain) / scale for w in tests]),
            res.x, res.fun, tf.upper)
    r = res.fun
    tau = integrated_time(r)
    s2 = float(r @ r) / max(r.size - J.shape[1], 1)
    cov, _ = least_squares_covariance(J, s2 * tau)
    D = tf.jacobian(res.x)
    std = dict(zip(tf.free, np.sqrt(np.maximum(np.diag(D @ cov @ D.T), 0.0)).tolist()))
    inside = [fitted.strain(w.T, w.stress) for w in tests]
    preds = inside
    if cross_validate and len(tests) > 2:
        preds = []
        for k, w in enumerate(tests):
            rest = tests[:k] + tests[k + 1:]
            mk, _, _, _ = _fit_tests(rest, fitted, [{}], scale)
            preds.append(mk.strain(w.T, w.stress))
    fp = fit_percent(np.concatenate([w.strain for w in tests]), np.concatenate(preds))
    per = [fit_percent(w.strain, p) for w, p in zip(tests, preds)]
    return WireFit(fitted, std, cost, preds, inside, fp, per, time.perf_counter() - t0,
                   res.summary())


def _bic(exp: WireExperiment, f: WireFit, n_eff: float) -> float:
    y = np.concatenate([w.strain for w in exp])
    e = y - np.concatenate(f.predictions)
    return float(n_eff * math.log(float(e @ e) / e.size) + f.k * math.log(n_eff))


def _regimes(exp: WireExperiment, f: WireFit) -> list[dict]:
    """Error by branch, band, stress level (held-out predictions)."""
    y = np.concatenate([w.strain for w in exp])
    e = y - np.concatenate(f.predictions)
    T = np.concatenate([w.T for w in exp])
    heating = np.concatenate([np.arange(len(w)) <= int(np.argmax(w.T)) for w in exp])
    stress = np.concatenate([np.full(len(w), w.nominal_stress) for w in exp])
    v = f.model.values
    band = np.where(heating, (T > v["A_s"]) & (T < v["A_f"]), (T > v["M_f"]) & (T < v["M_s"]))
    med = float(np.median(exp.stress_levels()))
    masks = {"heating": heating, "cooling": ~heating, "high_load": stress > med,
             "low_load": stress < med}
    for w in exp:
        masks[f"stress_{w.nominal_stress:.0f}MPa"] = stress == w.nominal_stress
    if f.model.effects == ():
        masks["inside_band"] = band
        masks["outside_band"] = ~band
    total = float(e @ e)
    rows = []
    for name, m in masks.items():
        if m.sum() < 5:
            continue
        fp = fit_percent(y[m], y[m] - e[m])
        rows.append({"region": name, "channel": "strain",
                     "fit_percent": fp if math.isfinite(fp) else None,
                     "share_of_error": float(e[m] @ e[m]) / total if total > 0 else 0.0,
                     "share_of_time": float(m.mean()), "samples": int(m.sum())})
    rows.sort(key=lambda r: -(r["share_of_error"] - r["share_of_time"]))
    return rows


def _physical(f: WireFit) -> dict:
    out = {}
    for e in f.model.effects:
        if e.name == "stress_dependent_transformation":
            s = f.model.values[f"{e.name}.shift"]
            sd = f.std.get(f"{e.name}.shift", math.nan)
            out["shift_degC_per_MPa"] = {"value": s, "std": sd}
            if s > 0:
                out["stress_rate_MPa_per_degC"] = {
                    "value": 1.0 / s, "std": sd / s ** 2,
                    "literature": [6.5, 10.0],
                    "text": (f"1/shift = {1 / s:.2f} +- {sd / s ** 2:.2f} MPa/degC; the literature "
                             "gives 6.5-10 MPa/degC for NiTi")}
    return out


def diagnose_wire(exp: WireExperiment, *, effects: Sequence[EffectLike] = (),
                  candidates: Sequence[EffectLike] | None = None,
                  progress: Progress | None = None, max_steps: int = 2) -> dict:
    """Fit the baseline, rank the applicable candidates, add the verdict, repeat; a report dict."""
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    current = [resolve_effect(e) for e in effects]
    pool = [resolve_effect(c) for c in (candidates if candidates is not None else CANDIDATES)]
    not_applicable = [e.name for e in pool if not applicable(e)]
    pool = [e for e in pool if applicable(e)]
    say(f"wire test: {len(exp)} file(s); candidates with a wire-test hook: "
        f"{', '.join(e.name for e in pool)}")
    ladder, diagnoses, fits = [], [], []
    base = fit_wire(exp, current)
    y = np.concatenate([w.strain for w in exp])
    n_eff = y.size / integrated_time(y - np.concatenate(base.predictions))
    for step in range(max_steps + 1):
        fits.append(base)
        b0 = _bic(exp, base, n_eff)
        ladder.append({"step": step, "effects": [e.name for e in current],
                       "added": current[-1].name if step else None,
                       "parameters": dict(base.model.values),
                       "fit_percent": {"strain": base.fit_percent}, "bic": b0, "k": base.k})
        say(f"rung {step}: {[e.name for e in current] or 'baseline'}: held-out fit "
            f"{base.fit_percent:.2f} %")
        rows = []
        for e in pool:
            if e.name in {c.name for c in current}:
                continue
            f = fit_wire(exp, current + [e])
            b = _bic(exp, f, n_eff)
            rows.append((e, f, b - b0))
            say(f"  {e.name}: held-out fit {f.fit_percent:.2f} %, delta BIC {b - b0:+.1f}")
        rows.sort(key=lambda r: r[2])
        cands = []
        for rank, (e, f, d) in enumerate(rows, start=1):
            phys = _physical(f)
            ev = (f"adding {e.name} moves the cross-validated strain fit from {base.fit_percent:.2f} % "
                  f"to {f.fit_percent:.2f} %; delta BIC {d:+.1f}")
            if "stress_rate_MPa_per_degC" in phys:
                ev += "; " + phys["stress_rate_MPa_per_degC"]["text"]
            sig = type(e).signature
            cands.append({"effect": e.name, "rank": rank, "fit_percent": {"strain": f.fit_percent},
                          "fit_gain": {"strain": f.fit_percent - base.fit_percent},
                          "delta_bic": d, "k": f.k, "evidence": ev + ".",
                          "signature_present": bool(sig.link == "phase" and d < BIC_VERDICT),
                          "parameters": {n: f.model.values[n] for n in f.model.names
                                         if n.startswith(e.name + ".")},
                          "physical": phys, "_fit": f})
        if cands and cands[0]["delta_bic"] < BIC_VERDICT and cands[0]["fit_gain"]["strain"] > 0:
            margin = cands[1]["delta_bic"] - cands[0]["delta_bic"] if len(cands) > 1 else math.inf
            verdict = {"missing_effect": cands[0]["effect"],
                       "confidence": "high" if margin >= BIC_MARGIN else "medium",
                       "reason": cands[0]["evidence"], "delta_bic": cands[0]["delta_bic"]}
        else:
            verdict = {"missing_effect": None, "confidence": "high" if not cands or
                       cands[0]["delta_bic"] > 0 else "medium",
                       "reason": "no applicable candidate is worth its parameters"}
        diagnoses.append({"candidates": cands, "verdict": verdict, "regimes": _regimes(exp, base)})
        ladder[-1]["verdict"] = verdict
        name = verdict["missing_effect"]
        if name is None or step == max_steps:
            break
        chosen = next(c for c in cands if c["effect"] == name)
        current = current + [resolve_effect(name)]
        base = chosen["_fit"]
    for i in range(1, len(ladder)):
        ladder[i]["delta_bic"] = ladder[i]["bic"] - ladder[i - 1]["bic"]
    ladder[0]["delta_bic"] = None
    first = diagnoses[0]
    f0 = fits[0]
    report = {
        "report_version": 1, "mode": "wire_test",
        "record": ", ".join(Path(s).name for s in exp.sources),
        "segments": {"text": "leave-one-file-out cross-validation: each file is predicted by the "
                             "model fitted to the other files; every reported figure is computed on "
                             "those predictions", "files": list(exp.sources),
                     "stress_levels_MPa": exp.stress_levels().tolist()},
        "channels": ["strain"],
        "baseline": {"effects": [resolve_effect(x).name for x in effects],
                     "parameters": dict(f0.model.values),
                     "fit_percent": {"strain": f0.fit_percent},
                     "fit_percent_per_file": dict(zip(exp.sources, f0.fit_percent_per_test)),
                     "bic": ladder[0]["bic"], "k": f0.k,
                     "uncertainty": {n: {"value": f0.model.values[n], "std": f0.std.get(n),
                                         "unit": UNITS.get(n, ""), "identifiable": True}
                                     for n in f0.model.names},
                     "solver": f0.solver,
                     "warnings": [] if f0.solver.get("converged", True) else [
                         f"the fit stopped at its evaluation budget before converging (scipy "
                         f"status {f0.solver['status']}: {f0.solver['message']})"]},
        "where_it_fails": first["regimes"],
        "summary": [f"strain: {r['share_of_error']:.0%} of the error in '{r['region']}' "
                    f"({r['share_of_time']:.0%} of the samples)" for r in first["regimes"][:3]],
        "candidates": [{k: v for k, v in c.items() if k != "_fit"} for c in first["candidates"]],
        "candidates_not_applicable": not_applicable,
        "verdict": first["verdict"],
        "ladder": ladder,
        "physical_values": _physical(fits[-1]),
        "final_parameters": {n: {"value": fits[-1].model.values[n], "std": fits[-1].std.get(n)}
                             for n in fits[-1].model.names},
        "bic_method": {"formula": "n_eff ln(RSS/n) + k ln(n_eff), pooled cross-validated residual",
                       "n": int(y.size), "n_eff": n_eff, "verdict_threshold": BIC_VERDICT},
        "seconds": time.perf_counter() - t0,
    }
    for c in report["candidates"]:
        c["signature"] = {"link": "phase", "present": c["signature_present"]}
    report["_fits"] = fits
    return report


def plot_wire(directory: Path, exp: WireExperiment, fits: list[WireFit], ladder: list[dict]) -> list[str]:
    from .plots import _save, subplots
    names = []
    n = len(exp)
    fig, axes = subplots(1, n, figsize=(3.2 * n, 3.6), sharey=True, squeeze=False)
    order = np.argsort(exp.stress_levels())
    for ax, k in zip(axes[0], order):
        w = exp[k]
        ax.plot(w.T, w.strain * 100, color="k", lw=1, label="measured")
        ax.plot(w.T, fits[0].predictions[k] * 100, color="tab:red", lw=1,
                label=f"baseline ({fits[0].fit_percent_per_test[k]:.1f} %)")
        if len(fits) > 1:
            ax.plot(w.T, fits[-1].predictions[k] * 100, color="tab:blue", ls="--", lw=1,
                    label=f"+ {', '.join(e.name for e in fits[-1].model.effects)} "
                          f"({fits[-1].fit_percent_per_test[k]:.1f} %)")
        ax.set_title(f"{w.nominal_stress:.0f} MPa", fontsize=10)
        ax.set_xlabel("T [degC]")
        ax.legend(fontsize=6, loc="upper right")
    axes[0, 0].set_ylabel("strain [%]")
    fig.suptitle("Isobaric cycles: measured strain and the model's cross-validated prediction "
                 "(each file predicted by the fit to the other files)", fontsize=10)
    _save(fig, directory / "wire_compare.png")
    names.append("wire_compare.png")
    fig, ax = subplots(figsize=(6, 3.5))
    labels = ["baseline" if not r["added"] else f"+ {r['added']}" for r in ladder]
    ax.plot(range(len(ladder)), [100 - r["fit_percent"]["strain"] for r in ladder], marker="o")
    ax.set_yscale("log")
    ax.set_xticks(range(len(ladder)), labels, fontsize=8)
    ax.set_ylabel("100 - fit % (cross-validated), log")
    ax.set_title("The error falls as the effect is added", fontsize=10)
    _save(fig, directory / "ladder.png")
    names.append("ladder.png")
    return names


def wire_report(exp: WireExperiment, out_dir, *, effects: Sequence[EffectLike] = (),
                progress: Progress | None = None, fraction: float | None = None,
                candidates: Sequence[EffectLike] | None = None, max_steps: int = 2) -> dict:
    """Diagnose a wire experiment (:func:`diagnose_wire`: ``candidates``, ``max_steps``) and
    write the report directory (atomically); the report dict."""
    from .report import clean, write_report
    rep = diagnose_wire(exp, effects=effects, candidates=candidates, progress=progress,
                        max_steps=max_steps)
    fits = rep.pop("_fits")
    from .wire_gap import wire_gap
    gap = wire_gap(exp, fits[-1], list(fits[-1].model.effects))
    rep["verdict"]["not_in_catalogue"] = gap["not_in_catalogue"]
    rep["where_the_error_lives"] = gap
    rep["discovery"], rep["experiment"], files = None, None, {}
    if gap["not_in_catalogue"]:
        import tempfile

        from .wire_gap import wire_discovery
        with tempfile.TemporaryDirectory(prefix="sma-wire-terms-") as tmp:
            rep["discovery"], src = wire_discovery(exp, fits[-1], rep["bic_method"]["n_eff"],
                                                   rep["ladder"][-1]["bic"], tmp, progress)
        if src is not None:
            files["discovered.py"] = src
    ladder = rep["ladder"]
    write_report(out_dir, rep, None, extra_figures=lambda d: plot_wire(d, exp, fits, ladder),
                 files=files)
    return clean(rep)


__all__ = ["DEADBAND", "WireFit", "WireModel", "applicable", "diagnose_wire", "fit_wire",
           "plot_wire", "wire_report"]
