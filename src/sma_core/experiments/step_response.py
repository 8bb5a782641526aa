"""Step response of a controller on the in-process bench: settling time and overshoot.

A fresh plant at rest and a fresh controller hold the output at 0 for
``lead_in`` s, then the reference steps to ``amplitude``; the measured output
gives the measures of ``response.step_measures`` (settling within ``band`` of
the step, overshoot in % of the step, rise time 10-90 %).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..control.references import Reference
from ..model import Model
from .frequency_response import PAPER_AMPLITUDE, ControllerSpec
from .loop import LoopRun, run_controller
from .response import StepMeasures, step_measures

#: The paper's SMC position step response: settling about 0.6 s.
PAPER_SETTLING_S = 0.6


@dataclasses.dataclass
class StepResult:
    measures: StepMeasures
    run: LoopRun
    amplitude: float
    lead_in: float
    band: float


def step_response(plant: Model, spec: ControllerSpec, amplitude: float | None = None, *,
                  duration: float = 4.0, lead_in: float = 0.5, band: float = 0.02,
                  noise: bool = True, seed: int | None = 0) -> StepResult:
    """Run a step of ``amplitude`` (rad or N m; default the paper's) and measure it."""
    A = PAPER_AMPLITUDE[spec.mode] if amplitude is None else float(amplitude)
    if not (math.isfinite(A) and A != 0):
        raise ValueError(f"amplitude must be finite and non-zero, got {amplitude}")
    if not (duration > lead_in >= 0):
        raise ValueError(f"duration ({duration} s) must exceed lead_in ({lead_in} s)")
    ref = Reference("step", amplitude=A, start=lead_in)
    run = run_controller(plant, spec.build(plant, ref), lead_in + duration, noise=noise, seed=seed)
    y = run.output(spec.mode, true=False)
    before = run.t < lead_in
    y0 = float(np.mean(y[before][-50:])) if before.any() else 0.0
    return StepResult(step_measures(run.t, y, lead_in, y0, A, band), run, A, lead_in, band)


__all__ = ["PAPER_SETTLING_S", "StepResult", "step_response"]
