"""The DAQ's sensor channels: additive noise and ADC quantisation, seeded.

A reading of channel ``c`` is the model's sensor output ``y`` (after any sensor
effect, e.g. ``temperature_sensor_lag``) plus white Gaussian noise, clipped to
the converter's input range and rounded to its code step::

    y_read = lower + step * round((clip(y + sigma * n, lower, upper) - lower) / step),
    n ~ N(0, 1)                                                                  (S1)

so a reading saturates at the rails as a real ADC does and only takes values
on the code grid. Noise is drawn from one ``numpy.random.Generator`` per
:class:`Sensors`, in a fixed channel order, so a seed and the same sequence of
reads give the same readings.

The default channels model a bench with a 16-bit multifunction DAQ (a board of
the NI USB-6211 class: 16-bit AI on +-10 V, random noise about 229 uV rms on
that range, i.e. 0.7 LSB) and a thermocouple front end of 0.1 degC resolution.
Each :class:`ChannelSpec` states its range, step and noise and why.

Channel names are those of a measurement record (``shared/spec/data-format.md``):
``theta`` (rad), ``torque`` (N*m), ``T_a``, ``T_b`` (degC), ``i_a``, ``i_b`` (A).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

#: Measured channels, in the order noise is drawn.
SENSOR_CHANNELS: tuple[str, ...] = ("theta", "torque", "T_a", "T_b", "i_a", "i_b")

_BLOCK = 4096

#: Where each measured channel comes from in ``Stepper.observe()`` / ``Trajectory``.
MODEL_OUTPUT: dict[str, str] = {
    "theta": "theta_meas", "torque": "torque_meas", "T_a": "T_a_meas", "T_b": "T_b_meas",
    "i_a": "i_a", "i_b": "i_b",
}


@dataclasses.dataclass(frozen=True)
class ChannelSpec:
    """One DAQ channel: converter range [lower, upper], code step, noise std, all in ``unit``."""

    name: str
    unit: str
    lower: float
    upper: float
    step: float
    noise_std: float
    source: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"channel {self.name!r}: range must be finite with lower < upper, "
                             f"got [{self.lower}, {self.upper}]")
        if not (math.isfinite(self.step) and 0.0 <= self.step <= self.upper - self.lower):
            raise ValueError(f"channel {self.name!r}: step must be in [0, upper - lower], "
                             f"got {self.step}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"channel {self.name!r}: noise_std must be >= 0, got {self.noise_std}")

    @classmethod
    def adc(cls, name: str, unit: str, lower: float, upper: float, bits: int,
            noise_lsb: float, source: str) -> ChannelSpec:
        """A channel read by a ``bits``-bit converter spanning [lower, upper]; noise in LSB."""
        if not 1 <= bits <= 32:
            raise ValueError(f"channel {name!r}: bits must be in [1, 32], got {bits}")
        step = (upper - lower) / 2 ** bits
        return cls(name, unit, lower, upper, step, noise_lsb * step, source)

    def replace(self, **changes) -> ChannelSpec:
        return dataclasses.replace(self, **changes)


#: The default bench's channels (see the module docstring for the DAQ assumed).
DEFAULT_CHANNELS: dict[str, ChannelSpec] = {
    "theta": ChannelSpec.adc(
        "theta", "rad", -math.pi, math.pi, 16, 1.0,
        "precision potentiometer over the full 16-bit +-10 V AI range, 2 pi rad full scale: "
        "step 9.6e-5 rad (0.0055 deg); noise 1 LSB rms = DAQ input noise (0.7 LSB) plus "
        "wiper noise"),
    "torque": ChannelSpec.adc(
        "torque", "N*m", -0.05, 0.05, 16, 10.0,
        "flexure load cell and bridge amplifier into the 16-bit AI, +-0.05 N*m full scale "
        "(14x the paper's 0.0035 N*m test amplitude): step 1.5e-6 N*m; noise 10 LSB "
        "= 1.5e-5 N*m rms, bridge-amplifier noise dominating (0.03 % of full scale)"),
    "T_a": ChannelSpec(
        "T_a", "degC", -50.0, 250.0, 0.1, 0.1,
        "type-K thermocouple on wire a, amplifier/converter of 0.1 degC resolution over "
        "-50..250 degC; 0.1 degC rms noise (fine-gauge junction picking up drive ripple)"),
    "T_b": ChannelSpec(
        "T_b", "degC", -50.0, 250.0, 0.1, 0.1,
        "type-K thermocouple on wire b, as T_a"),
    "i_a": ChannelSpec.adc(
        "i_a", "A", -1.0, 1.0, 16, 6.0,
        "current sense (shunt amplifier, 10 V/A) into the 16-bit +-10 V AI: step 3.1e-5 A; "
        "noise 6 LSB = 0.18 mA rms, shunt-amplifier noise and driver ripple"),
    "i_b": ChannelSpec.adc(
        "i_b", "A", -1.0, 1.0, 16, 6.0,
        "current sense of wire b, as i_a"),
}


def quantise(y, lower, upper, step) -> np.ndarray:
    """ADC transfer (eq. S1 without noise): clip to [lower, upper], round to the code grid.

    Arguments broadcast (one range per channel on the last axis). A NaN stays
    NaN (no reading); where ``step == 0`` the value is only clipped.
    """
    y = np.clip(np.asarray(y, dtype=float), lower, upper)
    step = np.asarray(step, dtype=float)
    safe = np.where(step > 0.0, step, 1.0)
    rounded = np.minimum(lower + np.round((y - lower) / safe) * safe, upper)
    return np.where(step > 0.0, rounded, y)


class Sensors:
    """Noisy, quantised readings of the model's sensor outputs (eq. S1).

    Parameters
    ----------
    channels : mapping name -> ChannelSpec, optional
        Overrides of :data:`DEFAULT_CHANNELS` (the others keep their defaults).
    seed : int or numpy Generator, optional
        Seed of the noise (``None``: fresh entropy; not reproducible).
    noise : bool
        Add the noise of each channel (default True).
    quantise : bool
        Clip and round to each converter's range and step (default True).
    load_cell : bool
        False: the bench has no load cell and ``torque`` reads NaN.

    >>> s = Sensors(seed=1)
    >>> s.read(stepper.observe())   # {'theta': ..., 'torque': ..., 'T_a': ..., ...}
    """

    def __init__(self, channels: Mapping[str, ChannelSpec] | None = None, *,
                 seed: int | np.random.Generator | None = None, noise: bool = True,
                 quantise: bool = True, load_cell: bool = True):
        specs = dict(DEFAULT_CHANNELS)
        for name, spec in (channels or {}).items():
            if name not in specs:
                raise KeyError(f"unknown sensor channel {name!r}; channels are "
                               f"{', '.join(SENSOR_CHANNELS)}")
            if not isinstance(spec, ChannelSpec):
                raise TypeError(f"channel {name!r} must be a ChannelSpec, got {type(spec).__name__}")
            specs[name] = spec
        self.channels: dict[str, ChannelSpec] = specs
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.noise = bool(noise)
        self.quantise = bool(quantise)
        self.load_cell = bool(load_cell)
        self._lower = np.array([specs[c].lower for c in SENSOR_CHANNELS])
        self._upper = np.array([specs[c].upper for c in SENSOR_CHANNELS])
        self._step = np.array([specs[c].step for c in SENSOR_CHANNELS])
        self._std = np.array([specs[c].noise_std for c in SENSOR_CHANNELS])
        self._block = np.empty(0)
        self._next = 0

    def _index(self, channels) -> np.ndarray:
        if channels is None:
            return np.arange(len(SENSOR_CHANNELS))
        unknown = [c for c in channels if c not in SENSOR_CHANNELS]
        if unknown:
            raise KeyError(f"unknown sensor channel(s) {unknown}; channels are "
                           f"{', '.join(SENSOR_CHANNELS)}")
        return np.array([SENSOR_CHANNELS.index(c) for c in channels], dtype=int)

    def _apply(self, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Eq. S1 on an array whose last axis runs over the channels ``idx``."""
        if self.noise:
            y = y + self._std[idx] * self.rng.standard_normal(y.shape)
        if self.quantise:
            y = quantise(y, self._lower[idx], self._upper[idx], self._step[idx])
        if not self.load_cell:
            y[..., idx == 1] = np.nan
        return y

    def _normal(self) -> float:
        """The next standard normal of this Sensors' stream (drawn in blocks, for speed)."""
        if self._next >= self._block.size:
            self._block = self.rng.standard_normal(_BLOCK)
            self._next = 0
        self._next += 1
        return float(self._block[self._next - 1])

    def read(self, observation: Mapping[str, float],
             channels: tuple[str, ...] | None = None) -> dict[str, float]:
        """One reading (eq. S1) from ``Stepper.observe()`` or a record-named mapping.

        ``channels``: the channels to read (default: all of :data:`SENSOR_CHANNELS`);
        noise is drawn for those only, in that order. The scalar path of the
        real-time node: plain floats, no array work.
        """
        names = SENSOR_CHANNELS if channels is None else channels
        out = {}
        for c in names:
            spec = self.channels.get(c)
            if spec is None:
                raise KeyError(f"unknown sensor channel {c!r}; channels are "
                               f"{', '.join(SENSOR_CHANNELS)}")
            y = float(_lookup(observation, c))
            if self.noise:
                y += spec.noise_std * self._normal()
            if self.quantise and y == y:
                y = min(max(y, spec.lower), spec.upper)
                if spec.step > 0.0:
                    y = min(spec.lower + round((y - spec.lower) / spec.step) * spec.step,
                            spec.upper)
            if c == "torque" and not self.load_cell:
                y = math.nan
            out[c] = y
        return out

    def read_arrays(self, outputs: Mapping[str, np.ndarray],
                    channels: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Readings of whole series, e.g. ``Sensors().read_arrays(traj.measured())``."""
        idx = self._index(channels)
        names = [SENSOR_CHANNELS[j] for j in idx]
        y = np.stack([np.asarray(_lookup(outputs, c), dtype=float) for c in names], axis=-1)
        out = self._apply(y, idx)
        return {c: out[..., j] for j, c in enumerate(names)}


def _lookup(values: Mapping, channel: str):
    """The sensor output for ``channel``: the model's ``*_meas`` name first, else the record name."""
    for key in (MODEL_OUTPUT[channel], channel):
        if key in values:
            return values[key]
    raise KeyError(f"no value for sensor channel {channel!r} (looked for "
                   f"{MODEL_OUTPUT[channel]!r} and {channel!r})")


__all__ = ["ChannelSpec", "DEFAULT_CHANNELS", "MODEL_OUTPUT", "SENSOR_CHANNELS", "Sensors",
           "quantise"]
