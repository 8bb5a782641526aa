"""The lab's instruments: what its DAQ reads, and how it drives the wires.

Each reading is the instrument's true value plus white Gaussian noise,
clipped to the converter's span and rounded to its code step::

    reading = lo + step * round((clip(x + sigma n, lo, hi) - lo) / step),  n ~ N(0, 1)     (I1)

The lab's choices (not the suite's):

* potentiometer: conductive-plastic track over 2 pi rad into a 14-bit
  converter: step 3.8e-4 rad, noise 4e-4 rad rms (wiper and converter);
* thermocouples: type K into a cold-junction-compensated converter of
  0.25 degC resolution (MAX31855 class), noise 0.2 degC rms;
* current sense: shunt amplifier into a 12-bit converter over 0-1 A: step
  2.4e-4 A, noise 0.5 mA rms;
* load cell (only when the rig has an elastic load): +-0.05 N m, 16 bits,
  noise 2e-5 N m rms.

Currents are logged either as *commanded* (``i_bias +- i_gain u`` from the
rig file's nominal drive law, piecewise constant, as many drivers log them)
or as *sensed* through the current sense above.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class Converter:
    """One channel: span [lo, hi], code step and noise rms, in the channel's unit."""

    lo: float
    hi: float
    step: float
    noise: float

    def read(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Eq. I1."""
        x = np.asarray(x, dtype=float) + self.noise * rng.standard_normal(np.shape(x))
        x = np.clip(x, self.lo, self.hi)
        return self.lo + self.step * np.round((x - self.lo) / self.step)


CONVERTERS: dict[str, Converter] = {
    'theta': Converter(-math.pi, math.pi, 2 * math.pi / 2 ** 14, 4e-4),
    'T_a': Converter(-50.0, 300.0, 0.25, 0.2),
    'T_b': Converter(-50.0, 300.0, 0.25, 0.2),
    'i_a': Converter(0.0, 1.0, 1.0 / 2 ** 12, 5e-4),
    'i_b': Converter(0.0, 1.0, 1.0 / 2 ** 12, 5e-4),
    'torque': Converter(-0.05, 0.05, 0.1 / 2 ** 16, 2e-5),
}


def commanded_currents(u: np.ndarray, nominal: dict) -> tuple[np.ndarray, np.ndarray]:
    """What a driver that logs its set-points writes: the nominal drive law, u clipped (A)."""
    uc = np.clip(np.asarray(u, dtype=float), -nominal['u_max'], nominal['u_max'])
    return nominal['i_bias'] + nominal['i_gain'] * uc, nominal['i_bias'] - nominal['i_gain'] * uc


__all__ = ['CONVERTERS', 'Converter', 'commanded_currents']
