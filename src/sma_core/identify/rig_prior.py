"""Rig constants known to a tolerance: a Gaussian prior in the fit, and what the fit made of it.

A lab knows its rig constants only to a tolerance (:meth:`sma_core.rig.Rig.tolerance`:
the rig file's ``tolerances:`` or the documented one). A free rig constant ``p``
with the rig file's value ``p_0`` and tolerance ``s > 0`` adds one residual to
the fit's (:mod:`sma_core.identify.least_squares`)::

    r_p(z) = w (p(z) - p_0) / s,    w = sqrt(s2 tau)                          (R1)

``s2`` is the mean square of the data residual at the solve's start and
``tau`` its integrated autocorrelation time (samples). The data term
``1/2 ||r||^2`` is ``s2 tau`` times a Gaussian log-likelihood of its
``n / tau`` independent samples, so with (R1) the cost is ``s2 tau`` times
minus the log-posterior of a ``N(p_0, s^2)`` prior: a constant moves off its
rig-file value only as far as the record asks, and a combination the record
does not determine (``wire_length`` with ``prestrain``, ``R`` with ``h``) stays
where the rig file puts it. Its Jacobian is ``w (dp/dz) / s``.

A constant whose tolerance is 0 (exact) gets no prior; it is fitted only if
the user frees it by name.

:func:`findings` says, per fitted rig constant ``p`` with its standard deviation
``sd``, what the record made of it:

* off: ``|p - p_0| - 2 sd > s``, outside its tolerance by more than twice the
  record's uncertainty; a finding that names the constant and its fitted value,
  for the user to measure again;
* at the edge: ``|p - p_0| > s`` but not off, outside its tolerance by less than
  the record can tell (a truth just inside the tolerance is fitted just outside
  it about as often as just inside); said, not called off;
* within its tolerance otherwise.

Without a standard deviation (a fit without its uncertainty) ``|p - p_0| > s``
is off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..rig import RIG_KEYS
from .statistics import integrated_time
from .transform import Transform

#: A rig constant is "off" when its fit is more than this many tolerances from the rig file ...
OFF_TOLERANCES = 1.0
#: ... beyond this many of its standard deviations.
OFF_STDS = 2.0


def residual_weight(r: np.ndarray, blocks: int = 1) -> float:
    """``sqrt(s2 tau)`` of (R1): ``s2`` the mean square of ``r``, ``tau`` the mean integrated
    autocorrelation time of its ``blocks`` equal parts (one per channel and segment)."""
    r = np.asarray(r, dtype=float)
    if r.size == 0:
        return 1.0
    per = max(r.size // max(blocks, 1), 1)
    taus = [integrated_time(r[i:i + per]) for i in range(0, r.size - per + 1, per)] or [1.0]
    return math.sqrt(float(r @ r) / r.size * float(np.mean(taus)))


def priored(tf: Transform) -> list[tuple[int, str, float, float]]:
    """``(row, name, p_0, s)`` of every free rig constant of ``tf`` with a tolerance ``s > 0``."""
    rig = tf.model.rig
    out = []
    for i, name in enumerate(tf.free):
        if name in RIG_KEYS:
            s = rig.tolerance(name)
            if s > 0:
                out.append((i, name, float(getattr(rig, name)), float(s)))
    return out


class RigPrior:
    """The prior block (R1) of a transform's free rig constants, at weight ``w``."""

    def __init__(self, tf: Transform, weight: float):
        self.tf, self.weight = tf, float(weight)
        self.rows = priored(tf)

    def __bool__(self) -> bool:
        return bool(self.rows)

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(r_p, J_p)`` at ``z``: one row per priored constant."""
        values = self.tf.values(z)
        D = self.tf.jacobian(z)
        r = np.array([self.weight * (values[n] - p0) / s for _, n, p0, s in self.rows])
        J = np.array([self.weight * D[i] / s for i, _, _, s in self.rows]).reshape(len(self.rows), -1)
        return r, J


def rig_prior(tf: Transform, r0: np.ndarray, blocks: int) -> RigPrior | None:
    """The prior of ``tf``'s free rig constants weighted from the start residual ``r0``
    (None when no free rig constant has a tolerance)."""
    prior = RigPrior(tf, residual_weight(r0, blocks))
    return prior if prior else None


def findings(model, free: Sequence[str], std: dict[str, float]) -> list[dict]:
    """Per fitted rig constant with a tolerance: the rig file's value and tolerance, the
    fitted value and its standard deviation, whether it is off, and a sentence."""
    rig = model.rig
    out = []
    for name in free:
        if name not in RIG_KEYS or rig.tolerance(name) <= 0:
            continue
        p0, s, p = float(getattr(rig, name)), float(rig.tolerance(name)), float(model[name])
        sd = float(std.get(name, math.nan))
        dev = p - p0
        outside = abs(dev) > OFF_TOLERANCES * s
        off = outside and abs(dev) - (OFF_STDS * sd if math.isfinite(sd) else 0.0) > OFF_TOLERANCES * s
        unit = model.spec(name).unit
        said = (f"{name}: the rig file says {p0:.4g} +- {s:.2g} {unit}, the record {p:.4g}"
                + (f" +- {sd:.2g}" if math.isfinite(sd) else "") + f" ({dev / s:+.2f} tolerances)")
        if off:
            said += (": off, outside its tolerance; measure it again, or write the fitted value "
                     "in the rig file")
        elif outside:
            said += (f": at the edge of its tolerance, outside it by less than {OFF_STDS:g} of "
                     "the record's standard deviations; not called off")
        else:
            said += ": within its tolerance"
        narrowed = math.isfinite(sd) and sd < 0.5 * s
        out.append({"name": name, "unit": unit, "rig_file": p0, "tolerance": s, "fitted": p,
                    "std": sd, "deviation_in_tolerances": dev / s, "off": bool(off),
                    "edge": bool(outside and not off), "measured_by_record": bool(narrowed),
                    "text": said})
    return out


__all__ = ["OFF_STDS", "OFF_TOLERANCES", "RigPrior", "findings", "priored", "residual_weight",
           "rig_prior"]
