"""Robustness to model error: the controller's model off, the plant true.

The paper claims robustness for SMC but never shows it. Here the plant is the
true model and the controller's internal model has parameters off by
``fraction`` (default 20 %):

* one at a time: each parameter of ``parameters`` times ``1 + fraction`` and
  times ``1 - fraction``, the others true;
* all together: every parameter off by ``+-fraction`` at once, each sign drawn
  from ``numpy.random.default_rng(seed)``, for each seed.

For each case and law the cut-off (``frequency_response``) and the RMS tracking
error of a sine at ``track_hz`` are measured, so FL and SMC compare case by case.
Temperatures (A_s ... M_f) are scaled in degC, as the model holds them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..model import Model
from .frequency_response import PAPER_AMPLITUDE, ControllerSpec, Window, controller_point, frequency_response

#: The paper's identified parameters and the rig constants it does not give.
ROBUSTNESS_PARAMETERS: tuple[str, ...] = ("A_s", "A_f", "M_s", "M_f", "C", "J", "c", "R", "h", "E_a")
#: Grid around the default rig's cut-offs (Hz), refined by bisection.
ROBUSTNESS_FREQUENCIES: tuple[float, ...] = (0.6, 0.9, 1.1, 1.3, 1.6)


@dataclasses.dataclass(frozen=True)
class Case:
    """One controller model: a label and the parameter values changed from the true ones."""

    label: str
    changes: dict

    def model(self, true: Model) -> Model:
        return true.with_parameters(self.changes)


def robustness_cases(true: Model, parameters: Sequence[str] = ROBUSTNESS_PARAMETERS,
                     fraction: float = 0.2, seeds: Sequence[int] = (0, 1, 2, 3)) -> list[Case]:
    """The nominal case, then one at a time (+ and -), then all together per seed."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    for name in parameters:
        true.index(name)   # KeyError naming an unknown parameter
    cases = [Case("nominal", {})]
    for name in parameters:
        for sign, tag in ((1.0, "+"), (-1.0, "-")):
            cases.append(Case(f"{name} {tag}{fraction * 100:g}%",
                              {name: true[name] * (1.0 + sign * fraction)}))
    for seed in seeds:
        signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=len(parameters))
        cases.append(Case(f"all, seed {seed}",
                          {n: true[n] * (1.0 + s * fraction) for n, s in zip(parameters, signs)}))
    for case in cases:
        case.model(true)   # every case is a valid model (bounds, A_s < A_f, M_f < M_s)
    return cases


@dataclasses.dataclass(frozen=True)
class CaseResult:
    label: str
    law: str
    cutoff_hz: float | None
    rms_error: float           # output units, sine at track_hz
    rms_error_ratio: float     # over the amplitude
    changes: dict

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def robustness(true: Model, mode: str, laws: Sequence[str] = ("fl", "smc"), *,
               cases: Sequence[Case] | None = None, amplitude: float | None = None,
               gains: dict | None = None, frequencies: Sequence[float] = ROBUSTNESS_FREQUENCIES,
               refine: int = 2, track_hz: float = 0.5, window: Window = Window(),
               noise: bool = True, seed: int | None = 0, progress=None) -> list[CaseResult]:
    """Cut-off and RMS tracking error per case and law (see the module docstring)."""
    A = PAPER_AMPLITUDE[mode] if amplitude is None else float(amplitude)
    cases = robustness_cases(true) if cases is None else list(cases)
    out = []
    for case in cases:
        model = case.model(true)
        for law in laws:
            spec = ControllerSpec(law, mode, dict(gains or {}), model=model)
            _, fc = frequency_response(true, spec, A, frequencies, refine=refine, window=window,
                                       noise=noise, seed=seed)
            p = controller_point(true, spec, A, track_hz, window=window, noise=noise, seed=seed)
            r = CaseResult(case.label, law, fc, p.rms_error, p.rms_error / A, dict(case.changes))
            out.append(r)
            if progress is not None:
                progress(r)
    return out


__all__ = ["Case", "CaseResult", "ROBUSTNESS_FREQUENCIES", "ROBUSTNESS_PARAMETERS", "robustness",
           "robustness_cases"]
