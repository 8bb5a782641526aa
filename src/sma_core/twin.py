"""The live twin: the model run beside the bench, one sample at a time. ROS-free.

A :class:`Twin` takes each sample of the driver (its stamp, measured wire
currents and measured outputs) and advances the model by one sample with the
kernel's one-step API (:class:`sma_core.simulate.Stepper`), free-run: the
model sees the measured *inputs* only, never the measured outputs, exactly as
the offline comparison (:mod:`sma_core.identify.compare`) simulates a record.
For every sample it gives

- the prediction ``theta_hat`` (rad), ``torque_hat`` (N m, load cell),
  ``T_a_hat``, ``T_b_hat`` (degC): the simulator's sensor channels
  (``theta_meas``, ``torque_meas``, ``T_a_meas``, ``T_b_meas``, as
  :data:`sma_core.identify.problem.PREDICTS` maps them);
- the error ``y - y_hat`` per channel (measured minus predicted);
- a running fit % per channel over the last ``window`` samples (data-format.md)::

      fit% = 100 (1 - ||y - y_hat|| / ||y - mean(y)||)

  NaN until the window holds two samples, for a constant window, and for a
  channel the bench does not measure (torque without a load cell: NaN).

Timing is the driver contract's zero-order hold: the currents of sample k act
over [t_k, t_{k+1}), so sample k+1's prediction integrates t_{k+1} - t_k with
sample k's currents. The first sample sets the initial state: its measured
angle and wire temperatures (the steady state of its currents when a
temperature is not finite), the martensite fractions from cold, as
``simulate(model, t, currents=(i_a, i_b), theta0=theta[0], T0=(T_a[0], T_b[0]))``
does; the twin's prediction equals that offline simulation of the same record
(``test/test_twin.py`` states the tolerance). A stamp not after the previous
one, or a step longer than ``GAP_PERIODS`` sample periods (a driver restart, a
gap), starts a new free run from that sample, as a record's segments are
simulated offline.

Ambient inputs: ``T_amb`` and ``T_tablet`` (degC) may be given with a sample;
a changed value rebuilds the stepper with the new parameter (the state
carries over), so it costs a kernel set-up, not a recompile.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .model import Model
from .records.types import GAP_PERIODS
from .simulate import DEFAULT_DT_MAX, Stepper

#: Output channels of the twin, in order, and the simulator channel that predicts each.
CHANNELS: tuple[str, ...] = ("theta", "torque", "T_a", "T_b")
PREDICTED_BY: dict[str, str] = {"theta": "theta_meas", "torque": "torque_meas",
                                "T_a": "T_a_meas", "T_b": "T_b_meas"}
#: Default sliding window of the running fit %, samples (10 s at 500 Hz).
DEFAULT_WINDOW = 5000
AMBIENT = ("T_amb", "T_tablet")


class TwinStep(NamedTuple):
    """The twin's answer to one sample. ``predicted``, ``error`` and ``fit_percent`` are
    in :data:`CHANNELS` order (rad, N m, degC, degC; fit in %); ``run`` counts the
    free runs (0 for the first), ``index`` the sample within this run."""

    t: float
    predicted: tuple[float, float, float, float]
    error: tuple[float, float, float, float]
    fit_percent: tuple[float, float, float, float]
    xi: tuple[float, float]
    run: int
    index: int

    def as_dict(self) -> dict:
        out = {"t": self.t, "run": self.run, "index": self.index,
               "xi_a": self.xi[0], "xi_b": self.xi[1]}
        for c, p, e, f in zip(CHANNELS, self.predicted, self.error, self.fit_percent):
            out[f"{c}_hat"] = p
            out[f"{c}_error"] = e
            out[f"{c}_fit_percent"] = f
        return out


class SlidingFit:
    """fit % of one channel over the last ``window`` samples, O(1) per sample.

    Keeps ring buffers of y and of the error and their running sums (y taken
    relative to the first value, against cancellation), summed afresh from the
    buffers every ``window`` samples so rounding does not accumulate. A sample
    with y or the error not finite makes the fit NaN while it is in the window."""

    def __init__(self, window: int):
        if int(window) < 2:
            raise ValueError(f"window must be at least 2 samples, got {window!r}")
        self.window = int(window)
        self.reset()

    def reset(self) -> None:
        self._y = [0.0] * self.window
        self._e2 = [0.0] * self.window
        self._ok = [True] * self.window
        self._n = 0
        self._i = 0
        self._ref = None
        self._sy = self._syy = self._see = 0.0
        self._since = 0
        self._bad = 0

    def add(self, y: float, e: float) -> float:
        """Add a measurement and its error; the window's fit % (NaN if undefined)."""
        ok = (y - y == 0.0) and (e - e == 0.0)          # both finite
        if ok:
            if self._ref is None:
                self._ref = y
            yr = y - self._ref
            e2 = e * e
        else:
            yr = e2 = 0.0
        i = self._i
        if self._n == self.window:
            oy = self._y[i]
            self._sy -= oy
            self._syy -= oy * oy
            self._see -= self._e2[i]
            if not self._ok[i]:
                self._bad -= 1
        else:
            self._n += 1
        self._y[i] = yr
        self._e2[i] = e2
        self._ok[i] = ok
        if not ok:
            self._bad += 1
        self._sy += yr
        self._syy += yr * yr
        self._see += e2
        i += 1
        self._i = 0 if i == self.window else i
        self._since += 1
        if self._since >= self.window:
            self._since = 0
            self._sy = math.fsum(self._y)
            self._syy = math.fsum(v * v for v in self._y)
            self._see = math.fsum(self._e2)
        if self._bad or self._n < 2:
            return math.nan
        den = self._syy - self._sy * self._sy / self._n      # ||y - mean(y)||^2
        if not den > 0.0:
            return math.nan
        see = self._see
        return 100.0 * (1.0 - math.sqrt(see / den if see > 0.0 else 0.0))


