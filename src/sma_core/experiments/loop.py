"""A controller on the in-process simulated bench (sma_core.bench), with its internal signals.

:func:`run_controller` wraps a :class:`~sma_core.control.controller.Controller`
as the bench's ``controller(t, sample) -> u | None`` callback and runs
:func:`sma_core.bench.run_closed_loop` (the same DAQ tick, sensors and driver
safety as the plant node), so the experiments and the ROS nodes share one
closed-loop implementation. Each tick the controller observes sample ``k``
and returns its command, which acts from ``t_k+1`` (``command_delay=1``, as
over ROS). In the safe state it sends nothing (the driver's watchdog cuts
the drive).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..bench import BenchRecord, run_closed_loop
from ..control.controller import Controller, ControlStep, Measurement
from ..model import Model

#: Fields of :class:`~sma_core.control.controller.ControlStep` kept per tick.
STEP_FIELDS = tuple(f for f in ControlStep._fields if f != "reason")


@dataclasses.dataclass
class LoopRun:
    """A closed-loop run: the bench record and the controller's signals per tick.

    ``signals[name]`` for each of :data:`STEP_FIELDS` (``reference``, ``u``,
    ``sliding_variable``, ...); ``reasons`` the safe-state reasons that occurred.
    """

    bench: BenchRecord
    signals: dict[str, np.ndarray]
    reasons: tuple[str, ...]

    @property
    def t(self) -> np.ndarray:
        return self.bench.t

    def output(self, mode: str, true: bool = True) -> np.ndarray:
        """The controlled output: theta (rad) or load torque (N m); ``true``: noise-free."""
        if mode == "position":
            return self.bench.true["theta"] if true else self.bench["theta"]
        return self.bench.true["torque_meas"] if true else self.bench["torque"]


def run_controller(plant: Model, controller: Controller, duration: float, *,
                   rate_hz: float | None = None, noise: bool = True, seed: int | None = 0,
                   safety: bool = True, **bench_kwargs) -> LoopRun:
    """Run ``controller`` against ``plant`` on the in-process bench for ``duration`` s.

    ``rate_hz`` defaults to the controller's rate. ``noise``, ``seed``, ``safety``
    and further keyword arguments go to :func:`sma_core.bench.run_closed_loop`.
    """
    rate = controller.settings["rate_hz"] if rate_hz is None else float(rate_hz)
    n = int(round(duration * rate))
    cols = {f: np.full(n, math.nan) for f in STEP_FIELDS}
    cols["saturated"] = np.zeros(n, dtype=bool)
    cols["safe_state"] = np.zeros(n, dtype=bool)
    reasons: list[str] = []
    k = [0]

    def callback(t: float, sample) -> float | None:
        controller.observe(Measurement(t, sample["theta"], sample["torque"], sample["T_a"],
                                       sample["T_b"]))
        step = controller.command(t)
        i = k[0]
        if i < n:
            for f in STEP_FIELDS:
                cols[f][i] = getattr(step, f)
        k[0] = i + 1
        if step.safe_state:
            if not reasons or reasons[-1] != step.reason:
                reasons.append(step.reason)
            return None
        return step.u

    bench = run_closed_loop(plant, callback, duration, rate, noise=noise, seed=seed,
                            safety=safety, **bench_kwargs)
    return LoopRun(bench, cols, tuple(reasons))


__all__ = ["LoopRun", "STEP_FIELDS", "run_controller"]
