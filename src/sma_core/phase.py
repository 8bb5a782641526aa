"""Martensite fraction: the Ikuta sigmoid law with branch memory (eq. 4).

With ``sigma(x) = 1 / (1 + exp(x))``::

    heating (dT/dt > 0):  xi = xi_M * sigma(6.2/(A_f - A_s) * (T - (A_s + A_f)/2))
    cooling (dT/dt < 0):  xi = (1 - xi_A) * sigma(6.2/(M_s - M_f) * (T - (M_s + M_f)/2)) + xi_A

The branch constants are set at each reversal of the sign of dT/dt so that xi is
continuous: cooling->heating at (T_r, xi_r) gives ``xi_M = xi_r / sigma_A(T_r)``;
heating->cooling gives ``xi_A = (xi_r - sigma_M(T_r)) / (1 - sigma_M(T_r))``.
Temperatures in degC, xi dimensionless (1 = martensite).

On clipping: the spec clips both constants to [0, 1]. That clip puts a jump in
xi (a defect the spec itself names) whenever the reversal point lies outside
the major loop, which happens with the paper's values at low temperature, where
the cooling band is steeper than the heating band: cool 10 -> 9 degC, heat
again, and a clipped xi_M = 1 drops xi by 1.9e-6 in one step (found by the
property test in src/test/test_phase.py). Since xi_r is in [0, 1], the
unclipped constants keep xi in [0, 1] on the branch they start (a heating
branch only sees T >= T_r, a cooling branch T <= T_r), so the constants are
not clipped here; xi itself is clamped to [0, 1] against round-off. Inside the
major loop both forms are identical.

The branch state of one wire is three numbers: ``direction`` (+1 heating,
-1 cooling), ``xi_M`` and ``xi_A``. The functions here are numba kernels used by
the simulator, and array helpers used by the fitter and the controller.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Width constant of the sigmoid: 6.2 / (A_f - A_s) puts 4.3 % / 95.7 % at the band's ends.
BAND_SLOPE = 6.2
HEATING = 1.0
COOLING = -1.0


@numba.njit(cache=True, inline="always")
def sigmoid(x: float) -> float:
    """sigma(x) = 1 / (1 + exp(x)); decreasing, sigma(0) = 1/2."""
    if x > 700.0:
        return 0.0
    return 1.0 / (1.0 + math.exp(x))


@numba.njit(cache=True)
def heating_curve(T: float, A_s: float, A_f: float) -> float:
    """sigma_A(T): the major heating curve, 1 below A_s, 0 above A_f."""
    return sigmoid(BAND_SLOPE / (A_f - A_s) * (T - 0.5 * (A_s + A_f)))


@numba.njit(cache=True)
def cooling_curve(T: float, M_s: float, M_f: float) -> float:
    """sigma_M(T): the major cooling curve, 1 below M_f, 0 above M_s."""
    return sigmoid(BAND_SLOPE / (M_s - M_f) * (T - 0.5 * (M_s + M_f)))


@numba.njit(cache=True, inline="always")
def branch_fraction_k(T, direction, xi_M, xi_A, k_A, mid_A, k_M, mid_M):
    """:func:`branch_fraction` with each band given as ``k = 6.2 / width`` (1/degC) and its
    middle (degC), as the simulation kernel computes them once per run."""
    if direction > 0.0:
        s = sigmoid(k_A * (T - mid_A))
        xi = xi_M * s
        slope = -xi_M * k_A * s * (1.0 - s)
    else:
        s = sigmoid(k_M * (T - mid_M))
        xi = (1.0 - xi_A) * s + xi_A
        slope = -(1.0 - xi_A) * k_M * s * (1.0 - s)
    if xi > 1.0:
        return 1.0, 0.0
    if xi < 0.0:
        return 0.0, 0.0
    return xi, slope


@numba.njit(cache=True)
def branch_fraction(T, direction, xi_M, xi_A, A_s, A_f, M_s, M_f):
    """xi on the current branch and its slope dxi/dT (1/degC), eq. 4."""
    return branch_fraction_k(T, direction, xi_M, xi_A, BAND_SLOPE / (A_f - A_s), 0.5 * (A_s + A_f),
                             BAND_SLOPE / (M_s - M_f), 0.5 * (M_s + M_f))


@numba.njit(cache=True)
def reversal_constants(T_r, xi_r, new_direction, xi_M, xi_A, A_s, A_f, M_s, M_f):
    """Branch constants after a reversal at (T_r, xi_r), eq. 4, so that xi is continuous.

    Returns the new ``(xi_M, xi_A)``; the constant of the branch not entered is kept.
    Not clipped to [0, 1] (see the module docstring); a reversal where the curve
    is flat (sigma_A = 0 or sigma_M = 1 in floating point) keeps xi = xi_r.
    """
    if new_direction > 0.0:
        s = heating_curve(T_r, A_s, A_f)
        xi_M = xi_r / s if s > 0.0 else 0.0
    else:
        s = cooling_curve(T_r, M_s, M_f)
        xi_A = (xi_r - s) / (1.0 - s) if s < 1.0 else 1.0
    return xi_M, xi_A


@numba.njit(cache=True)
def advance_branch(dT, T_r, direction, xi_M, xi_A, A_s, A_f, M_s, M_f):
    """Update the branch state over a step in which the wire's temperature changed by ``dT``.

    The sign of ``dT`` is the sign of dT/dt (eq. 4); no change keeps the branch.
    On a reversal the new constants are set at (T_r, xi(T_r)), ``T_r`` the phase
    temperature at the step's start, so that xi is continuous. ``T_r`` is the
    wire's temperature unless an effect moves the band (e.g. Clausius-Clapeyron,
    ``T - shift sigma``): the band moves, the branch still turns with dT/dt.
    Returns ``(direction, xi_M, xi_A)``.
    """
    if dT == 0.0:
        return direction, xi_M, xi_A
    new_direction = HEATING if dT > 0.0 else COOLING
    if new_direction != direction:
        xi_r, _ = branch_fraction(T_r, direction, xi_M, xi_A, A_s, A_f, M_s, M_f)
        xi_M, xi_A = reversal_constants(T_r, xi_r, new_direction, xi_M, xi_A, A_s, A_f, M_s, M_f)
        direction = new_direction
    return direction, xi_M, xi_A


@numba.njit(cache=True)
def _fraction_series(T, direction, xi_M, xi_A, A_s, A_f, M_s, M_f, out):
    out[0], _ = branch_fraction(T[0], direction, xi_M, xi_A, A_s, A_f, M_s, M_f)
    for k in range(1, T.shape[0]):
        direction, xi_M, xi_A = advance_branch(T[k] - T[k - 1], T[k - 1], direction, xi_M,
                                               xi_A, A_s, A_f, M_s, M_f)
        out[k], _ = branch_fraction(T[k], direction, xi_M, xi_A, A_s, A_f, M_s, M_f)
    return direction, xi_M, xi_A


def initial_branch(T0: float, A_s: float, A_f: float, M_s: float, M_f: float,
                   xi0: float | None = None) -> tuple[float, float, float]:
    """Branch state at the start of a record.

    ``xi0=None`` means the wire comes from full martensite (cold): heating
    branch with ``xi_M = 1``. A given ``xi0`` in [0, 1] is placed on the heating
    branch when it can be reached there (``xi0 <= sigma_A(T0)``), else on the
    cooling branch, so that ``xi(T0) = xi0``.
    """
    if xi0 is None:
        return HEATING, 1.0, 0.0
    if not 0.0 <= xi0 <= 1.0:
        raise ValueError(f"initial martensite fraction xi0={xi0!r} is outside [0, 1]")
    s_a = heating_curve(T0, A_s, A_f)
    if xi0 <= s_a:
        return HEATING, (xi0 / s_a if s_a > 0 else 1.0), 0.0
    s_m = cooling_curve(T0, M_s, M_f)
    return COOLING, 1.0, (xi0 - s_m) / (1.0 - s_m) if s_m < 1.0 else 0.0


def check_transformation_temperatures(A_s: float, A_f: float, M_s: float, M_f: float) -> None:
    """Raise ValueError unless A_s < A_f and M_f < M_s (the physical ordering)."""
    if not (A_s < A_f):
        raise ValueError(f"transformation temperatures need A_s < A_f, got A_s={A_s}, A_f={A_f} degC")
    if not (M_f < M_s):
        raise ValueError(f"transformation temperatures need M_f < M_s, got M_f={M_f}, M_s={M_s} degC")


def martensite_fraction(T, A_s: float, A_f: float, M_s: float, M_f: float,
                        xi0: float | None = None) -> np.ndarray:
    """xi along a temperature history ``T`` (degC, sampled), with branch memory (eq. 4).

    The direction at each sample is the sign of the temperature change since the
    previous sample. Returns an array of the same length as ``T``.
    """
    T = np.ascontiguousarray(T, dtype=float)
    if T.ndim != 1 or T.size == 0:
        raise ValueError("martensite_fraction needs a non-empty 1-D temperature array")
    if not np.all(np.isfinite(T)):
        raise ValueError("martensite_fraction: temperature history contains NaN or inf")
    check_transformation_temperatures(A_s, A_f, M_s, M_f)
    direction, xi_M, xi_A = initial_branch(float(T[0]), A_s, A_f, M_s, M_f, xi0)
    out = np.empty_like(T)
    _fraction_series(T, direction, xi_M, xi_A, A_s, A_f, M_s, M_f, out)
    return out


class PhaseTracker:
    """xi of one wire, one temperature sample at a time (for the controller).

    ``deadband`` (degC) ignores temperature changes smaller than it when
    deciding the sign of dT/dt, so sensor noise does not flip the branch; the
    reference temperature for the sign moves only when the change exceeds it.
    """

    def __init__(self, A_s: float, A_f: float, M_s: float, M_f: float,
                 deadband: float = 0.0, xi0: float | None = None):
        check_transformation_temperatures(A_s, A_f, M_s, M_f)
        if deadband < 0:
            raise ValueError(f"deadband must be >= 0 degC, got {deadband}")
        self.temperatures = (A_s, A_f, M_s, M_f)
        self.deadband = deadband
        self._xi0 = xi0
        self._T_ref: float | None = None
        self.direction, self.xi_M, self.xi_A = HEATING, 1.0, 0.0

    def update(self, T: float) -> tuple[float, float]:
        """Feed one temperature (degC); returns ``(xi, dxi/dT)``."""
        A_s, A_f, M_s, M_f = self.temperatures
        if self._T_ref is None:
            self.direction, self.xi_M, self.xi_A = initial_branch(T, A_s, A_f, M_s, M_f, self._xi0)
            self._T_ref = T
        elif abs(T - self._T_ref) > self.deadband:
            sign = HEATING if T > self._T_ref else COOLING
            if sign != self.direction:
                T_r = self._T_ref
                xi_r, _ = branch_fraction(T_r, self.direction, self.xi_M, self.xi_A, A_s, A_f, M_s, M_f)
                self.xi_M, self.xi_A = reversal_constants(T_r, xi_r, sign, self.xi_M, self.xi_A,
                                                          A_s, A_f, M_s, M_f)
                self.direction = sign
            self._T_ref = T
        xi, slope = branch_fraction(T, self.direction, self.xi_M, self.xi_A, A_s, A_f, M_s, M_f)
        return float(xi), float(slope)
