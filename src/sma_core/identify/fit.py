"""The fitter: free-run simulation error, bounded least squares, staged and multi-start.

The objective is the free-run simulation error of the fit segment (see
:mod:`sma_core.identify.problem`): the model is simulated from the record's
inputs and initial state and compared with every measured output, channel by
channel scaled by its standard deviation,

    min_z  1/2 sum_k sum_c ((y_c[k] - yhat_c[k](p(z))) / s_c)^2,   z in a box,

solved by scipy's trust-region-reflective ``least_squares`` (bounds), with a
forward-difference Jacobian whose columns are computed in parallel
(:mod:`sma_core.identify.parallel`). ``p(z)`` is the reparametrisation of
:mod:`sma_core.identify.transform` (band ends as lower end + width, so
``A_s < A_f`` and ``M_f < M_s`` always hold; log10 for wide positive ranges).

The fit is **staged**, as the source paper identified its model, so that a
poor start does not decide the answer:

1. ``thermal``: the heat-balance parameters on the measured temperatures
   (free-run from the currents);
2. ``phase``: the transformation temperatures on the angle (and torque), the
   phase law and mechanics driven by the *measured* temperatures (so a thermal
   error cannot pull the band); multi-start: several bands, times a grid of
   every phase-law effect parameter (:data:`GRID_FRACTIONS`), each evaluated
   by one simulation, the best :data:`LOCAL_STARTS` given a short fit, the
   best of those continued;
3. ``mechanics``: inertia, damping and the tension/mechanics parameters, again
   temperature-driven;
4. ``joint``: everything free together on the free-run error of every channel.

Without measured temperatures stages 2-3 run free-run and stage 1 is skipped.

Uncertainty: at the optimum, ``cov(z) = s^2 (J^T J)^-1 tau`` with ``s^2`` the
residual variance and ``tau`` the residual's integrated autocorrelation time
(:func:`sma_core.identify.statistics.integrated_time`: correlated residuals
carry fewer independent samples), mapped to the parameters with the
reparametrisation's Jacobian. A parameter whose standard deviation exceeds
:data:`UNIDENTIFIABLE_REL_STD` of its value (or of its range when the value is
0), or that lies along a near-null direction of ``J``, is reported as not
identifiable from the record.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..model import Model
from ..rig import RIG_KEYS
from .least_squares import Prior, Solution, forward_difference, solve
from .parallel import Pool, model_spec, worker_data, worker_model
from .problem import Data
from .progress import Batch
from .rig_prior import RigPrior, residual_weight, rig_prior
from .statistics import least_squares_covariance
from .transform import Transform

#: A parameter whose standard deviation exceeds this share of its value is not identifiable.
UNIDENTIFIABLE_REL_STD = 0.5
#: Singular values below this share of the largest mark near-null directions of the Jacobian
#: (its columns scaled to unit norm: :func:`~sma_core.identify.statistics.least_squares_covariance`).
NULL_DIRECTION = 1e-4
#: The rig prior's weight (R1) is renewed from the solution's residual while it falls under
#: this fraction of the one solved with ...
REWEIGHT = 0.8
#: ... at most this many times per solve.
REWEIGHTS = 3
#: Rig constants that set the heat balance (stage "thermal").
THERMAL_RIG = frozenset({"C", "R", "h", "c_p", "rho", "T_amb", "T_tablet", "i_bias", "i_gain",
                         "wire_diameter", "u_max"})
PHASE_BASE = frozenset({"A_s", "A_f", "M_s", "M_f"})
#: Starting bands of the phase stage's multi-start (A_s, A_f, M_s, M_f), degC, besides the model's.
PHASE_STARTS = (
    (62.23, 143.0, 107.49, 29.86),  # the paper's identified band
    (68.0, 78.0, 52.0, 42.0),     # Flexinol 70 degC wire, datasheet (shared/spec/model.md)
    (50.0, 110.0, 80.0, 30.0),    # a wide band in the middle of the range
    (80.0, 130.0, 100.0, 50.0),   # a high band
)

#: Local fits of the phase stage's multi-start (the best of the evaluated starts).
LOCAL_STARTS = 4
#: Grid of an effect parameter in the phase stage's multi-start: shares of its coordinate box
#: (linear coordinates), or this many points evenly in log10 (log coordinates).
GRID_FRACTIONS = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7])
GRID_POINTS = 7
#: Band starts fitted per grid value of the profile (the best by their first evaluation).
PROFILE_STARTS = 2

Progress = Callable[[str], None]


def stage_of(model: Model, name: str) -> str:
    """Which stage a parameter belongs to: ``thermal``, ``phase`` or ``mechanics``.

    The phase stage fits the temperature-to-angle map (the measured temperatures drive
    it), so an effect on the phase law *or on the tension* belongs there with the band:
    both set how a temperature turns into a pull on the shaft."""
    if name in PHASE_BASE:
        return "phase"
    if name in THERMAL_RIG:
        return "thermal"
    if name in RIG_KEYS or name in ("J", "c"):
        return "mechanics"
    effect = next((e for e in model.effects if name.startswith(e.name + ".")), None)
    if effect is None:
        return "mechanics"
    sig = type(effect).signature
    if sig.link in ("heat", "temperature"):
        return "thermal"
    if sig.link in ("phase", "tension"):
        return "phase"
    if sig.link == "sensor":
        return "thermal" if set(sig.channels) <= {"T_a", "T_b"} else "mechanics"
    return "mechanics"


@dataclasses.dataclass
class FitResult:
    """A fitted model and what is known about its parameters.

    ``model``: the fitted model; ``free``: the fitted parameters; ``std``:
    their standard deviations (same units); ``correlation``: their correlation
    matrix; ``identifiable``: name -> bool; ``warnings``: sentences naming
    every parameter the record does not determine, and every stage that stopped at its
    evaluation budget; ``stages``: per stage, its free parameters, cost before and after (its
    objective: the data term and the rig prior), evaluations, seconds and the solver's
    ``status``, ``converged`` and ``message``; ``cost``: 1/2 the sum of squared scaled
    fit-segment residuals (the data term); ``n_residuals``.
    """

    model: Model
    free: tuple[str, ...]
    std: dict[str, float]
    correlation: np.ndarray
    identifiable: dict[str, bool]
    warnings: list[str]
    stages: list[dict]
    cost: float
    n_residuals: int
    seconds: float
    nfev: int
    tau: float = 1.0

    @property
    def converged(self) -> bool:
        """True when every stage stopped on a tolerance, none at its evaluation budget."""
        return all(s.get("converged", True) for s in self.stages)

    def parameters(self) -> dict[str, float]:
        return {n: self.model[n] for n in self.free}

    def table(self) -> list[dict]:
        """One row per free parameter: value, std, unit, identifiable."""
        rows = []
        for n in self.free:
            spec = self.model.spec(n)
            rows.append({"name": n, "value": self.model[n], "std": self.std.get(n, math.nan),
                         "unit": spec.unit, "identifiable": self.identifiable.get(n, False)})
        return rows


# ---------------------------------------------------------------------------
# worker tasks (module level so the pool can pickle them)

_TRANSFORMS: dict = {}


def _transform(spec: tuple, free: tuple[str, ...], anchor: float | None = None) -> Transform:
    key = (repr(spec[0]), spec[1], spec[2], free, anchor)
    tf = _TRANSFORMS.get(key)
    if tf is None:
        if len(_TRANSFORMS) > 64:
            _TRANSFORMS.clear()
        tf = Transform(worker_model(spec), free, anchor)
        _TRANSFORMS[key] = tf
    return tf


def _residual_task(spec, free, anchor, channels, forced, z):
    tf = _transform(spec, free, anchor)
    return worker_data().residuals(tf.to_model(z), channels, forced=forced)


def _local_fit_task(spec, free, anchor, channels, forced, z0, max_nfev):
    tf = _transform(spec, free, anchor)
    obj = _Objective(worker_data(), tf, channels, forced, None)
    res = obj.solve(z0, max_nfev)
    return res.x, float(res.cost), int(obj.nfev)


def _stages_solver(res: FitResult) -> dict:
    """One solver summary for a staged fit: converged when every stage converged."""
    bad = [s for s in res.stages if not s.get("converged", True)]
    return {"status": bad[0]["status"] if bad else 1, "converged": not bad,
            "message": ("; ".join(f"{s['stage']}: {s['message']}" for s in bad) if bad
                        else "every stage converged"),
            "stages": {s["stage"]: s.get("status") for s in res.stages}}


def _staged_task(spec, free, max_nfev):
    """A whole staged, multi-start fit in a worker (no pool inside); returns (values, cost,
    solver summary)."""
    res = fit(worker_data(), worker_model(spec), free, pool=None, max_nfev=max_nfev,
              uncertainty=False)
    return res.model.values, float(res.cost), _stages_solver(res)


# ---------------------------------------------------------------------------

class _Objective:
    """Residual function of one stage and the parallel columns of its Jacobian, solved by the
    suite's one least-squares core (:func:`sma_core.identify.least_squares.solve`).

    ``prior``: an extra residual block on ``z`` (:data:`~sma_core.identify.least_squares.Prior`);
    by default the tolerances of the free rig constants (:mod:`sma_core.identify.rig_prior`,
    weighted from the residual, renewed at the solution: :meth:`solve`). It enters the solved cost and the
    Jacobian, not the reported ``cost`` (the data term)."""

    def __init__(self, data: Data, tf: Transform, channels, forced: bool, pool: Pool | None,
                 prior: Prior | None = None):
        self.data = data
        self.tf = tf
        self.channels = tuple(channels)
        self.forced = forced
        self.prior = prior
        self.pool = pool if pool is not None and pool.parallel else None
        self.spec = model_spec(tf.model) if self.pool is not None else None
        if self.spec is None:
            self.pool = None
        self.nfev = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self.used_prior: Prior | None = None

    def fun(self, z: np.ndarray) -> np.ndarray:
        if self._last is not None and np.array_equal(self._last[0], z):
            return self._last[1]
        r = self.data.residuals(self.tf.to_model(z), self.channels, forced=self.forced)
        self.nfev += 1
        self._last = (np.array(z, copy=True), r)
        return r

    def columns(self, points) -> list[np.ndarray]:
        """The residual at each of ``points`` (in the pool when there is one)."""
        self.nfev += len(points)
        if self.pool is not None:
            return self.pool.map(_residual_task, [(self.spec, self.tf.free, self.tf.anchor,
                                                   self.channels, self.forced, p) for p in points])
        return [self.data.residuals(self.tf.to_model(p), self.channels, forced=self.forced)
                for p in points]

    def jac(self, z: np.ndarray) -> np.ndarray:
        return forward_difference(self.fun, z, self.fun(z), self.tf.upper, columns=self.columns)

    @property
    def blocks(self) -> int:
        """Parts of the residual vector (one per channel and segment)."""
        return len(self.channels) * len(self.data.pieces)

    def solve(self, z0: np.ndarray, max_nfev: int | None = None) -> Solution:
        """Solve from ``z0``. The default prior's weight (R1) is the residual's where the solve
        starts; a start far from the fit overweights it, so while the weight at the solution is
        under :data:`REWEIGHT` of the one solved with, the solve is repeated from there with it
        (at most :data:`REWEIGHTS` times)."""
        prior = self.prior
        if prior is not None:
            self.used_prior = prior
            return solve(self.fun, z0, self.tf.lower, self.tf.upper, max_nfev=max_nfev,
                         columns=self.columns, prior=prior)
        z0 = np.clip(np.asarray(z0, dtype=float), self.tf.lower, self.tf.upper)
        prior = rig_prior(self.tf, self.fun(z0), self.blocks)
        self.used_prior = prior
        res = solve(self.fun, z0, self.tf.lower, self.tf.upper, max_nfev=max_nfev,
                    columns=self.columns, prior=prior)
        nfev, njev, evaluations = res.nfev, res.njev, res.evaluations
        for _ in range(REWEIGHTS):
            if prior is None:
                break
            w = residual_weight(res.fun, self.blocks)
            if w >= REWEIGHT * prior.weight:
                break
            prior = RigPrior(self.tf, w)
            self.used_prior = prior
            res = solve(self.fun, res.x, self.tf.lower, self.tf.upper, max_nfev=max_nfev,
                        columns=self.columns, prior=prior)
            nfev, njev, evaluations = nfev + res.nfev, njev + res.njev, evaluations + res.evaluations
        return dataclasses.replace(res, nfev=nfev, njev=njev, evaluations=evaluations)

    def prior_cost(self, z: np.ndarray) -> float:
        """1/2 the prior block's sum of squares at ``z`` (of the last solve's prior)."""
        if self.used_prior is None:
            return 0.0
        r = self.used_prior(np.clip(np.asarray(z, dtype=float), self.tf.lower, self.tf.upper))[0]
        return 0.5 * float(r @ r)


def _uncertainty(tf: Transform, z: np.ndarray, J: np.ndarray, r: np.ndarray, data: Data,
                 channels: Sequence[str]):
    """Standard deviations, correlations and identifiability of the free parameters (given
    the record and the rig constants' tolerances: their prior rows join ``J``)."""
    m, n = J.shape
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    # residual correlation: tau of each channel's block, averaged (samples of the decimated
    # series); the prior rows (R1) carry the weight sqrt(s2 tau), so cov_z = s2 tau (J^T J)^-1
    # below is the posterior covariance
    w = residual_weight(r, len(channels) * len(data.pieces))
    tau = max(w * w / max(float(r @ r) / max(m, 1), 1e-300), 1.0)
    prior = RigPrior(tf, w)
    if prior:
        J = np.vstack([J, prior(z)[1]])
    D = tf.jacobian(z)
    values = tf.values(z)
    p = np.array([values[nm] for nm in tf.free])
    cov_z, null = least_squares_covariance(J, s2 * tau, NULL_DIRECTION)
    cov_p = D @ cov_z @ D.T
    std = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_p / np.outer(std, std)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    in_null = set()
    for v in null:
        for j in np.flatnonzero(np.abs(v) > 0.3):
            in_null.add(tf.free[j])
    identifiable, notes = {}, []
    for j, name in enumerate(tf.free):
        spec = tf.model.spec(name)
        ref = abs(p[j]) if p[j] != 0 else (spec.upper - spec.lower)
        rel = std[j] / ref if ref > 0 else math.inf
        ok = rel <= UNIDENTIFIABLE_REL_STD and name not in in_null
        identifiable[name] = bool(ok)
        if not ok:
            why = ("it lies along a direction the record does not move (near-null singular "
                   "direction of the Jacobian)" if name in in_null else
                   f"its standard deviation is {rel:.0%} of its value")
            notes.append(f"{name} = {p[j]:.4g} {spec.unit} is not identifiable from this record: "
                         f"{why}; treat it as assumed, not measured")
    for i in range(len(tf.free)):
        for j in range(i + 1, len(tf.free)):
            if abs(corr[i, j]) > 0.99 and identifiable[tf.free[i]] and identifiable[tf.free[j]]:
                notes.append(f"{tf.free[i]} and {tf.free[j]} are correlated ({corr[i, j]:+.3f}): "
                             "the record determines a combination of them better than each")
    return dict(zip(tf.free, std.tolist())), corr, identifiable, notes, tau


@dataclasses.dataclass
class Uncertainty:
    """What the record says about the free parameters at one model: ``std`` (same units),
    ``correlation``, ``identifiable`` (name -> bool), ``warnings`` (a sentence per parameter the
    record does not determine), ``tau`` (the residual's integrated autocorrelation time,
    samples), ``cost`` (1/2 the sum of squared scaled fit-segment residuals), ``n_residuals`` and
    ``nfev`` (simulations spent)."""

    std: dict[str, float]
    correlation: np.ndarray
    identifiable: dict[str, bool]
    warnings: list[str]
    tau: float
    cost: float
    n_residuals: int
    nfev: int


def _at(data: Data, model: Model, free: Sequence[str], anchor: float | None, pool: Pool | None,
        jacobian: bool = True) -> Uncertainty:
    tf = Transform(model, tuple(free), anchor)
    obj = _Objective(data, tf, data.channels, False, pool)
    z = tf.coordinates()
    r = obj.fun(z)
    if jacobian and tf.free:
        std, corr, ident, notes, tau = _uncertainty(tf, z, obj.jac(z), r, data, data.channels)
    else:
        std, corr, ident, notes, tau = ({}, np.eye(len(tf.free)), {n: True for n in tf.free}, [],
                                        1.0)
    return Uncertainty(std=std, correlation=corr, identifiable=ident, warnings=notes, tau=tau,
                       cost=0.5 * float(r @ r), n_residuals=int(r.size), nfev=int(obj.nfev))


def uncertainty(data: Data, model: Model, free: Sequence[str], *,
                pool: Pool | None = None) -> Uncertainty:
    """The uncertainty of ``free`` at ``model`` (taken as the optimum), as :func:`fit` reports
    it for its result: ``cov(z) = s^2 tau (J^T J)^-1`` on the fit segment of ``data``, the rig
    constants' prior rows (R1) joining ``J``, mapped to the parameters. One Jacobian: one
    simulation per free parameter and one at ``model`` (in parallel on ``pool``).

    For a model fitted elsewhere, e.g. a diagnosis candidate's refit
    (:attr:`sma_core.identify.diagnose.Candidate.free`), which is scored without it."""
    for name in free:
        model.index(name)
    return _at(data, model, tuple(dict.fromkeys(free)), phase_anchor(data, model), pool)


def _local_fits(data, tf, cands, chans, forced, pool, nfev=8):
    """Short fits from each start; returns [(z, cost, evaluations)]."""
    spec = model_spec(tf.model)
    if pool is not None and pool.parallel and spec is not None:
        return pool.map(_local_fit_task, [(spec, tf.free, tf.anchor, chans, forced, z, nfev)
                                          for z in cands])
    out = []
    for z in cands:
        o = _Objective(data, tf, chans, forced, None)
        res = o.solve(z, nfev)
        out.append((res.x, float(res.cost), o.nfev))
    return out


def _costs(data, tf, cands, chans, forced, pool) -> list[float]:
    spec = model_spec(tf.model)
    if pool is not None and pool.parallel and spec is not None:
        rs = pool.map(_residual_task, [(spec, tf.free, tf.anchor, chans, forced, z) for z in cands])
    else:
        rs = [data.residuals(tf.to_model(z), chans, forced=forced) for z in cands]
    # a start whose simulation runs away costs inf (its residuals overflow the square sum)
    with np.errstate(over="ignore"):
        return [0.5 * float(r @ r) for r in rs]


def _multistart(data, tf: Transform, z0, starts, chans, forced, pool):
    """The phase stage's multi-start; returns (best z, number of starts, evaluations).

    Band starts: the current band and each of ``starts``, every one evaluated
    by one simulation. Without effect parameters the best :data:`LOCAL_STARTS`
    get a short local fit. With an effect parameter (a phase-law effect) the
    search is a profile over it: for each value of its grid
    (:data:`GRID_FRACTIONS`) the band alone is fitted from the
    :data:`PROFILE_STARTS` best band starts, then the best profiles get a
    short fit of everything.
    """
    used = 0
    bands = [z0] + [tf.with_band(z0, s) for s in starts]
    effect_k = [k for k, c in enumerate(tf.coords) if "." in c.name and c.kind in ("linear", "log")]
    if not effect_k:
        costs = _costs(data, tf, bands, chans, forced, pool)
        used += len(bands)
        cands = [bands[i] for i in np.argsort(costs)[:LOCAL_STARTS]]
        out = _local_fits(data, tf, cands, chans, forced, pool)
        used += sum(o[2] for o in out)
        return min(out, key=lambda o: o[1])[0], len(bands), used
    k = effect_k[0]
    c = tf.coords[k]
    grid = (np.linspace(tf.lower[k], tf.upper[k], GRID_POINTS) if c.kind == "log"
            else tf.lower[k] + (tf.upper[k] - tf.lower[k]) * GRID_FRACTIONS)
    band_names = [n for n in tf.free if n in PHASE_BASE]
    profiles = []
    for g in grid:
        zs = [z.copy() for z in bands]
        for z in zs:
            z[k] = g
        costs = _costs(data, tf, zs, chans, forced, pool)
        used += len(zs)
        for i in np.argsort(costs)[:PROFILE_STARTS]:
            tfb = Transform(tf.to_model(zs[i]), band_names)
            (zb, cost, n), = _local_fits(data, tfb, [tfb.coordinates()], chans, forced, None, 6)
            used += n
            profiles.append((cost, tf.coordinates(tfb.to_model(zb))))
    profiles.sort(key=lambda p: p[0])
    out = _local_fits(data, tf, [p[1] for p in profiles[:2]], chans, forced, pool)
    used += sum(o[2] for o in out)
    return min(out, key=lambda o: o[1])[0], len(grid) * len(bands), used


def fit(data: Data, model: Model, free: Sequence[str] | None = None, *, staged: bool = True,
        multistart: bool = True, pool: Pool | None = None, progress: Progress | None = None,
        max_nfev: int = 60, uncertainty: bool = True) -> FitResult:
    """Fit the free parameters of ``model`` to the fit segment of ``data``.

    Parameters
    ----------
    data : :class:`~sma_core.identify.problem.Data` (a record cut into fit / held-out segments).
    model : the start model (its values start the fit; its effects are part of the model).
    free : names to fit; default :meth:`sma_core.model.Model.default_free` (the paper's seven
        and the rig constants known to a tolerance, each with its prior) plus every effect
        parameter.
    staged : run the thermal / phase / mechanics stages before the joint fit.
    multistart : several starting bands in the phase stage.
    pool : a :class:`~sma_core.identify.parallel.Pool` holding the same record (both cores).
    progress : called with one line per stage.
    max_nfev : residual evaluations (not counting Jacobians) per stage.
    """
    t_start = time.perf_counter()
    if free is None:
        free = default_names(model)
    free = tuple(dict.fromkeys(free))
    for name in free:
        model.index(name)
    say = progress or (lambda _msg: None)
    channels = data.channels
    mech_channels = tuple(c for c in channels if c in ("theta", "torque"))
    temp_channels = tuple(c for c in channels if c in ("T_a", "T_b"))
    forced_ok = data.has_temperatures and bool(mech_channels)
    stages: list[dict] = []
    nfev = 0
    current = model
    anchor = phase_anchor(data, model)

    def run_stage(name, names, chans, forced, starts, batch):
        nonlocal current, nfev
        t0 = time.perf_counter()
        tf = Transform(current, names, anchor)
        obj = _Objective(data, tf, chans, forced, pool)
        z0 = tf.coordinates()
        cost0 = 0.5 * float(np.sum(obj.fun(z0) ** 2))
        best_z = z0
        n_starts = 1
        if starts:
            best_z, n_starts, used = _multistart(data, tf, z0, starts, chans, forced, pool)
            nfev += used
        res = obj.solve(best_z, max_nfev)
        nfev += obj.nfev
        current = tf.to_model(res.x)
        # the stage's objective: the data term and the rig constants' prior (R1)
        cost0 += obj.prior_cost(z0)
        stages.append({"stage": name, "free": list(names), "channels": list(chans),
                       "temperature_driven": forced, "cost_start": cost0,
                       "cost": float(res.cost + res.prior_cost), "prior_cost": res.prior_cost,
                       "evaluations": obj.nfev, "seconds": time.perf_counter() - t0,
                       "starts": n_starts, "status": res.status, "converged": res.converged,
                       "message": res.message})
        batch.step(f"  {name}: {len(names)} parameter(s), cost {cost0:.4g} -> {res.cost:.4g} "
                   f"({time.perf_counter() - t0:.1f} s)"
                   + ("" if res.converged else f"; stopped at its budget of {max_nfev} "
                      "evaluations, not converged"), candidate=name)

    plan = []   # (stage, its free names, its channels, temperature-driven, phase starts)
    if staged:
        thermal = [n for n in free if stage_of(current, n) == "thermal"]
        phase = [n for n in free if stage_of(current, n) == "phase"]
        mech = [n for n in free if stage_of(current, n) == "mechanics"]
        if temp_channels:
            plan.append(("thermal", thermal, temp_channels, False, None))
        starts = None
        if multistart and PHASE_BASE & set(phase):
            starts = [{k: v for k, v in zip(("A_s", "A_f", "M_s", "M_f"), s) if k in phase}
                      for s in PHASE_STARTS]
        plan.append(("phase", phase, mech_channels, forced_ok, starts))
        plan.append(("mechanics", mech, mech_channels, forced_ok, None))
    plan.append(("joint", free, channels, False, None))
    # a stage with no free name or no channel to fit is skipped
    plan = [(name, tuple(n for n in free if n in names), chans, forced, starts)
            for name, names, chans, forced, starts in plan]
    plan = [p for p in plan if p[1] and p[2]]
    batch = Batch("fit", len(plan), say)      # stage k of N, with the time left
    for name, names, chans, forced, starts in plan:
        run_stage(name, names, chans, forced, starts, batch)
    # final Jacobian for the uncertainty
    u = _at(data, current, free, anchor, pool, jacobian=uncertainty)
    std, corr, ident, notes, tau = u.std, u.correlation, u.identifiable, list(u.warnings), u.tau
    nfev += u.nfev
    r_cost, r_size = u.cost, u.n_residuals
    for st in stages:
        if not st["converged"]:
            notes.append(f"the {st['stage']} stage stopped at its budget of {max_nfev} residual "
                         f"evaluations before converging (scipy status {st['status']}: "
                         f"{st['message']}); its parameters are where the budget ended")
    return FitResult(model=current, free=free, std=std, correlation=corr, identifiable=ident,
                     warnings=notes, stages=stages, cost=r_cost, n_residuals=r_size,
                     seconds=time.perf_counter() - t_start, nfev=nfev, tau=tau)


def default_names(model: Model) -> list[str]:
    """The names :func:`fit` frees by default: :meth:`~sma_core.model.Model.default_free` and
    every effect parameter."""
    return list(model.default_free()) + [n for n in model.names if "." in n]


def phase_anchor(data: Data, model: Model) -> float | None:
    """The wire stress the band coordinates are anchored at (the record's median working
    stress) when an effect of ``model`` moves the phase temperature, else None."""
    if any("phase_temperature" in type(e).hooks() for e in model.effects):
        return data.working_stress(model)
    return None


def temperature_driven_fit(data: Data, model: Model, *, pool: Pool | None = None,
                           max_nfev: int = 30) -> Model:
    """The downstream links' own best: ``model`` with its phase, tension and mechanics
    parameters (of :meth:`~sma_core.model.Model.default_free` and its effects) refitted, from
    their values in ``model``, to the angle (and torque) of simulations driven by the measured
    temperatures (the staged fit's temperature-driven stages at once). A free-run fit bends
    these parameters to make up for an error in the heat balance; driven by the measured
    temperatures they need not. ``model`` itself when the record has no temperatures or the
    refit does not lower the cost."""
    mech = tuple(c for c in data.channels if c in ("theta", "torque"))
    if not (data.has_temperatures and mech):
        return model
    names = [n for n in dict.fromkeys(default_names(model)) if stage_of(model, n) != "thermal"]
    anchor = phase_anchor(data, model)
    tf = Transform(model, names, anchor)
    obj = _Objective(data, tf, mech, True, pool)
    z0 = tf.coordinates()
    res = obj.solve(z0, max_nfev)
    cost0 = 0.5 * float(np.sum(obj.fun(z0) ** 2)) + obj.prior_cost(z0)
    return tf.to_model(res.x) if res.cost + res.prior_cost <= cost0 else model


__all__ = ["FitResult", "PHASE_STARTS", "Uncertainty", "default_names", "fit", "phase_anchor",
           "stage_of", "temperature_driven_fit", "uncertainty"]
