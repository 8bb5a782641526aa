"""Reference generators: the desired output and its first three time derivatives.

Every reference is called with a time ``t`` (s, from the start of the
experiment) and returns ``(r, r', r'', r''')`` in the output's units (rad or
N m, per s^k). The laws use ``r'''`` (position, eq. 22) or ``r'`` (torque,
eq. 34) as feed-forward.

    constant   r = offset
    step       r = offset + amplitude (t >= start)                   derivatives 0
    sine       r = offset + amplitude sin(2 pi f (t - start))        for t >= start
    square     r = offset + amplitude sgn(sin(2 pi f (t - start)))   derivatives 0
    chirp      r = offset + amplitude sin(phi(t)),
               phi = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)),  tau = t - start in [0, T]
               (linear sweep from f0 to f1 over T seconds, then a sine at f1)

Before ``start`` every generator but the step and the constant gives ``offset``.
A :class:`SampledReference` holds values that arrive from outside (a topic)
and estimates their derivatives with the low-pass differentiator.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from .differentiator import LowPassDifferentiator

Derivatives = tuple[float, float, float, float]
KINDS = ("constant", "step", "sine", "square", "chirp")


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"reference: {name} must be a finite number, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Reference:
    """A parameterised reference (see the module docstring for each ``kind``).

    ``amplitude`` and ``offset`` in the output's units (rad or N m), ``frequency``
    and ``frequency_end`` in Hz, ``start`` and ``sweep_duration`` in s.
    """

    kind: str = "constant"
    amplitude: float = 0.0
    frequency: float = 0.5
    offset: float = 0.0
    start: float = 0.0
    frequency_end: float = 2.0
    sweep_duration: float = 20.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"reference: kind {self.kind!r} is not one of {', '.join(KINDS)}")
        for name in ("amplitude", "frequency", "offset", "start", "frequency_end", "sweep_duration"):
            _finite(name, getattr(self, name))
        if self.kind in ("sine", "square", "chirp") and self.frequency <= 0:
            raise ValueError(f"reference: {self.kind} needs frequency > 0 Hz, got {self.frequency}")
        if self.kind == "chirp":
            if self.frequency_end <= 0:
                raise ValueError(f"reference: chirp needs frequency_end > 0 Hz, got {self.frequency_end}")
            if self.sweep_duration <= 0:
                raise ValueError(f"reference: chirp needs sweep_duration > 0 s, got {self.sweep_duration}")

    def __call__(self, t: float) -> Derivatives:
        """(r, r', r'', r''') at time t (s)."""
        A, c = self.amplitude, self.offset
        tau = t - self.start
        if self.kind == "constant":
            return c, 0.0, 0.0, 0.0
        if self.kind == "step":
            return (c + A if tau >= 0.0 else c), 0.0, 0.0, 0.0
        if tau < 0.0:
            return c, 0.0, 0.0, 0.0
        if self.kind == "sine":
            w = 2.0 * math.pi * self.frequency
            s, co = math.sin(w * tau), math.cos(w * tau)
            return c + A * s, A * w * co, -A * w * w * s, -A * w ** 3 * co
        if self.kind == "square":
            s = math.sin(2.0 * math.pi * self.frequency * tau)
            return c + (A if s >= 0.0 else -A), 0.0, 0.0, 0.0
        # chirp: phi' = 2 pi (f0 + k tau), phi'' = 2 pi k, phi''' = 0 during the sweep
        f0, f1, T = self.frequency, self.frequency_end, self.sweep_duration
        k = (f1 - f0) / T
        if tau <= T:
            phi = 2.0 * math.pi * (f0 * tau + 0.5 * k * tau * tau)
            p1 = 2.0 * math.pi * (f0 + k * tau)
            p2 = 2.0 * math.pi * k
        else:
            phi = 2.0 * math.pi * (f0 * T + 0.5 * k * T * T + f1 * (tau - T))
            p1 = 2.0 * math.pi * f1
            p2 = 0.0
        s, co = math.sin(phi), math.cos(phi)
        return (c + A * s, A * co * p1, A * (co * p2 - s * p1 * p1),
                A * (-co * p1 ** 3 - 3.0 * s * p1 * p2))

    def frequency_at(self, t: float) -> float:
        """Instantaneous frequency (Hz) at time t (0 for the constant, step and before start)."""
        tau = t - self.start
        if self.kind in ("constant", "step") or tau < 0:
            return 0.0
        if self.kind == "chirp":
            k = (self.frequency_end - self.frequency) / self.sweep_duration
            return self.frequency + k * min(tau, self.sweep_duration)
        return self.frequency


class SampledReference:
    """A reference that arrives as samples (e.g. from a topic), held between them.

    Its derivatives come from a :class:`LowPassDifferentiator` run at the
    control rate on the held value (``r'''`` is not estimated: 0).
    """

    def __init__(self, rate_hz: float, cutoff_hz: float = 5.0, initial: float = 0.0):
        self._value = _finite("initial", initial)
        self._diff = LowPassDifferentiator(cutoff_hz, rate_hz)
        self._diff.reset(self._value)

    def set(self, value: float) -> None:
        """A new reference value (rad or N m)."""
        self._value = _finite("value", value)

    @property
    def value(self) -> float:
        return self._value

    def __call__(self, t: float) -> Derivatives:
        """(r, r', r'', 0): the held value and its filtered derivatives; one call per period."""
        _, r1, r2 = self._diff.update(self._value)
        return self._value, r1, r2, 0.0


ReferenceLike = Callable[[float], Derivatives]

__all__ = ["KINDS", "Reference", "ReferenceLike", "SampledReference"]