class Twin:
    """The model beside the bench (see the module docstring).

    Parameters
    ----------
    model : the model to run (``Model()``: the baseline; ``load_model(report.json)``:
        a fitted one).
    window : samples of the running fit % (default :data:`DEFAULT_WINDOW`).
    dt_max : largest internal step, s (as ``simulate``).
    gap_periods : a step longer than this many sample periods starts a new run.
    """

    def __init__(self, model: Model, *, window: int = DEFAULT_WINDOW,
                 dt_max: float = DEFAULT_DT_MAX, gap_periods: float = GAP_PERIODS):
        if not (dt_max > 0 and math.isfinite(dt_max)):
            raise ValueError(f"dt_max must be a positive number of seconds, got {dt_max!r}")
        self.model = model
        self.dt_max = float(dt_max)
        self.gap_periods = float(gap_periods)
        self.fits = [SlidingFit(window) for _ in CHANNELS]
        self.window = self.fits[0].window
        self.run = -1
        self.samples = 0
        self.invalid = 0
        self._stepper: Stepper | None = None
        self._ambient = {k: model[k] for k in AMBIENT}
        self._last_t: float | None = None
        self._period: float | None = None
        self._held = (0.0, 0.0)
        self._index = 0

    # ------------------------------------------------------------------
    def _start(self, t: float, currents, theta: float, T_a: float, T_b: float) -> None:
        T0 = (T_a, T_b) if math.isfinite(T_a) and math.isfinite(T_b) else None
        if T0 is None:
            from .simulate import steady_temperature
            T0 = (steady_temperature(self.model, currents[0]),
                  steady_temperature(self.model, currents[1]))
        self._stepper = Stepper(self.model, theta0=theta, T0=T0, dt_max=self.dt_max)
        self._stepper.currents = tuple(currents)
        self.run += 1
        self._index = 0
        self._period = None
        for f in self.fits:
            f.reset()

    def _set_ambient(self, changes: dict) -> None:
        self.model = self.model.with_parameters(changes)
        self._ambient.update(changes)
        old = self._stepper
        if old is None:
            return
        new = Stepper(self.model, dt_max=self.dt_max)
        new.x[:] = old.x
        new.ph[:] = old.ph
        new.time = old.time
        new.currents = old.currents
        self._stepper = new

    def reset(self) -> None:
        """Forget the state: the next sample starts a new free run."""
        self._stepper = None
        self._last_t = None

    def step(self, t: float, i_a: float, i_b: float, theta: float = math.nan,
             torque: float = math.nan, T_a: float = math.nan, T_b: float = math.nan, *,
             T_amb: float | None = None, T_tablet: float | None = None) -> TwinStep | None:
        """One sample: its time (s), the measured currents applied from it on (A), and the
        measured outputs (NaN where not measured). The prediction for this sample, or None
        for a sample whose currents are not finite (counted in :attr:`invalid`)."""
        t, i_a, i_b = float(t), float(i_a), float(i_b)
        theta, torque, T_a, T_b = float(theta), float(torque), float(T_a), float(T_b)
        if not (math.isfinite(t) and math.isfinite(i_a) and math.isfinite(i_b)):
            self.invalid += 1
            return None
        if T_amb is not None or T_tablet is not None:
            changes = {k: float(v) for k, v in (("T_amb", T_amb), ("T_tablet", T_tablet))
                       if v is not None and float(v) != self._ambient[k]}
            if changes:
                self._set_ambient(changes)
        last = self._last_t
        new_run = (self._stepper is None or last is None or not t > last
                   or (self._period is not None and t - last > self.gap_periods * self._period))
        if new_run:
            if not math.isfinite(theta):      # a free run starts from a measured angle
                self.invalid += 1
                return None
            self._start(t, (i_a, i_b), theta, T_a, T_b)
        else:
            h = t - last
            if self._period is None or h < self._period:
                self._period = h
            # zero-order hold: the previous sample's currents over [t_prev, t)
            self._stepper.advance(h, currents=self._held)
            self._index += 1
        self._held = (i_a, i_b)
        self._last_t = t
        self.samples += 1
        out = self._stepper.observe()
        p0, p1, p2, p3 = (out["theta_meas"], out["torque_meas"], out["T_a_meas"],
                          out["T_b_meas"])
        e0, e1, e2, e3 = theta - p0, torque - p1, T_a - p2, T_b - p3
        f = self.fits
        fits = (f[0].add(theta, e0), f[1].add(torque, e1), f[2].add(T_a, e2), f[3].add(T_b, e3))
        return TwinStep(t, (p0, p1, p2, p3), (e0, e1, e2, e3), fits, (out["xi_a"], out["xi_b"]),
                        self.run, self._index)

    def replay(self, t: Sequence[float], i_a, i_b, theta=None, torque=None, T_a=None,
               T_b=None) -> dict[str, np.ndarray]:
        """Step through a whole series (e.g. a record); the columns of each
        :meth:`TwinStep.as_dict` as arrays (NaN rows for skipped samples)."""
        n = len(t)
        nan = np.full(n, math.nan)
        cols = [np.asarray(c, dtype=float) if c is not None else nan
                for c in (theta, torque, T_a, T_b)]
        rows = []
        for k in range(n):
            s = self.step(t[k], i_a[k], i_b[k], cols[0][k], cols[1][k], cols[2][k], cols[3][k])
            rows.append(s)
        keys = TwinStep(0.0, (0,) * 4, (0,) * 4, (0,) * 4, (0, 0), 0, 0).as_dict().keys()
        out = {k: np.full(n, math.nan) for k in keys}
        for k, s in enumerate(rows):
            if s is not None:
                for key, v in s.as_dict().items():
                    out[key][k] = v
        return out


__all__ = ["AMBIENT", "CHANNELS", "DEFAULT_WINDOW", "PREDICTED_BY", "SlidingFit", "Twin",
           "TwinStep"]
