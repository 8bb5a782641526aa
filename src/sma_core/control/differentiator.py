"""A low-pass differentiator: th', th'' of a sampled angle (state-variable filter).

The measured angle ``y`` drives a critically damped third-order filter::

    H(s) = w^3 / (s + w)^3,   w = 2 pi f_c                                     (rad/s)

realised in controllable form with state ``z = [z0, z1, z2]``::

    z0' = z1,  z1' = z2,  z2' = w^3 (y - z0) - 3 w^2 z1 - 3 w z2

so that ``z0`` is the low-passed angle and ``z1 = d z0/dt``, ``z2 = d^2 z0/dt^2``
are its first and second derivatives, each rolled off by ``(s + w)^-3`` above
``f_c``. The filter is discretised exactly at the sample period ``T`` for an
input linear between samples (first-order hold, by the matrix exponential), so
a ramp gives its exact slope and no ripple at the sample rate. The
low-frequency group delay is ``3 / w`` (s): 19 ms at ``f_c = 25 Hz``. The
derivative estimates lag the true ones by that delay; the noise gain of the
second derivative grows as ``w^2``.

``reset(y)`` puts the filter at rest at ``y`` (no derivative), which is how a
loop restarts bumplessly after a gap in the data.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


class LowPassDifferentiator:
    """Value, rate and acceleration estimates of a sampled signal.

    Parameters
    ----------
    cutoff_hz : f_c of the filter (Hz), > 0 and below the Nyquist frequency.
    rate_hz : sample rate (Hz).
    """

    def __init__(self, cutoff_hz: float, rate_hz: float):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"differentiator: rate_hz must be > 0, got {rate_hz}")
        if not (math.isfinite(cutoff_hz) and 0 < cutoff_hz < rate_hz / 2):
            raise ValueError(f"differentiator: cutoff_hz must be in (0, {rate_hz / 2}) Hz "
                             f"(below Nyquist at {rate_hz} Hz), got {cutoff_hz}")
        self.cutoff_hz = float(cutoff_hz)
        self.rate_hz = float(rate_hz)
        w = 2.0 * math.pi * cutoff_hz
        # first-order-hold discretisation: expm([[A, B, 0], [0, 0, 1], [0, 0, 0]] T)
        # holds Ad, G0 (gain on the sample) and G1 T (gain on the slope between samples)
        m = np.zeros((5, 5))
        m[:3, :3] = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-w ** 3, -3 * w ** 2, -3 * w]]
        m[2, 3] = w ** 3
        m[3, 4] = 1.0
        e = expm(m / rate_hz)
        self._Ad = [[float(v) for v in row] for row in e[:3, :3]]
        self._G0 = [float(v) for v in e[:3, 3]]
        self._G1 = [float(v) * rate_hz for v in e[:3, 4]]
        self.group_delay = 3.0 / w
        """low-frequency delay of the estimates, s"""
        self._z = [0.0, 0.0, 0.0]
        self._y = 0.0
        self._started = False

    def reset(self, y: float | None = None) -> None:
        """At rest at ``y``; with ``None``, the next sample sets the rest value."""
        self._z = [0.0, 0.0, 0.0]
        self._y = 0.0
        self._started = y is not None
        if y is not None:
            self._z[0] = self._y = float(y)

    @property
    def state(self) -> tuple[float, float, float]:
        """(filtered value, first derivative, second derivative) now."""
        return self._z[0], self._z[1], self._z[2]

    def update(self, y: float) -> tuple[float, float, float]:
        """Feed one sample; returns (filtered value, d/dt, d^2/dt^2) at its instant.

        The input is taken as linear between the previous sample and this one
        (first-order hold), so the returned estimates already contain it.
        """
        if not math.isfinite(y):
            raise ValueError(f"differentiator: sample {y!r} is not finite")
        if not self._started:
            self.reset(y)
        z0, z1, z2 = self._z
        A, G0, G1 = self._Ad, self._G0, self._G1
        y0 = self._y
        dy = y - y0
        self._z = [A[0][0] * z0 + A[0][1] * z1 + A[0][2] * z2 + G0[0] * y0 + G1[0] * dy,
                   A[1][0] * z0 + A[1][1] * z1 + A[1][2] * z2 + G0[1] * y0 + G1[1] * dy,
                   A[2][0] * z0 + A[2][1] * z1 + A[2][2] * z2 + G0[2] * y0 + G1[2] * dy]
        self._y = float(y)
        return self._z[0], self._z[1], self._z[2]


__all__ = ["LowPassDifferentiator"]
