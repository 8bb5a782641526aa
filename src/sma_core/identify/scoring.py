"""Information criterion of a model on the held-out segment, one reference for all models.

For each output channel ``c`` the held-out residual of a *reference* model
(the baseline of a diagnosis) fixes its sample count ``n_c`` and effective
sample count ``n_eff,c = n_c / tau_c`` (see :mod:`sma_core.identify.statistics`).
A model with ``k`` free parameters then scores::

    BIC = sum_c n_eff,c ln(RSS_c / n_c) + k ln(sum_c n_eff,c)

This is the Gaussian BIC with one unknown noise variance per channel
(channels in different units and noise levels each count by their own
relative improvement), with the number of *independent* samples in place of
the sample count, and computed on data not used to fit (the fit's own
residual would reward every extra parameter). Every model compared on a
record is scored with the same ``n_eff``, so ``delta BIC`` is a difference of
log-likelihoods minus a difference of penalties; ``delta BIC < 0`` means the
added parameters are worth their price. Kass & Raftery's scale: 2-6 positive,
6-10 strong, above 10 very strong evidence.
"""

from __future__ import annotations

import math

from .compare import Comparison
from .statistics import integrated_time


class Scorer:
    """BIC of models on one record's held-out segment, with ``n_eff`` from a reference model."""

    def __init__(self, reference: Comparison):
        self.channels = reference.channels
        self.n: dict[str, int] = {}
        self.n_eff: dict[str, float] = {}
        self.tau: dict[str, float] = {}
        for c in self.channels:
            e = reference.residual(c)
            tau = integrated_time(e)
            self.n[c] = int(e.size)
            self.tau[c] = tau
            self.n_eff[c] = float(e.size / tau)
        self.n_eff_total = float(sum(self.n_eff.values()))

    def bic(self, comparison: Comparison, k: int) -> float:
        """BIC of a model with ``k`` free parameters (see the module docstring)."""
        rss = comparison.rss()
        ll = sum(self.n_eff[c] * math.log(max(rss[c], 1e-300) / self.n[c]) for c in self.channels)
        return float(ll + k * math.log(max(self.n_eff_total, 2.0)))

    def describe(self) -> dict:
        return {"formula": "sum_c n_eff,c ln(RSS_c/n_c) + k ln(sum_c n_eff,c), held-out segment",
                "n": dict(self.n), "n_eff": {c: round(v, 1) for c, v in self.n_eff.items()},
                "tau_samples": {c: round(v, 1) for c, v in self.tau.items()}}


__all__ = ["Scorer"]
