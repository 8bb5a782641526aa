"""Compare a model with the measurements: fit % per channel, on the held-out segment.

As MATLAB's ``compare``::

    fit% = 100 (1 - ||y - yhat|| / ||y - mean(y)||)

with ``yhat`` the model's free-run simulation from the record's inputs and
initial state (``forced=True``: phase and mechanics driven by the measured,
low-passed wire temperatures, a link test). 100 % is a perfect prediction, 0 %
is no better than the mean, negative is worse than the mean. Figures are
computed on the held-out segment (pooled over the record's pieces) unless
``segment="fit"`` is asked for.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..model import Model
from ..simulate import Trajectory
from .problem import PREDICTS, Data


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """100 (1 - ||y - yhat|| / ||y - mean(y)||) (NaN for a constant ``y``)."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


@dataclasses.dataclass
class Comparison:
    """A model's simulation of every piece of a record, and its fit % per channel.

    ``trajectories[k]`` simulates ``data.pieces[k]`` over its whole length;
    ``fit_percent`` (held-out) and ``fit_percent_fit`` (fit segment) map each
    channel to its figure.
    """

    model: Model
    data: Data
    trajectories: list[Trajectory]
    forced: bool
    channels: tuple[str, ...]

    def series(self, channel: str, segment: str = "held-out") -> tuple[np.ndarray, np.ndarray]:
        """Measured and predicted ``channel`` over ``segment``, concatenated over the pieces."""
        ys, yh = [], []
        for p, tr in zip(self.data.pieces, self.trajectories):
            sl = p.segment(segment)
            ys.append(p.y[channel][sl])
            yh.append(tr[PREDICTS[channel]][sl])
        return np.concatenate(ys), np.concatenate(yh)

    def residual(self, channel: str, segment: str = "held-out") -> np.ndarray:
        y, yhat = self.series(channel, segment)
        return y - yhat

    def figures(self, segment: str = "held-out") -> dict[str, float]:
        return {c: fit_percent(*self.series(c, segment)) for c in self.channels}

    @property
    def fit_percent(self) -> dict[str, float]:
        return self.figures("held-out")

    @property
    def fit_percent_fit(self) -> dict[str, float]:
        return self.figures("fit")

    def rss(self, segment: str = "held-out") -> dict[str, float]:
        """Sum of squared residuals per channel (in the channel's units squared)."""
        return {c: float(np.sum(self.residual(c, segment) ** 2)) for c in self.channels}


def compare(data: Data, model: Model, *, forced: bool = False,
            channels: Sequence[str] | None = None) -> Comparison:
    """Simulate ``model`` on every piece of ``data`` and score it (see the module docstring)."""
    if channels is None:
        channels = data.channels if not forced else tuple(c for c in data.channels
                                                          if c in ("theta", "torque"))
    trajs = data.predict(model, forced=forced)
    return Comparison(model=model, data=data, trajectories=trajs, forced=forced,
                      channels=tuple(channels))


__all__ = ["Comparison", "compare", "fit_percent"]
