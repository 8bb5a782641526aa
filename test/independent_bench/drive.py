"""The lab's drive programs: an open-loop excitation and a simple closed loop of its own.

*Open loop* (:func:`holds_and_ramps`): holds at random levels (40 % at the
command's limits, which heat one wire through its band; the rest uniform),
each held for a log-uniform 0.4-5 s, and a quarter of the moves made as a
linear ramp of 1-4 s (the analog output updated at 50 Hz), so the shaft
creeps slowly as well as jumps.

*Closed loop* (:class:`AngleLoop`): a PI controller on the potentiometer
reading, at 100 Hz, following a smooth random reference (three sines of
0.03-0.25 Hz) plus a few steps, with the integrator clamped while the command
saturates. The controller sees the noisy, quantised reading, as on the bench.
"""

from __future__ import annotations

import math

import numpy as np

#: Analog output update rate during a ramp, Hz.
RAMP_UPDATE_HZ = 50.0


def holds_and_ramps(t: np.ndarray, seed: int, u_max: float = 4.0) -> np.ndarray:
    """Open-loop command u at the sample times t (-), piecewise constant."""
    rng = np.random.default_rng(seed)
    t = np.asarray(t, dtype=float)
    u = np.zeros_like(t)
    t_now, level = float(t[0]), 0.0
    while t_now < t[-1]:
        r = rng.random()
        new = (u_max * rng.choice((-1.0, 1.0)) if r < 0.4 else rng.uniform(-u_max, u_max))
        if rng.random() < 0.25:
            ramp = rng.uniform(1.0, 4.0)
            steps = max(1, int(ramp * RAMP_UPDATE_HZ))
            for j in range(1, steps + 1):
                t_j = t_now + ramp * (j - 1) / steps
                u[t >= t_j] = level + (new - level) * j / steps
            t_now += ramp
        else:
            u[t >= t_now] = new
        level = new
        t_now += math.exp(rng.uniform(math.log(0.4), math.log(5.0)))
    return u


class OpenLoop:
    """Plays a command array: holds each value until it next changes."""

    def __init__(self, u: np.ndarray):
        self.u = np.asarray(u, dtype=float)
        change = np.flatnonzero(np.diff(self.u) != 0.0) + 1
        self.next_change = np.append(change, self.u.size - 1)

    def __call__(self, k: int, y) -> tuple[float, int]:
        j = int(np.searchsorted(self.next_change, k, side='right'))
        return float(self.u[k]), int(self.next_change[j]) if j < self.next_change.size else k + 1


class AngleLoop:
    """PI angle control at ``rate_hz`` on the potentiometer reading (see the module docstring)."""

    def __init__(self, t: np.ndarray, seed: int, read_theta, *, u_max: float = 4.0,
                 rate_hz: float = 100.0, kp: float = 12.0, ki: float = 10.0,
                 amplitude: float = 0.25):
        rng = np.random.default_rng(seed)
        self.t = np.asarray(t, dtype=float)
        f = rng.uniform(0.03, 0.25, 3)
        ph = rng.uniform(0, 2 * math.pi, 3)
        a = rng.dirichlet(np.ones(3)) * amplitude
        ref = sum(a[j] * np.sin(2 * math.pi * f[j] * self.t + ph[j]) for j in range(3))
        for _ in range(max(1, int((self.t[-1] - self.t[0]) / 20.0))):
            t_s = rng.uniform(self.t[0], self.t[-1])
            ref = ref + np.where(self.t >= t_s, rng.uniform(-0.1, 0.1), 0.0)
        self.reference = np.clip(ref, -0.45, 0.45)
        self.read_theta = read_theta
        self.u_max, self.kp, self.ki = u_max, kp, ki
        period = 1.0 / rate_hz
        sample = float(np.median(np.diff(self.t)))
        self.every = max(1, int(round(period / sample)))
        self.integral = 0.0
        self.u = np.zeros_like(self.t)

    def __call__(self, k: int, y) -> tuple[float, int]:
        e = self.reference[k] - self.read_theta(k, y)
        dt = self.every * float(np.median(np.diff(self.t[:2]))) if self.t.size > 1 else 0.0
        u = self.kp * e + self.ki * self.integral
        if abs(u) < self.u_max or (u > 0) != (e > 0):
            self.integral += e * dt     # clamped integrator: no wind-up while saturated
        u = min(max(u, -self.u_max), self.u_max)
        self.u[k:k + self.every] = u
        return u, k + self.every


__all__ = ['AngleLoop', 'OpenLoop', 'holds_and_ramps']
