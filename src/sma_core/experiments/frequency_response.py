"""Frequency response of a controller on the in-process bench, and its cut-off.

For each frequency ``f`` a fresh plant (at rest, wires at the bias steady
state) and a fresh controller run a sine reference ``A sin(2 pi f (t - t0))``
from ``t0 = lead_in`` s; after ``max(settle_s, settle_periods / f)`` s of
transient the measured output over the next ``measure_periods`` whole periods
gives the fundamental amplitude ratio and phase (``response.fundamental``,
eq. R1), the half peak-to-peak ratio, the RMS tracking error and the share of
saturated commands. The cut-off is where the ratio falls below 0.707
(``response.cutoff``); ``refine`` bisections (in log-frequency) of the grid
interval holding the crossing sharpen it.

The bang-bang bound (``bang_bang``) is measured on the same grid, with the same
windows, so the two curves and their cut-offs compare directly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..control.controller import Controller
from ..control.references import Reference
from ..model import Model
from .loop import run_controller
from .response import CUTOFF_RATIO, cutoff, fundamental, whole_periods

#: Default frequency grid (Hz): dense where the default rig's cut-offs lie.
DEFAULT_FREQUENCIES: tuple[float, ...] = (0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.7, 2.0)
#: The paper's test amplitudes: 10 deg (position), 0.0035 N m (torque).
PAPER_AMPLITUDE = {"position": math.radians(10.0), "torque": 0.0035}
#: The paper's cut-offs (Hz), simulation, at those amplitudes.
PAPER_CUTOFF_HZ = {("position", "fl"): 1.25, ("position", "smc"): 1.34,
                   ("torque", "fl"): 1.25, ("torque", "smc"): 1.25}


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """What builds a controller: law, mode, gains, settings and its internal model.

    ``model=None`` means the controller's model is the plant (a perfect model).
    """

    law: str
    mode: str
    gains: Mapping[str, float] = dataclasses.field(default_factory=dict)
    settings: Mapping[str, float] = dataclasses.field(default_factory=dict)
    model: Model | None = None

    def build(self, plant: Model, reference) -> Controller:
        return Controller(self.model if self.model is not None else plant, self.law, self.mode,
                          gains=dict(self.gains), reference=reference, settings=dict(self.settings))


@dataclasses.dataclass(frozen=True)
class Window:
    """Timing of one frequency point: lead-in, transient, measured periods."""

    lead_in: float = 0.5
    settle_s: float = 3.0
    settle_periods: float = 2.0
    measure_periods: float = 3.0

    def duration(self, f: float) -> float:
        return self.lead_in + max(self.settle_s, self.settle_periods / f) + self.measure_periods / f


@dataclasses.dataclass(frozen=True)
class Point:
    """One frequency of a response (ratios are output over reference amplitude)."""

    frequency_hz: float
    amplitude_ratio: float
    phase_deg: float
    half_peak_to_peak_ratio: float
    rms_error: float
    saturated_share: float
    mean_offset: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def measure_point(t: np.ndarray, y: np.ndarray, r: np.ndarray | None, f: float, amplitude: float,
                  window: Window, saturated: np.ndarray | None = None) -> Point:
    """The :class:`Point` of one run: fundamental of ``y`` over the measured periods."""
    mask = whole_periods(t, f, window.measure_periods)
    h = fundamental(t[mask], y[mask], f, t0=window.lead_in)
    rms = float(np.sqrt(np.mean((y[mask] - r[mask]) ** 2))) if r is not None else math.nan
    sat = float(np.mean(saturated[mask])) if saturated is not None else math.nan
    return Point(f, h.amplitude / amplitude, _wrap(h.phase_deg), h.half_peak_to_peak / amplitude,
                 rms, sat, h.mean)


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def controller_point(plant: Model, spec: ControllerSpec, amplitude: float, f: float, *,
                     window: Window = Window(), noise: bool = True, seed: int | None = 0) -> Point:
    """One frequency of a controller's response on the in-process bench."""
    ref = Reference("sine", amplitude=amplitude, frequency=f, start=window.lead_in)
    ctrl = spec.build(plant, ref)
    run = run_controller(plant, ctrl, window.duration(f), noise=noise, seed=seed)
    y = run.output(spec.mode, true=False)
    return measure_point(run.t, y, run.signals["reference"], f, amplitude, window,
                         run.signals["saturated"])


def sweep(point: Callable[[float], Point], frequencies: Sequence[float], refine: int = 2,
          threshold: float = CUTOFF_RATIO) -> tuple[list[Point], float | None]:
    """Points on a grid, refined by bisection around the first crossing of ``threshold``.

    Returns the points (sorted by frequency) and the cut-off (None: above the grid).
    """
    freqs = sorted(float(f) for f in frequencies)
    if not freqs or freqs[0] <= 0:
        raise ValueError(f"frequencies must be positive, got {frequencies}")
    points = {f: point(f) for f in freqs}
    for _ in range(max(0, refine)):
        fs = sorted(points)
        rs = [points[f].amplitude_ratio for f in fs]
        below = [i for i, r in enumerate(rs) if r < threshold]
        if not below or below[0] == 0:
            break
        k = below[0]
        mid = math.sqrt(fs[k - 1] * fs[k])
        points[mid] = point(mid)
    fs = sorted(points)
    pts = [points[f] for f in fs]
    return pts, cutoff(fs, [p.amplitude_ratio for p in pts], threshold)


def frequency_response(plant: Model, spec: ControllerSpec, amplitude: float | None = None,
                       frequencies: Sequence[float] = DEFAULT_FREQUENCIES, *, refine: int = 2,
                       window: Window = Window(), noise: bool = True,
                       seed: int | None = 0) -> tuple[list[Point], float | None]:
    """A controller's frequency response on the in-process bench and its cut-off (Hz or None)."""
    A = PAPER_AMPLITUDE[spec.mode] if amplitude is None else float(amplitude)
    if not (math.isfinite(A) and A > 0):
        raise ValueError(f"amplitude must be > 0, got {amplitude}")
    return sweep(lambda f: controller_point(plant, spec, A, f, window=window, noise=noise, seed=seed),
                 frequencies, refine)


__all__ = ["ControllerSpec", "DEFAULT_FREQUENCIES", "PAPER_AMPLITUDE", "PAPER_CUTOFF_HZ", "Point",
           "Window", "controller_point", "frequency_response", "measure_point", "sweep"]
