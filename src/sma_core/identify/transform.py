"""The fitter's coordinates: physical parameters <-> an unconstrained-ish box of O(1) numbers.

The optimiser works on a vector ``z`` in a box, one coordinate per free
parameter, chosen so that

* the physical ordering holds by construction: when both ends of a
  transformation band are free, the band is carried by its lower end and its
  width, ``A_f = A_s + w_A`` and ``M_s = M_f + w_M`` with ``w > 0`` (so
  ``A_s < A_f`` and ``M_f < M_s`` for every ``z`` in the box);
* every coordinate is of order one, so a finite-difference step and the trust
  region mean the same thing for a temperature (degC), an inertia (kg m^2) and
  a latent heat (J/kg): positive parameters whose bounds span more than a
  factor :data:`LOG_SPAN` are fitted in ``log10``; the others linearly,
  ``z = (p - p_ref) / scale``.

A band end that is free while the other is held is bounded so that the
ordering still holds (e.g. free ``A_s`` below a held ``A_f``).

**Working-stress anchor.** An effect with a ``phase_temperature`` hook (e.g.
``stress_dependent_transformation``) moves the whole band by an offset that
depends on its parameters (``shift (stress - stress_ref)``); with the
kernel's reference stress far from the wire's working stress, a small change
of the effect's parameter moves the band by tens of degrees and the fit
crawls along a narrow valley. With ``anchor`` (a wire stress in Pa, the
record's median) and all four band temperatures free, the band coordinates
are the band *the wire sees at the anchor stress*, ``A_x,w = A_x - offset``
with ``offset`` the hooks' phase-temperature change at that stress: the
effect's parameters then change only how the band moves *with* stress.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..effects.base import PHASE_REFERENCE_STRESS
from ..model import Model

#: A positive parameter whose bounds span more than this factor is fitted in log10.
LOG_SPAN = 30.0
#: Smallest transformation band width the fit allows, degC.
MIN_BAND = 0.5
#: Band pairs (lower end, upper end).
BANDS = (("A_s", "A_f"), ("M_f", "M_s"))


@dataclasses.dataclass(frozen=True)
class Coordinate:
    """One fitted coordinate: what it is, its box and its scale."""

    name: str          # the physical parameter it sets (a band's upper end for a width)
    kind: str          # "linear", "log" or "width" (of the band that ends at ``name``)
    lower: float       # box in z
    upper: float
    ref: float = 0.0   # linear: p = ref + scale z
    scale: float = 1.0
    base: str = ""     # width: the band's lower end


class Transform:
    """Map between a model's free parameters and the fit coordinates ``z``.

    Parameters
    ----------
    model : the model whose parameters are fitted (its values are the start).
    free : names of the free parameters (any of ``model.names``).
    """

    def __init__(self, model: Model, free: Sequence[str], anchor: float | None = None):
        free = list(dict.fromkeys(free))
        for name in free:
            model.index(name)
        self.model = model
        self.free: tuple[str, ...] = tuple(free)
        coords: list[Coordinate] = []
        free_set = set(free)
        band_names = {n for pair in BANDS for n in pair}
        phase_effects = [e for e in model.effects if "phase_temperature" in type(e).hooks()]
        self.anchor = (float(anchor) if anchor is not None and phase_effects
                       and band_names <= free_set else None)
        self._phase_effects = phase_effects
        for name in free:
            spec = model.spec(name)
            lo, hi = spec.lower, spec.upper
            pair = next((b for b in BANDS if name in b), None)
            if pair is not None:
                low_end, high_end = pair
                if name == low_end and high_end in free_set:
                    hi = min(hi, model.spec(high_end).upper - MIN_BAND)
                if name == high_end and low_end in free_set:
                    span = hi - model.spec(low_end).lower
                    coords.append(Coordinate(name, "width", math.log10(MIN_BAND), math.log10(span),
                                             base=low_end))
                    continue
                if name == high_end:
                    lo = max(lo, model[low_end] + MIN_BAND)
                elif high_end not in free_set:
                    hi = min(hi, model[high_end] - MIN_BAND)
                coords.append(Coordinate(name, "linear", (lo - 0.0) / 10.0, hi / 10.0, 0.0, 10.0))
                continue
            if lo > 0 and hi / lo > LOG_SPAN:
                coords.append(Coordinate(name, "log", math.log10(lo), math.log10(hi)))
            else:
                default = abs(spec.default) if spec.default else 0.0
                scale = max(default, (hi - lo) / 20.0)
                ref = 0.0 if lo <= 0.0 <= hi else lo
                coords.append(Coordinate(name, "linear", (lo - ref) / scale, (hi - ref) / scale,
                                         ref, scale))
        self.coords: tuple[Coordinate, ...] = tuple(coords)
        self.lower = np.array([c.lower for c in coords])
        self.upper = np.array([c.upper for c in coords])

    def __len__(self) -> int:
        return len(self.coords)

    # ------------------------------------------------------------------
    def phase_offset(self, values: dict[str, float]) -> float:
        """The phase_temperature hooks' change of the phase temperature at the anchor (degC)."""
        if self.anchor is None:
            return 0.0
        Tp = 0.0
        for e in self._phase_effects:
            vec = np.array([values.get(f"{e.name}.{p.name}", self.model[f"{e.name}.{p.name}"])
                            for p in type(e).parameters])
            Tp = float(type(e).phase_temperature(Tp, self.anchor, PHASE_REFERENCE_STRESS, 0.0,
                                                 vec))
        return Tp

    def values(self, z: np.ndarray) -> dict[str, float]:
        """Physical values of the free parameters for coordinates ``z``."""
        z = np.clip(np.asarray(z, dtype=float), self.lower, self.upper)
        out: dict[str, float] = {}
        for c, zi in zip(self.coords, z):
            if c.kind == "width":
                continue
            spec = self.model.spec(c.name)
            p = c.ref + c.scale * zi if c.kind == "linear" else 10.0 ** zi
            out[c.name] = min(max(p, spec.lower), spec.upper)
        for c, zi in zip(self.coords, z):
            if c.kind == "width":
                # A_f = A_s + w_A (M_s = M_f + w_M), held inside the upper end's bounds
                spec = self.model.spec(c.name)
                out[c.name] = min(max(out[c.base] + 10.0 ** zi, spec.lower), spec.upper)
        if self.anchor is not None:
            # band at the anchor stress -> nominal band: A_x = A_x,w + offset, kept in bounds
            offset = self.phase_offset(out)
            for low, high in BANDS:
                lo_spec, hi_spec = self.model.spec(low), self.model.spec(high)
                lo = min(max(out[low] + offset, lo_spec.lower), hi_spec.upper - MIN_BAND)
                hi = min(max(out[high] + offset, lo + MIN_BAND), hi_spec.upper)
                out[low], out[high] = lo, hi
        return out

    def to_model(self, z: np.ndarray) -> Model:
        """The model with the free parameters set from ``z``."""
        return self.model.with_parameters(self.values(z))

    def coordinates(self, model: Model | None = None) -> np.ndarray:
        """``z`` of a model's current values (default: the start model), inside the box."""
        m = model if model is not None else self.model
        offset = 0.0
        if self.anchor is not None:
            offset = self.phase_offset({n: m[n] for n in self.free if "." in n})
        z = np.empty(len(self.coords))
        for k, c in enumerate(self.coords):
            p = m[c.name] - (offset if c.name in ("A_s", "A_f", "M_s", "M_f") else 0.0)
            if c.kind == "linear":
                z[k] = (p - c.ref) / c.scale
            elif c.kind == "log":
                z[k] = math.log10(max(p, 10.0 ** c.lower))
            else:
                z[k] = math.log10(max(m[c.name] - m[c.base], MIN_BAND))
        return np.clip(z, self.lower, self.upper)

    def with_band(self, z: np.ndarray, band: dict[str, float]) -> np.ndarray:
        """``z`` with its band coordinates set to ``band`` (the band the wire sees at the anchor
        stress when anchored, else the nominal band); names not free are ignored."""
        z = np.array(z, dtype=float, copy=True)
        for k, c in enumerate(self.coords):
            if c.kind == "linear" and c.name in band:
                z[k] = (band[c.name] - c.ref) / c.scale
            elif c.kind == "width" and c.name in band and c.base in band:
                z[k] = math.log10(max(band[c.name] - band[c.base], MIN_BAND))
        return np.clip(z, self.lower, self.upper)

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d p / d z (rows: free parameters in ``free`` order, columns: coordinates)."""
        z = np.clip(np.asarray(z, dtype=float), self.lower, self.upper)
        n = len(self.coords)
        if self.anchor is not None:
            base = self.values(z)
            D = np.zeros((n, n))
            for j in range(n):
                h = 1e-6 * max(1.0, abs(z[j]))
                zj = z.copy()
                zj[j] = zj[j] + h if zj[j] + h <= self.upper[j] else zj[j] - h
                vj = self.values(zj)
                D[:, j] = [(vj[nm] - base[nm]) / (zj[j] - z[j]) for nm in self.free]
            return D
        D = np.zeros((n, n))
        row = {name: k for k, name in enumerate(self.free)}
        col = {c.name: k for k, c in enumerate(self.coords)}
        for k, (c, zi) in enumerate(zip(self.coords, z)):
            i = row[c.name]
            if c.kind == "linear":
                D[i, k] = c.scale
            elif c.kind == "log":
                D[i, k] = math.log(10.0) * 10.0 ** zi
            else:
                D[i, k] = math.log(10.0) * 10.0 ** zi
                D[i, col[c.base]] = self.coords[col[c.base]].scale
        return D


__all__ = ["BANDS", "Coordinate", "LOG_SPAN", "MIN_BAND", "Transform"]
