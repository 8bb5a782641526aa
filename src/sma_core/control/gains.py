"""Gains and settings of the controllers: defaults, the paper's values, ranges, units.

One table serves the core (each gain checked by :meth:`GainSpec.check`) and the
controller node (one declared ROS parameter per entry, with this description
and range, refused when set outside it). Names are ``<mode>.<law>.<gain>``.

The paper's printed gains and why the defaults differ (docs/control.md):

* FL position, ``K1 = 1e5, K2 = 100, K3 = 1`` on ``e'', e', e``: the error
  polynomial ``s^3 + 1e5 s^2 + 100 s + 1`` is Hurwitz but has a pole pair at
  ``|s| = 3e-3 rad/s`` (error time constant of ~2000 s) and one at -1e5 rad/s,
  which a 500 Hz loop cannot realise (``1e5 * 2 ms = 200`` per step: the
  discrete loop diverges). The reversed order ``s^3 + s^2 + 100 s + 1e5`` is
  not Hurwitz (``1 * 100 < 1e5``). The defaults place the three poles at
  ``-p`` (``K1 = 3p, K2 = 3p^2, K3 = p^3``).
* SMC position ``lambda = 500, K_SM = 16, phi = 2 deg``: lambda = 500 rad/s
  is the sample rate itself (``lambda T = 1``); ``K_SM = 16 rad/s^3`` is far
  below the model error of th''' it must dominate. ``phi`` is read as the
  width of the boundary layer in the error's units (sat(s / (lambda^2 phi))).
* Torque FL ``K1 = 1000`` and SMC ``K_SM = 16 N m/s, phi = 5e-4 N m``: the
  relative-degree-1 law neglects the mechanical lag c/k_tot (eq. 33 is
  quasi-static); with that lag a loop gain much above ~50 1/s makes the
  command chatter between the rails (a relay limit cycle: bounded by the
  drive, not divergent), and the tracking error grows. The defaults keep the
  loop linear at the paper's test amplitude.

Every default was chosen on the default rig (the shipped rigs ``default`` and
``torque``) with the bench's sensor noise, by the cut-off, the RMS
error at 0.2 and 0.6 Hz, the share of saturated commands and the command
noise at rest (docs/control.md gives the scans).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

LAWS = ("fl", "smc")
MODES = ("position", "torque")


@dataclasses.dataclass(frozen=True)
class GainSpec:
    """One gain or setting: default, the paper's value (None if it gives none), range, unit."""

    name: str
    default: float
    lower: float
    upper: float
    unit: str
    doc: str
    paper: float | None = None

    def check(self, value: object) -> float:
        """The value as a float, or ValueError naming the gain, the value and the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{self.name} must be a number ({self.unit}), got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{self.name} must be finite, got {value!r}")
        if not self.lower <= v <= self.upper:
            raise ValueError(f"{self.name} = {v:g} {self.unit} is outside "
                             f"[{self.lower:g}, {self.upper:g}] {self.unit}")
        return v


def _p3(p: float) -> tuple[float, float, float]:
    return 3.0 * p, 3.0 * p * p, p ** 3


_FL_POLE = 30.0  # rad/s, triple pole of the default position FL error equation
_K1, _K2, _K3 = _p3(_FL_POLE)

#: Every gain, by ``<mode>.<law>.<gain>``.
GAINS: Mapping[str, GainSpec] = {g.name: g for g in (
    GainSpec("position.fl.K1", _K1, 0.0, 1e6, "1/s",
             "FL position: gain on the error's second derivative (eq. 22)", 1e5),
    GainSpec("position.fl.K2", _K2, 0.0, 1e9, "1/s^2",
             "FL position: gain on the error's first derivative (eq. 22)", 100.0),
    GainSpec("position.fl.K3", _K3, 0.0, 1e12, "1/s^3",
             "FL position: gain on the error (eq. 22)", 1.0),
    GainSpec("position.smc.lambda", 30.0, 1e-3, 1e4, "1/s",
             "SMC position: pole of the sliding surface s = e'' + 2 lambda e' + lambda^2 e", 500.0),
    GainSpec("position.smc.k_sm", 2000.0, 0.0, 1e9, "rad/s^3",
             "SMC position: switching gain K_SM", 16.0),
    GainSpec("position.smc.phi", math.radians(2.0), 1e-9, 1.0, "rad",
             "SMC position: boundary layer, as an angle: sat(s / (lambda^2 phi))", math.radians(2.0)),
    GainSpec("torque.fl.K1", 50.0, 0.0, 1e6, "1/s",
             "FL torque: gain on the torque error (eq. 34)", 1000.0),
    GainSpec("torque.smc.k_sm", 0.1, 0.0, 1e3, "N*m/s",
             "SMC torque: switching gain K_SM", 16.0),
    GainSpec("torque.smc.phi", 0.0025, 1e-9, 1.0, "N*m",
             "SMC torque: boundary layer sat(s / phi), s = T_l - T_ld", 5e-4),
)}

#: Settings of the estimators and of the loop (not gains of a law).
SETTINGS: Mapping[str, GainSpec] = {g.name: g for g in (
    GainSpec("rate_hz", 500.0, 1.0, 5000.0, "Hz", "control rate (and the rate samples arrive at)", 500.0),
    GainSpec("differentiator_hz", 25.0, 0.1, 1000.0, "Hz",
             "cut-off f_c of the low-pass differentiator of theta (and of the torque)"),
    GainSpec("deadband", 0.6, 0.0, 20.0, "degC",
             "temperature change below which the phase branch is kept (sensor noise)"),
    GainSpec("stale_periods", 25.0, 1.0, 10000.0, "periods",
             "no sample for this many periods puts the output in the safe state"),
)}


def gain_names(mode: str, law: str) -> tuple[str, ...]:
    """The gains a (mode, law) pair uses."""
    check_mode_law(mode, law)
    prefix = f"{mode}.{law}."
    return tuple(n for n in GAINS if n.startswith(prefix))


def check_mode_law(mode: str, law: str) -> None:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if law not in LAWS:
        raise ValueError(f"law must be one of {', '.join(LAWS)}, got {law!r}")


def default_gains() -> dict[str, float]:
    return {n: g.default for n, g in GAINS.items()}


def paper_gains() -> dict[str, float]:
    return {n: (g.paper if g.paper is not None else g.default) for n, g in GAINS.items()}


def checked_gains(values: Mapping[str, float] | None = None) -> dict[str, float]:
    """Defaults updated by ``values``, every one checked; unknown names are an error."""
    out = default_gains()
    for name, value in (values or {}).items():
        spec = GAINS.get(name)
        if spec is None:
            raise ValueError(f"unknown gain {name!r}; gains are {', '.join(GAINS)}")
        out[name] = spec.check(value)
    return out


__all__ = ["GAINS", "GainSpec", "LAWS", "MODES", "SETTINGS", "check_mode_law", "checked_gains",
           "default_gains", "gain_names", "paper_gains"]
