"""Martensite fraction estimates of both wires from their measured temperatures.

The controller does not measure xi; it infers it, as the paper does, from the
measured wire temperatures through the phase law with branch memory (eq. 4):
one :class:`sma_core.phase.PhaseTracker` per wire. Sensor noise would flip the
sign of dT/dt at every sample and with it the branch; the tracker's
``deadband`` (degC) ignores changes smaller than it when deciding that sign,
so a reversal is taken only once the temperature has moved by more than the
deadband. Noise of standard deviation sigma needs a deadband of about 6 sigma:
the reference temperature is set at a noisy high, so a false reversal needs a
drop of the deadband from it (0.6 degC for the bench's 0.1 degC thermocouple
noise: no false reversal in a 2000-sample heating ramp, where 0.3 degC gives
several). A real reversal is then taken 0.6 degC late (7 ms at full heating). The transformation temperatures are the
controller's model's (``A_s``, ``A_f``, ``M_s``, ``M_f``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..model import Model
from ..phase import PhaseTracker


class PhaseEstimate(NamedTuple):
    """xi and dxi/dT of both wires (dimensionless, 1/degC)."""

    xi_a: float
    dxi_a: float
    xi_b: float
    dxi_b: float


class PhaseEstimator:
    """xi_a, xi_b and their slopes dxi/dT from measured T_a, T_b, with branch memory.

    Parameters
    ----------
    model : Model whose A_s, A_f, M_s, M_f are used.
    deadband : degC, >= 0 (see the module docstring).
    """

    def __init__(self, model: Model, deadband: float = 0.6):
        if not (math.isfinite(deadband) and deadband >= 0.0):
            raise ValueError(f"phase estimator: deadband must be >= 0 degC, got {deadband}")
        self.temperatures = (model["A_s"], model["A_f"], model["M_s"], model["M_f"])
        self.deadband = float(deadband)
        self.reset()

    def reset(self) -> None:
        """Forget the branch memory: the next temperatures start from cold (full martensite)."""
        self._a = PhaseTracker(*self.temperatures, deadband=self.deadband)
        self._b = PhaseTracker(*self.temperatures, deadband=self.deadband)

    def set_deadband(self, deadband: float) -> None:
        """Change the deadband (degC, >= 0), keeping the branch memory."""
        if not (math.isfinite(deadband) and deadband >= 0.0):
            raise ValueError(f"phase estimator: deadband must be >= 0 degC, got {deadband}")
        self.deadband = float(deadband)
        self._a.deadband = self._b.deadband = self.deadband

    def update(self, T_a: float, T_b: float) -> PhaseEstimate:
        """Feed one pair of measured temperatures (degC)."""
        if not (math.isfinite(T_a) and math.isfinite(T_b)):
            raise ValueError(f"phase estimator: temperatures must be finite, got T_a={T_a!r}, "
                             f"T_b={T_b!r}")
        xa, da = self._a.update(T_a)
        xb, db = self._b.update(T_b)
        return PhaseEstimate(xa, da, xb, db)


__all__ = ["PhaseEstimate", "PhaseEstimator"]
