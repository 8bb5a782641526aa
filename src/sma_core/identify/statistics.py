"""Statistics of free-run residuals: effective sample size, information criterion, whiteness.

Free-run simulation errors are strongly autocorrelated (a model error lasts as
long as the dynamics that carry it), so ``n`` samples hold far fewer than
``n`` independent pieces of evidence. Everything here that counts samples
counts *effective* ones::

    n_eff = n / tau,   tau = 1 + 2 sum_{k=1}^{M} rho_k                       (Sokal)

with ``rho_k`` the residual's autocorrelation and the window ``M`` the
smallest lag with ``M >= 5 tau(M)`` (Sokal's automatic window; Madras & Sokal
1988). ``tau`` is the integrated autocorrelation time in samples.

The Bayesian information criterion of a model with ``k`` free parameters is
computed on the held-out segment with the effective sample count::

    BIC = n_eff ln(RSS / n) + k ln(n_eff)                                    (Schwarz 1978)

``RSS / n`` is the mean square of the (channel-scaled) held-out residual. With
``n`` in place of ``n_eff``, 75 000 correlated samples would make any
parameter that shaves a hair off the error "worth it" (a 0.1 % drop of RSS
is worth 75 ln-units); with ``n_eff`` the evidence counts independent pieces.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

#: Sokal's window constant.
SOKAL_C = 5.0


def autocorrelation(x: np.ndarray, max_lag: int | None = None) -> np.ndarray:
    """Normalised autocorrelation rho_k, k = 0..max_lag (FFT, biased estimator)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = x.size
    if n < 2 or not np.any(x):
        return np.ones(1)
    m = n if max_lag is None else min(n, max_lag + 1)
    size = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(x, size)
    acf = np.fft.irfft(f * np.conjugate(f), size)[:m]
    return acf / acf[0]


def integrated_time(x: np.ndarray) -> float:
    """Integrated autocorrelation time tau (samples) with Sokal's window; >= 1."""
    rho = autocorrelation(x)
    if rho.size < 2:
        return 1.0
    taus = 1.0 + 2.0 * np.cumsum(rho[1:])
    lags = np.arange(1, rho.size)
    ok = lags >= SOKAL_C * taus
    m = int(np.argmax(ok)) if ok.any() else rho.size - 2
    return float(max(1.0, taus[m]))


def effective_samples(x: np.ndarray) -> float:
    """n / tau: the number of independent samples a correlated series is worth."""
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        return float(x.size)
    return float(x.size / integrated_time(x))


def bic(rss: float, n: int, k: int, n_eff: float) -> float:
    """BIC = n_eff ln(RSS/n) + k ln(n_eff) (see the module docstring)."""
    n_eff = max(float(n_eff), 2.0)
    return n_eff * math.log(max(rss, 1e-300) / n) + k * math.log(n_eff)


def least_squares_covariance(J: np.ndarray, s2_tau: float, null: float = 1e-4):
    """The least-squares covariance ``cov(z) = s2_tau (J^T J)^-1`` of the coordinates, and the
    near-null directions of ``J``.

    ``J`` (m x n) is scaled to unit columns first, ``J = K diag(d)``, so that a direction is
    near-null when the columns are nearly **dependent** (a combination the record does not
    determine), whatever their units: singular values of ``K`` under ``null`` times the largest.
    ``cov = s2_tau diag(d)^-1 V diag(1 / S^2) V^T diag(d)^-1`` with the near-null ones left out
    (their variance is unbounded). Returns ``(cov, directions)``: ``directions`` the near-null
    right singular vectors of ``K`` (rows, in the scaled coordinates; a zero column is one)."""
    J = np.asarray(J, dtype=float)
    d = np.linalg.norm(J, axis=0)
    d = np.where(d > 0.0, d, 1.0)
    _, S, Vt = np.linalg.svd(J / d, full_matrices=False)
    S_max = S[0] if S.size else 0.0
    kept = S > null * S_max
    inv = np.where(kept, 1.0 / np.maximum(S, 1e-300) ** 2, 0.0)
    cov = (Vt.T * inv) @ Vt / np.outer(d, d) * float(s2_tau)
    return cov, Vt[~kept]


def whiteness(e: np.ndarray, max_lag: int, confidence: float = 0.99) -> dict:
    """Residual autocorrelation test, as MATLAB's ``resid``.

    Returns lags 0..max_lag, rho_k, the bound ``z_{(1+c)/2} / sqrt(n)`` of a
    white residual at ``confidence``, the share of lags k >= 1 outside it, and
    ``white`` when that share is at most ``1 - confidence`` (plus one lag).
    """
    e = np.asarray(e, dtype=float)
    rho = autocorrelation(e, max_lag)
    bound = float(stats.norm.ppf(0.5 + confidence / 2.0) / math.sqrt(max(e.size, 1)))
    outside = np.abs(rho[1:]) > bound
    share = float(np.mean(outside)) if outside.size else 0.0
    return {"lags": np.arange(rho.size), "rho": rho, "bound": bound,
            "share_outside": share,
            "white": bool(outside.sum() <= (1.0 - confidence) * outside.size + 1)}


def cross_correlation(e: np.ndarray, u: np.ndarray, max_lag: int, confidence: float = 0.99) -> dict:
    """Residual-input cross-correlation r_eu(k) = E[e(t+k) u(t)] / (s_e s_u), k = -max_lag..max_lag.

    The bound is the one of ``resid`` for independent sequences: a residual
    that still carries input information crosses it (the model misses part
    of the input's effect at that lag).
    """
    e = np.asarray(e, dtype=float) - np.mean(e)
    u = np.asarray(u, dtype=float) - np.mean(u)
    n = e.size
    se, su = np.std(e), np.std(u)
    lags = np.arange(-max_lag, max_lag + 1)
    if se == 0 or su == 0:
        r = np.zeros(lags.size)
    else:
        size = 1 << int(math.ceil(math.log2(2 * n)))
        c = np.fft.irfft(np.fft.rfft(e, size) * np.conjugate(np.fft.rfft(u, size)), size)
        r = np.array([c[k] if k >= 0 else c[size + k] for k in lags]) / (n * se * su)
    bound = float(stats.norm.ppf(0.5 + confidence / 2.0) / math.sqrt(max(n, 1)))
    outside = np.abs(r) > bound
    return {"lags": lags, "r": r, "bound": bound, "share_outside": float(np.mean(outside)),
            "independent": bool(outside.sum() <= (1.0 - confidence) * outside.size + 1)}


__all__ = ["autocorrelation", "bic", "cross_correlation", "effective_samples",
           "integrated_time", "least_squares_covariance", "whiteness"]
