"""The one least-squares core: every fit of the suite (records and wire tests) is solved here.

Bounded nonlinear least squares in the coordinates ``z`` of a
:class:`~sma_core.identify.transform.Transform` (one reparametrisation, one
set of bounds), solved by scipy's trust-region-reflective ``least_squares``::

    min_z  1/2 ||r(z)||^2 + 1/2 ||r_prior(z)||^2     subject to  lower <= z <= upper

``r`` is the caller's residual vector (scaled, dimensionless), ``r_prior`` an
optional extra block (a prior on some parameters, e.g. a rig constant known to
a tolerance: ``(p - p_0) / sigma``) that enters the cost and the Jacobian the
same way. The Jacobian of ``r`` is a forward difference in ``z``,

    J[:, j] = (r(z + h_j e_j) - r(z)) / h_j,   h_j = DIFF_STEP max(1, |z_j|)

(the step turned backwards at an upper bound), whose columns the caller may
compute in parallel (``columns=``: a map over the shifted points, e.g. a
worker pool). The result keeps scipy's ``status`` and ``message``, so a solve
stopped by its evaluation budget (status 0) never reads as converged.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Iterable, Sequence

import numpy as np
from scipy import optimize

#: Relative forward-difference step in the fit coordinates.
DIFF_STEP = 1e-3
#: Tolerances of the trust-region solver (scipy's meaning).
FTOL = 1e-6
XTOL = 1e-6
GTOL = 1e-8

#: scipy.optimize.least_squares status codes and what they mean for a fit.
STATUS = {-1: "improper input", 0: "stopped at the evaluation budget (max_nfev), not converged",
          1: "converged: gradient below gtol", 2: "converged: cost change below ftol",
          3: "converged: step below xtol", 4: "converged: cost change and step below tolerance"}

Residual = Callable[[np.ndarray], np.ndarray]
#: ``prior(z) -> (r_prior, J_prior)``: an extra residual block and its Jacobian in ``z``.
Prior = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: ``columns(points) -> [r(point) for point in points]`` (in order; may run in parallel).
Columns = Callable[[Sequence[np.ndarray]], Iterable[np.ndarray]]


@dataclasses.dataclass
class Solution:
    """The outcome of one solve.

    ``x``: the coordinates found; ``cost``: 1/2 the sum of squares of the caller's
    residual there (the data term; costs of solves with different priors compare);
    ``prior_cost``: the prior block's 1/2 sum of squares there (0 without one); ``fun`` / ``jac``: the caller's residual and its
    Jacobian at ``x`` (the prior block excluded; ``jac`` None when no Jacobian
    was computed at ``x``); ``status`` / ``message``: scipy's (see
    :data:`STATUS`); ``nfev`` / ``njev``: scipy's counts of residual and
    Jacobian evaluations; ``evaluations``: every evaluation of the residual,
    Jacobian columns included.
    """

    x: np.ndarray
    cost: float
    fun: np.ndarray
    jac: np.ndarray | None
    status: int
    message: str
    nfev: int
    njev: int
    evaluations: int
    prior_cost: float = 0.0

    @property
    def converged(self) -> bool:
        """True when scipy stopped on a tolerance (status > 0), not on the budget."""
        return self.status > 0

    def summary(self) -> dict:
        """What a report keeps of a solve."""
        return {"status": int(self.status), "converged": self.converged,
                "message": self.message, "meaning": STATUS.get(int(self.status), "unknown"),
                "nfev": int(self.nfev), "njev": int(self.njev),
                "evaluations": int(self.evaluations)}


def steps(z: np.ndarray, upper: np.ndarray, step: float = DIFF_STEP) -> np.ndarray:
    """Forward-difference steps ``h_j = step max(1, |z_j|)``, negative where ``z + h`` passes
    the upper bound."""
    h = step * np.maximum(1.0, np.abs(z))
    return np.where(z + h > upper, -h, h)


def forward_difference(fun: Residual, z: np.ndarray, r0: np.ndarray, upper: np.ndarray, *,
                       columns: Columns | None = None, step: float = DIFF_STEP) -> np.ndarray:
    """The forward-difference Jacobian of ``fun`` at ``z`` (``r0 = fun(z)``), one column per
    coordinate; ``columns`` evaluates the shifted points (default: ``fun`` in a loop)."""
    h = steps(z, upper, step)
    points = []
    for j in range(z.size):
        zj = np.array(z, dtype=float, copy=True)
        zj[j] += h[j]
        points.append(zj)
    values = list(columns(points)) if columns is not None else [fun(p) for p in points]
    if not values:
        return np.zeros((r0.size, 0))
    return np.column_stack([(c - r0) / hj for c, hj in zip(values, h)])


class _Problem:
    """Residual and Jacobian for scipy, with the last evaluation cached and counted."""

    def __init__(self, fun: Residual, upper: np.ndarray, columns: Columns | None,
                 prior: Prior | None):
        self.fun, self.upper, self.columns, self.prior = fun, upper, columns, prior
        self.evaluations = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self.last_jac: tuple[np.ndarray, np.ndarray] | None = None

    def residual(self, z: np.ndarray) -> np.ndarray:
        if self._last is not None and np.array_equal(self._last[0], z):
            return self._last[1]
        r = np.asarray(self.fun(z), dtype=float)
        self.evaluations += 1
        self._last = (np.array(z, copy=True), r)
        return r

    def stacked(self, z: np.ndarray) -> np.ndarray:
        r = self.residual(z)
        if self.prior is None:
            return r
        return np.concatenate([r, self.prior(z)[0]])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        r0 = self.residual(z)
        counted = self.columns

        def columns(points):
            self.evaluations += len(points)
            return counted(points) if counted is not None else [self.fun(p) for p in points]

        J = forward_difference(self.fun, z, r0, self.upper, columns=columns)
        self.last_jac = (np.array(z, copy=True), J)
        if self.prior is None:
            return J
        return np.vstack([J, self.prior(z)[1]])


def solve(fun: Residual, z0, lower, upper, *, max_nfev: int | None = None,
          columns: Columns | None = None, prior: Prior | None = None,
          ftol: float = FTOL, xtol: float = XTOL, gtol: float = GTOL) -> Solution:
    """Minimise ``1/2 ||fun(z)||^2 (+ the prior block)`` over the box, from ``z0`` (clipped into
    it); see the module docstring. ``max_nfev`` is scipy's budget of residual evaluations (the
    Jacobian's columns not counted)."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    z0 = np.clip(np.asarray(z0, dtype=float), lower, upper)
    problem = _Problem(fun, upper, columns, prior)
    if z0.size == 0:
        r = problem.residual(z0)
        cost = 0.5 * float(r @ r)
        return Solution(z0, cost, r, np.zeros((r.size, 0)), 1, "nothing to fit", 1, 0,
                        problem.evaluations)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = optimize.least_squares(problem.stacked, z0, jac=problem.jacobian,
                                     bounds=(lower, upper), method="trf", x_scale=1.0,
                                     ftol=ftol, xtol=xtol, gtol=gtol, max_nfev=max_nfev)
    fun_x = np.asarray(res.fun, dtype=float)
    if prior is not None:
        fun_x = fun_x[:fun_x.size - np.asarray(prior(res.x)[0]).size]
    jac_x = None
    if problem.last_jac is not None and np.array_equal(problem.last_jac[0], res.x):
        jac_x = problem.last_jac[1]
    cost = 0.5 * float(fun_x @ fun_x)
    return Solution(x=np.asarray(res.x, dtype=float), cost=cost, fun=fun_x, jac=jac_x,
                    status=int(res.status), message=str(res.message), nfev=int(res.nfev),
                    njev=int(res.njev or 0), evaluations=problem.evaluations,
                    prior_cost=max(float(res.cost) - cost, 0.0))


__all__ = ["DIFF_STEP", "STATUS", "Solution", "forward_difference", "solve", "steps"]
