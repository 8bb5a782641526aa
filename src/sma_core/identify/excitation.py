"""Identification experiments: drive commands that make every effect show.

A record identifies what it excites. The phase law needs each wire heated
through (part of) its transformation band and cooled back, with reversals at
many temperatures (minor loops); the heat balance needs holds long against the
wire's thermal time constant (m_w c_p / (h A + C), about 0.8 s) and short
ones; the mechanics needs fast moves, slow creeping and reversals of the
shaft. :func:`random_steps` gives all of these: a multi-level pseudo-random
sequence whose levels span the whole command range and whose dwell times are
log-uniform from fractions of a thermal time constant to several of them.
"""

from __future__ import annotations

import numpy as np


def random_steps(t: np.ndarray, *, seed: int, u_max: float = 4.0, dwell=(0.3, 6.0),
                 extreme_share: float = 0.4) -> np.ndarray:
    """A multi-level pseudo-random drive command u(t) (-), held between random switch times.

    Parameters
    ----------
    t : sample times, s.
    seed : seed of the generator (every record its own).
    u_max : command range [-u_max, u_max].
    dwell : (shortest, longest) hold, s; log-uniform in between.
    extreme_share : share of holds at +-u_max (full heating of one wire), the
        rest uniform in the range.
    """
    t = np.asarray(t, dtype=float)
    rng = np.random.default_rng(seed)
    u = np.empty_like(t)
    k = 0
    t_next = t[0]
    level = 0.0
    lo, hi = np.log(dwell[0]), np.log(dwell[1])
    for i, ti in enumerate(t):
        if ti >= t_next:
            if rng.random() < extreme_share:
                level = u_max * (1.0 if rng.random() < 0.5 else -1.0)
            else:
                level = rng.uniform(-u_max, u_max)
            t_next = ti + float(np.exp(rng.uniform(lo, hi)))
            k += 1
        u[i] = level
    return u


__all__ = ["random_steps"]
