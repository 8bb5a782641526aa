"""A record prepared for identification: pieces, fit / held-out split, channel scales.

A :class:`sma_core.record.Record` is cut into its contiguous segments
(*pieces*); each piece is simulated on its own, free-run, from its own inputs
and initial state (measured angle and, when recorded, wire temperatures; the
martensite fraction from cold). Each piece's first ``fraction`` of duration is
the **fit segment**, the rest the **held-out segment**: the simulation of a
piece runs through both, so the held-out part is a true free-run prediction
continuing from the fit part, never re-initialised from data.

The residual of channel ``c`` at sample ``k`` is scaled by the channel's
standard deviation on the fit segment, ``e_ck = (y_ck - yhat_ck) / s_c``, so
that an angle in rad, a torque in N m and temperatures in degC weigh alike and
the sum of squares of one channel is ``n (1 - fit%/100)^2`` (eq. of
:func:`sma_core.identify.compare.fit_percent`). The fit uses every
``decimation``-th sample (the simulation itself runs at the record's rate).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy import signal

from ..model import Model
from ..record import Record
from ..simulate import Trajectory, simulate

#: Measured channel -> the simulator's channel that predicts it.
PREDICTS: dict[str, str] = {"theta": "theta_meas", "torque": "torque_meas",
                            "T_a": "T_a_meas", "T_b": "T_b_meas"}
#: The output channels a record may have, in report order.
OUTPUTS: tuple[str, ...] = tuple(PREDICTS)
#: Residual sample rate the fit aims at, Hz (decimation of the residuals, not of the simulation).
RESIDUAL_RATE = 50.0
#: Largest internal step of the fit's simulations, s (RK4; 2 ms is within 1e-5 rad of 1 ms).
FIT_DT_MAX = 2e-3
#: The fit's step times a friction's mechanical pole (RK4 is stable on the real axis below 2.785).
FRICTION_STEP = 2.5
#: The friction pole's step is at least this share of the sample period (16 steps per sample).
MIN_STEP_FRACTION = 1.0 / 16.0
#: Cut-off of the zero-phase low-pass applied to measured temperatures that drive link tests, Hz.
TEMPERATURE_SMOOTHING_HZ = 5.0
#: A channel whose standard deviation is below this many noise levels carries no signal.
MIN_SIGNAL_TO_NOISE = 3.0
#: Samples of the line whose intercept gives the initial wire temperatures.
INITIAL_SAMPLES = 25


def noise_level(y: np.ndarray) -> float:
    """Measurement noise of a smooth signal sampled fast: 1.4826 MAD(diff y) / sqrt(2).

    For white noise of standard deviation s on a signal that changes little
    between samples, diff(y) has standard deviation s sqrt(2); the median
    absolute deviation makes the estimate robust to the signal's own steps.
    """
    d = np.diff(np.asarray(y, dtype=float))
    if d.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def smooth(y: np.ndarray, rate: float, cutoff: float = TEMPERATURE_SMOOTHING_HZ) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass (filtfilt) at ``cutoff`` Hz."""
    y = np.asarray(y, dtype=float)
    if y.size < 16 or cutoff >= 0.45 * rate:
        return y.copy()
    sos = signal.butter(2, cutoff, fs=rate, output="sos")
    return signal.sosfiltfilt(sos, y)


def _intercept(t: np.ndarray, y: np.ndarray) -> float:
    """Value at t[0] of the least-squares line through (t, y): an initial value robust to noise."""
    if t.size < 3:
        return float(y[0])
    slope, icpt = np.polyfit(t - t[0], y, 1)
    return float(icpt)


@dataclasses.dataclass
class Piece:
    """One contiguous segment of a record, ready to simulate.

    ``cut`` is the index of its first held-out sample; ``y`` the measured
    outputs; ``T_smooth`` the low-passed measured temperatures (None when not
    recorded) that drive the temperature-forced link test.
    """

    t: np.ndarray
    inputs: dict
    y: dict[str, np.ndarray]
    cut: int
    theta0: float
    T0: tuple[float, float] | None
    T_smooth: tuple[np.ndarray, np.ndarray] | None
    source: str
    u: np.ndarray | None = None

    @property
    def rate(self) -> float:
        return 1.0 / float(np.median(np.diff(self.t)))

    def segment(self, which: str) -> slice:
        """Samples of the ``"fit"``, ``"held-out"`` or ``"all"`` segment."""
        if which == "fit":
            return slice(0, self.cut)
        if which == "held-out":
            return slice(self.cut, self.t.size)
        if which == "all":
            return slice(0, self.t.size)
        raise ValueError(f"segment must be 'fit', 'held-out' or 'all', got {which!r}")


