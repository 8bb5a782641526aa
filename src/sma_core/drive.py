"""The differential current driver: drive law and its clipping.

    i_a = i_bias + i_gain * u,   i_b = i_bias - i_gain * u   (A)

with ``u`` clipped to ``[-u_max, u_max]`` (paper: 0.4 A, 0.1 A, 4, so both
currents stay in [0, 0.8] A). A NaN or infinite command is not a command: the
driver refuses it (:class:`InvalidCommand`) and the caller cuts the currents.
"""

from __future__ import annotations

import math

import numpy as np

from .rig import Rig


class InvalidCommand(ValueError):
    """A drive command that is NaN or infinite."""


def clip_command(u: float, rig: Rig) -> float:
    """u clipped to [-u_max, u_max]; NaN/inf raises :class:`InvalidCommand`."""
    if not math.isfinite(u):
        raise InvalidCommand(f"drive command u={u!r} is not a finite number")
    return min(max(float(u), -rig.u_max), rig.u_max)


def currents(u, rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """Wire currents (A) for commands ``u`` (array or scalar), clipped as the driver does.

    Raises :class:`InvalidCommand` naming the first non-finite sample.
    """
    u = np.asarray(u, dtype=float)
    bad = ~np.isfinite(u)
    if bad.any():
        k = int(np.flatnonzero(bad.ravel())[0])
        raise InvalidCommand(f"drive command u[{k}]={u.ravel()[k]!r} is not a finite number")
    uc = np.clip(u, -rig.u_max, rig.u_max)
    return rig.i_bias + rig.i_gain * uc, rig.i_bias - rig.i_gain * uc


def command_from_currents(i_a, i_b, rig: Rig) -> np.ndarray:
    """The differential command that gives currents (i_a, i_b): u = (i_a - i_b) / (2 i_gain)."""
    return (np.asarray(i_a, dtype=float) - np.asarray(i_b, dtype=float)) / (2.0 * rig.i_gain)
