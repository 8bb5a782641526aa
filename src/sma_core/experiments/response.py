"""Measures of a response: amplitude and phase at a frequency, step settling and overshoot.

Amplitude and phase (frequency response). Over a whole number of periods of
the reference frequency ``f`` the output is fitted by least squares with::

    y(t) ~ c0 + a sin(2 pi f t) + b cos(2 pi f t)                               (R1)

so its *fundamental* amplitude is ``sqrt(a^2 + b^2)`` and its phase relative to
a reference ``A sin(2 pi f t)`` is ``atan2(b, a)`` (degrees, negative = lag).
The amplitude ratio is the fundamental amplitude over the reference amplitude;
noise, harmonics and a drifting mean do not enter it. The half peak-to-peak
amplitude (what one reads off a plot) is reported beside it.

Cut-off: the lowest frequency at which the amplitude ratio falls below
``1/sqrt(2) = 0.707`` (the paper's definition), interpolated linearly in
log-frequency between the last point above and the first below.

Step response: with a step of size ``A`` from ``y0`` at ``t_step``,
*overshoot* = max excursion beyond the final value, in % of ``A``; *settling
time* = the time after the step from which the output stays within
``band`` (default 2 %) of ``A`` around the final value; the final value is
the step's target (the response must reach it, not just settle anywhere).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

CUTOFF_RATIO = 1.0 / math.sqrt(2.0)


class Harmonic(NamedTuple):
    amplitude: float     # fundamental amplitude (output units)
    phase_deg: float     # phase of the fundamental relative to sin(2 pi f (t - t0)), degrees
    mean: float          # c0 of eq. R1
    half_peak_to_peak: float


def fundamental(t: np.ndarray, y: np.ndarray, frequency: float, t0: float = 0.0) -> Harmonic:
    """Least-squares fit of eq. R1 to ``y(t)`` at ``frequency`` Hz; phase relative to t0."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 4:
        raise ValueError(f"fundamental: t and y must be 1-D of equal length >= 4, got {t.shape}, {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("fundamental: the output contains NaN or inf")
    if not (frequency > 0 and math.isfinite(frequency)):
        raise ValueError(f"fundamental: frequency must be > 0 Hz, got {frequency}")
    w = 2.0 * math.pi * frequency * (t - t0)
    M = np.column_stack([np.sin(w), np.cos(w), np.ones_like(w)])
    (a, b, c0), *_ = np.linalg.lstsq(M, y, rcond=None)
    return Harmonic(math.hypot(a, b), math.degrees(math.atan2(b, a)), float(c0),
                    float(0.5 * (y.max() - y.min())))


def whole_periods(t: np.ndarray, frequency: float, periods: float, end: float | None = None) -> np.ndarray:
    """Boolean mask of the last ``periods`` whole periods before ``end`` (default t[-1] + dt)."""
    t = np.asarray(t, dtype=float)
    dt = t[1] - t[0] if t.size > 1 else 0.0
    stop = (t[-1] + dt) if end is None else end
    start = stop - periods / frequency
    return (t >= start - 1e-9) & (t < stop - 1e-9)


def cutoff(frequencies: Sequence[float], ratios: Sequence[float],
           threshold: float = CUTOFF_RATIO) -> float | None:
    """Lowest frequency where ``ratios`` falls below ``threshold`` (log-linear interpolation).

    Frequencies must be increasing. Returns None when the ratio never falls below
    it on the grid (the cut-off is above the highest frequency), and the first
    frequency when the ratio is already below it there.
    """
    f = np.asarray(frequencies, dtype=float)
    r = np.asarray(ratios, dtype=float)
    if f.shape != r.shape or f.ndim != 1 or f.size == 0:
        raise ValueError("cutoff: frequencies and ratios must be 1-D of equal length")
    if np.any(np.diff(f) <= 0):
        raise ValueError("cutoff: frequencies must be strictly increasing")
    below = np.flatnonzero(r < threshold)
    if below.size == 0:
        return None
    k = int(below[0])
    if k == 0:
        return float(f[0])
    f0, f1, r0, r1 = math.log(f[k - 1]), math.log(f[k]), r[k - 1], r[k]
    x = f0 + (threshold - r0) * (f1 - f0) / (r1 - r0)
    return float(math.exp(x))


class StepMeasures(NamedTuple):
    settling_time_s: float | None   # None: never settles within the record
    overshoot_percent: float
    rise_time_s: float | None       # 10 % -> 90 % of the step
    final_error: float              # mean error over the last 10 % of the record (output units)


def step_measures(t: np.ndarray, y: np.ndarray, t_step: float, y0: float, amplitude: float,
                  band: float = 0.02) -> StepMeasures:
    """Settling time, overshoot and rise time of a step of ``amplitude`` from ``y0`` at ``t_step``."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if amplitude == 0 or not math.isfinite(amplitude):
        raise ValueError(f"step_measures: amplitude must be finite and non-zero, got {amplitude}")
    if not 0 < band < 1:
        raise ValueError(f"step_measures: band must be in (0, 1), got {band}")
    after = t >= t_step
    if after.sum() < 2:
        raise ValueError("step_measures: the record ends before the step")
    ta, x = t[after] - t_step, (y[after] - y0) / amplitude   # normalised: 0 -> 1
    outside = np.flatnonzero(np.abs(x - 1.0) > band)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == x.size - 1:
        settle = None
    else:
        settle = float(ta[outside[-1] + 1])
    overshoot = max(0.0, float(x.max() - 1.0)) * 100.0
    r10 = np.flatnonzero(x >= 0.1)
    r90 = np.flatnonzero(x >= 0.9)
    rise = float(ta[r90[0]] - ta[r10[0]]) if r10.size and r90.size else None
    tail = x[int(0.9 * x.size):]
    return StepMeasures(settle, overshoot, rise, float((tail.mean() - 1.0) * amplitude))


__all__ = ["CUTOFF_RATIO", "Harmonic", "StepMeasures", "cutoff", "fundamental", "step_measures",
           "whole_periods"]