class Data:
    """A record cut into pieces and split into fit / held-out segments.

    Parameters
    ----------
    record : Record
    fraction : share of each piece's duration used to fit (the rest is held out).
    channels : output channels to use (default: every one the record has that
        carries signal; see :data:`MIN_SIGNAL_TO_NOISE`).
    """

    def __init__(self, record: Record, fraction: float = 0.7,
                 channels: Sequence[str] | None = None):
        if not 0.1 <= fraction <= 0.95:
            raise ValueError(f"fit fraction must be in [0.1, 0.95], got {fraction}")
        self.record = record
        self.fraction = float(fraction)
        present = [c for c in OUTPUTS if c in record.channel_names]
        self.skipped: dict[str, str] = {}
        pieces = []
        for k, rec in enumerate(record.pieces()):
            n = len(rec)
            if n < 50:
                raise ValueError(f"segment {k} of {rec.sources[0] if rec.sources else 'the record'} "
                                 f"has {n} samples; identification needs at least 50 per segment")
            t = np.array(rec.t, dtype=float)
            cut = int(np.searchsorted(t, t[0] + fraction * (t[-1] - t[0])))
            y = {c: np.array(rec[c], dtype=float) for c in present}
            m0 = min(INITIAL_SAMPLES, n)
            T0 = None
            T_smooth = None
            rate = 1.0 / float(np.median(np.diff(t)))
            if "T_a" in y and "T_b" in y:
                T0 = (_intercept(t[:m0], y["T_a"][:m0]), _intercept(t[:m0], y["T_b"][:m0]))
                T_smooth = (smooth(y["T_a"], rate), smooth(y["T_b"], rate))
            inputs = rec.inputs()
            inputs = {k2: (tuple(np.array(a, dtype=float) for a in v) if isinstance(v, tuple)
                           else np.array(v, dtype=float)) for k2, v in inputs.items()}
            pieces.append(Piece(t=t, inputs=inputs, y=y, cut=cut,
                                theta0=float(y["theta"][0]), T0=T0, T_smooth=T_smooth,
                                source=rec.segments[0].describe(),
                                u=np.array(rec["u"], dtype=float) if "u" in rec.channel_names else None))
        self.pieces: list[Piece] = pieces
        self.noise = {c: float(np.median([noise_level(p.y[c]) for p in pieces])) for c in present}
        self.scales: dict[str, float] = {}
        for c in present:
            fit_part = np.concatenate([p.y[c][p.segment("fit")] for p in pieces])
            s = float(np.std(fit_part))
            if s <= MIN_SIGNAL_TO_NOISE * self.noise[c] or s == 0.0:
                self.skipped[c] = (f"standard deviation {s:.3g} is within {MIN_SIGNAL_TO_NOISE:g} "
                                   f"noise levels ({self.noise[c]:.3g}): no signal to fit")
                continue
            self.scales[c] = s
        wanted = list(channels) if channels is not None else [c for c in present if c in self.scales]
        for c in wanted:
            if c not in PREDICTS:
                raise ValueError(f"unknown output channel {c!r}; outputs are {list(OUTPUTS)}")
            if c not in self.scales:
                raise ValueError(f"channel {c!r} cannot be fitted: "
                                 f"{self.skipped.get(c, 'the record does not have it')}")
        if not wanted:
            raise ValueError("the record has no output channel with signal to fit")
        self.channels: tuple[str, ...] = tuple(wanted)
        rate = min(p.rate for p in pieces)
        self.decimation = max(1, int(round(rate / RESIDUAL_RATE)))

    @property
    def has_temperatures(self) -> bool:
        return all(p.T_smooth is not None for p in self.pieces)

    def describe_segments(self) -> dict:
        """Which data are fit and which held out (for the report)."""
        out = []
        for p in self.pieces:
            out.append({"source": p.source,
                        "fit": [float(p.t[0]), float(p.t[p.cut - 1])],
                        "held_out": [float(p.t[p.cut]), float(p.t[-1])]})
        return {"fit_fraction": self.fraction,
                "text": (f"each segment's first {self.fraction:.0%} of duration is fitted; the "
                         f"remaining {1 - self.fraction:.0%} is the held-out segment: every "
                         "reported figure is computed there, on a free-run simulation continued "
                         "from the fit part"),
                "pieces": out}

    # ------------------------------------------------------------------
    def dt_max(self, model: Model) -> float:
        """Internal step for the fit: <= 2 ms, the sample period, and the fast mechanical poles.

        The damping pole ``c / (J + m l^2)`` (1/s) gets 1.5 over it. A friction's smoothed
        sign adds the effects' steepest torque slope ``s``
        (:meth:`~sma_core.model.Model.torque_slope`), pole ``(c + s) / (J + m l^2)``: the
        step is :data:`FRICTION_STEP` over it (RK4 is stable on the real axis below 2.785),
        and at least :data:`MIN_STEP_FRACTION` of the sample period; past that bound the
        saturating sign only chatters within its creep velocity."""
        inertia = model["J"] + model["mass"] * model["beam_length"] ** 2
        period = 1.0 / max(p.rate for p in self.pieces)
        step = min(FIT_DT_MAX, period)
        if model["c"] > 0:
            step = min(step, 1.5 * inertia / model["c"])
        slope = model.torque_slope()
        if slope > 0:
            step = min(step, max(FRICTION_STEP * inertia / (model["c"] + slope),
                                 MIN_STEP_FRACTION * period))
        return step

    def simulate(self, model: Model, piece: Piece, *, forced: bool = False, stop: int | None = None,
                 dt_max: float | None = None, every: int = 1) -> Trajectory:
        """Free-run (or temperature-forced) simulation of a piece up to sample ``stop`` (every
        ``every``-th sample kept: the integration is the same)."""
        n = piece.t.size if stop is None else stop
        kw = {k: (tuple(a[:n] for a in v) if isinstance(v, tuple) else v[:n])
              for k, v in piece.inputs.items()}
        if forced:
            if piece.T_smooth is None:
                raise ValueError("a temperature-forced simulation needs measured T_a and T_b")
            kw["temperatures"] = (piece.T_smooth[0][:n], piece.T_smooth[1][:n])
        return simulate(model, piece.t[:n], theta0=piece.theta0, T0=piece.T0,
                        dt_max=dt_max if dt_max is not None else self.dt_max(model), every=every,
                        **kw)

    def predict(self, model: Model, *, forced: bool = False,
                dt_max: float | None = None) -> list[Trajectory]:
        """Simulation of every piece over its whole length (fit and held-out segments)."""
        return [self.simulate(model, p, forced=forced, dt_max=dt_max) for p in self.pieces]

    def working_stress(self, model: Model) -> float:
        """Median wire stress of the model's simulation over the fit segments, Pa."""
        area = math.pi * model["wire_diameter"] ** 2 / 4.0
        parts = []
        for p in self.pieces:
            tr = self.simulate(model, p, stop=p.cut)
            parts += [tr["tension_a"], tr["tension_b"]]
        return float(np.median(np.concatenate(parts))) / area

    def residuals(self, model: Model, channels: Sequence[str] | None = None, *,
                  forced: bool = False, segment: str = "fit", decimate: bool = True) -> np.ndarray:
        """Scaled residuals ``(y - yhat) / s_c`` of the segment, stacked piece by piece, channel by
        channel (decimated by :attr:`decimation` when ``decimate``)."""
        chans = self.channels if channels is None else tuple(channels)
        step = self.decimation if decimate else 1
        parts = []
        for p in self.pieces:
            sl = p.segment(segment)
            if segment == "fit":
                # the fit segment starts at sample 0: keep only the samples the residual uses
                tr = self.simulate(model, p, forced=forced, stop=p.cut, every=step)
                sl_hat = slice(None)
            else:
                tr = self.simulate(model, p, forced=forced)
                sl_hat = sl
            for c in chans:
                y = p.y[c][sl][::step]
                yhat = tr[PREDICTS[c]][sl_hat] if segment == "fit" else tr[PREDICTS[c]][sl][::step]
                parts.append((y - yhat) / self.scales[c])
        r = np.concatenate(parts)
        if not np.all(np.isfinite(r)):
            r = np.where(np.isfinite(r), r, 1e3)
        return r


__all__ = ["Data", "OUTPUTS", "PREDICTS", "Piece", "noise_level", "smooth"]
