"""The physical limit: the bang-bang bound on the amplitude reachable at a frequency.

The drive is bounded, ``|u| <= u_max``. At frequency ``f`` the command that
pushes the output furthest each half period is full drive in phase with the
reference, ``u = u_max sgn(sin(2 pi f (t - t0)))`` (bang-bang): one wire
heated at the full 0.8 A while the other cools at 0 A, then the reverse. Its
steady output amplitude ``A_bb(f)`` bounds what any controller can reach at
``f`` on that rig; a reference of amplitude ``A`` can be followed at a ratio of
0.707 only below the *bound cut-off*, where ``A_bb(f) / A = 0.707``. Each
controller's cut-off is reported as a fraction of it at the same amplitude.

Measured on the same bench (sensors and all), with the same windows and the
same fundamental fit as the controllers (``frequency_response``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..bench import run_open_loop
from ..model import Model
from .frequency_response import DEFAULT_FREQUENCIES, PAPER_AMPLITUDE, Point, Window, measure_point, sweep


def bang_bang_command(f: float, u_max: float, start: float):
    """u(t) = u_max sgn(sin(2 pi f (t - start))) for t >= start, 0 before."""
    w = 2.0 * math.pi * f

    def u(t: float) -> float:
        if t < start:
            return 0.0
        return u_max if math.sin(w * (t - start)) >= 0.0 else -u_max
    return u


def bang_bang_point(plant: Model, mode: str, amplitude: float, f: float, *,
                    window: Window = Window(), noise: bool = True, seed: int | None = 0) -> Point:
    """One frequency of the bound: the bang-bang response's ratio to ``amplitude``."""
    if mode not in ("position", "torque"):
        raise ValueError(f"mode must be position or torque, got {mode!r}")
    rig = plant.rig_with_values()
    u = bang_bang_command(f, rig.u_max, window.lead_in)
    rec = run_open_loop(plant, u, window.duration(f), noise=noise, seed=seed)
    y = rec["theta"] if mode == "position" else rec["torque"]
    w = 2.0 * math.pi * f
    r = np.where(rec.t >= window.lead_in, amplitude * np.sin(w * (rec.t - window.lead_in)), 0.0)
    return measure_point(rec.t, y, r, f, amplitude, window, np.ones(rec.t.size, dtype=bool))


def bang_bang_bound(plant: Model, mode: str, amplitude: float | None = None,
                    frequencies: Sequence[float] = DEFAULT_FREQUENCIES, *, refine: int = 2,
                    window: Window = Window(), noise: bool = True,
                    seed: int | None = 0) -> tuple[list[Point], float | None]:
    """The bound curve on a grid and its cut-off at ``amplitude`` (Hz; None: above the grid)."""
    A = PAPER_AMPLITUDE[mode] if amplitude is None else float(amplitude)
    if not (math.isfinite(A) and A > 0):
        raise ValueError(f"amplitude must be > 0, got {amplitude}")
    return sweep(lambda f: bang_bang_point(plant, mode, A, f, window=window, noise=noise, seed=seed),
                 frequencies, refine)


__all__ = ["bang_bang_bound", "bang_bang_command", "bang_bang_point"]
