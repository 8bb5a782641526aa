"""Where the model fails: which link of the causal chain, which operating regime.

**Links.** The chain is current -> heat -> temperature -> phase -> tension ->
angle/torque. When the wire temperatures are recorded each link is tested
with the measured intermediate signal:

* *thermal* (current -> heat -> temperature): the free-run temperatures
  against the measured ones;
* *downstream* (temperature -> phase -> tension -> angle): the angle (and
  torque) of a simulation driven by the **measured** temperatures
  (``simulate(..., temperatures=...)``), with the phase, tension and mechanics
  parameters refitted so (:func:`~sma_core.identify.fit.temperature_driven_fit`):
  it cannot inherit a thermal error, neither through the simulated
  temperatures nor through parameters the free-run fit bent to make up for
  one;
* *whole chain*: the free-run angle.

A model that predicts the temperatures well but the angle badly is wrong in
the phase, tension or mechanics, not in the heat; a model whose
temperature-driven angle is good while its free-run angle is bad is wrong in
the heat balance, also when its temperatures are within the resolution
(:data:`HEAT_SHARE`: the links' excesses are compared, not each only with a
fixed threshold). Each link's error is given as its **excess over the noise**,
``excess = sqrt(max(u^2 - n^2, 0))`` with ``u = 1 - fit%/100`` the
normalised error and ``n = sigma_noise / std(y)`` the part measurement noise
alone leaves (``sigma_noise`` from :func:`sma_core.identify.problem.noise_level`),
so 0 means "as good as the sensor allows". The temperature-driven test has a
floor of its own: measured temperatures are noisy and low-passed, and the
phase law's branch memory responds to every small reversal. That floor is
measured on the model itself (:func:`forcing_floor`: the model's own
temperatures, with noise of the measured level added and low-passed alike,
drive it; its angle is compared with its free-run angle) and removed from the
downstream excess the same way as the noise.

**Regimes.** The held-out error of each channel is split by the operating
regimes of :mod:`sma_core.identify.regimes`: per regime and channel, the share
of the channel's squared error that falls there, the share of time spent there,
their ratio (``concentration``: above 1 the error gathers there) and the
fit % within the regime.

**Residual tests**, as MATLAB's ``resid``: autocorrelation of each channel's
held-out residual and its cross-correlation with the input ``u`` (or
``i_a - i_b``), both at the fit's residual rate (:data:`RESIDUAL_RATE` Hz),
with 99 % bounds.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..model import Model
from .compare import Comparison, compare, fit_percent
from .fit import temperature_driven_fit
from .problem import RESIDUAL_RATE, Data
from .regimes import record_ranges, regime_masks
from .statistics import cross_correlation, whiteness

#: Lags of the residual tests, s (at the residual rate).
RESID_LAGS_S = 1.0
#: An excess error (see the module docstring) below this is "as good as the sensor allows".
#: It is the link tests' resolution: on clean 40 s benches the fitted baseline's
#: temperature-driven excess reaches 0.011 (seed 211), so a hidden effect whose error is
#: smaller (thermal_expansion: 0.010-0.016) is named by its refit, not by a link test.
EXCESS_OK = 0.02
#: The heat link fails, whatever the temperatures' own excess, when the free-run angle's excess
#: is beyond :data:`EXCESS_OK` and the temperature-driven angle's (its links' parameters refitted
#: so) is at most this share of it: a heat-balance error that shows more in the angle than in
#: the temperatures (latent heat on a stiff bench) is still a heat-link finding.
HEAT_SHARE = 0.5


def excess(fit_pct: float, noise: float, scale: float) -> float:
    """Normalised error beyond the noise floor: sqrt(max((1 - fit/100)^2 - (noise/scale)^2, 0))."""
    if not math.isfinite(fit_pct):
        return math.nan
    u = 1.0 - fit_pct / 100.0
    n = noise / scale if scale > 0 else 0.0
    return math.sqrt(max(u * u - n * n, 0.0))


def excess_by_channel(comp: Comparison) -> dict[str, float]:
    """:func:`excess` of each channel of a comparison on its held-out segment."""
    fits = comp.fit_percent
    out = {}
    for c in comp.channels:
        y, _ = comp.series(c)
        out[c] = excess(fits[c], comp.data.noise[c], float(y.std()))
    return out


@dataclasses.dataclass
class Localisation:
    """Result of :func:`where_it_fails` (see the module docstring).

    ``links``: one dict per link test; ``link_scores``: excess error per link of
    :data:`sma_core.effects.base.LINKS`; ``faulty``: the links that fail;
    ``regimes``: rows of region, channel, fit_percent, share_of_error,
    share_of_time, concentration; ``residual_tests``: per channel whiteness and
    cross-correlation; ``summary``: sentences.
    """

    links: list[dict]
    link_scores: dict[str, float]
    faulty: list[str]
    regimes: list[dict]
    residual_tests: dict[str, dict]
    summary: list[str]
    comparison: Comparison
    forced: Comparison | None
    masks: list[dict]

    def concentration(self, channel: str, regime: str) -> float:
        for row in self.regimes:
            if row["channel"] == channel and row["region"] == regime:
                return row["concentration"]
        return math.nan


def forcing_floor(data: Data, model: Model, comp: Comparison, seed: int = 0) -> dict[str, float]:
    """Excess error of the temperature-driven test caused by noise and smoothing alone, per channel.

    The model's own free-run temperatures plus Gaussian noise of the measured
    level (:attr:`Data.noise`), low-passed as the measured ones are, drive the
    model; its angle (and torque) is compared with its free-run output on the
    held-out segment.
    """
    from .problem import PREDICTS, smooth
    rng = np.random.default_rng(seed)
    ys: dict[str, list] = {}
    yh: dict[str, list] = {}
    for p, tr in zip(data.pieces, comp.trajectories):
        temps = []
        for w, c in (("T_a", "T_a_meas"), ("T_b", "T_b_meas")):
            noisy = tr[c] + data.noise.get(w, 0.0) * rng.standard_normal(p.t.size)
            temps.append(smooth(noisy, p.rate))
        fake = dataclasses.replace(p, T_smooth=(temps[0], temps[1]))
        forced = data.simulate(model, fake, forced=True)
        sl = p.segment("held-out")
        for c in comp.channels:
            if c in ("theta", "torque"):
                ys.setdefault(c, []).append(tr[PREDICTS[c]][sl])
                yh.setdefault(c, []).append(forced[PREDICTS[c]][sl])
    return {c: max(0.0, 1.0 - fit_percent(np.concatenate(ys[c]), np.concatenate(yh[c])) / 100.0)
            for c in ys}


def _held(piece, mask):
    return mask[piece.segment("held-out")]


def regime_split(comp: Comparison, masks: list[dict]) -> list[dict]:
    """Per regime and channel: fit %, share of error, share of time, concentration (held-out)."""
    rows = []
    data = comp.data
    for c in comp.channels:
        e_all = comp.residual(c)
        y_all, _ = comp.series(c)
        total = float(np.sum(e_all ** 2))
        for regime in masks[0]:
            if c not in masks[0][regime]:
                continue
            m = np.concatenate([_held(p, mk[regime][c]) for p, mk in zip(data.pieces, masks)])
            n_in = int(m.sum())
            share_t = n_in / m.size if m.size else 0.0
            if n_in < 10:
                rows.append({"region": regime, "channel": c, "fit_percent": None,
                             "share_of_error": 0.0, "share_of_time": share_t,
                             "concentration": None, "samples": n_in})
                continue
            y, yhat = comp.series(c)
            share_e = float(np.sum(e_all[m] ** 2)) / total if total > 0 else 0.0
            fp = fit_percent(y[m], yhat[m])
            rows.append({"region": regime, "channel": c,
                         "fit_percent": None if not math.isfinite(fp) else fp,
                         "share_of_error": share_e, "share_of_time": share_t,
                         "concentration": share_e / share_t if share_t > 0 else None,
                         "samples": n_in})
    return rows


def residual_tests(comp: Comparison) -> dict[str, dict]:
    """Whiteness and residual-input cross-correlation per channel (held-out, residual rate)."""
    data = comp.data
    step = data.decimation
    lags = max(2, int(round(RESID_LAGS_S * RESIDUAL_RATE)))
    out = {}
    for c in comp.channels:
        e = comp.residual(c)[::step]
        parts = []
        for p in data.pieces:
            sl = p.segment("held-out")
            if p.u is not None:
                parts.append(p.u[sl])
            else:
                ia, ib = p.inputs["currents"]
                parts.append((ia - ib)[sl])
        u = np.concatenate(parts)[::step]
        w = whiteness(e, lags)
        x = cross_correlation(e, u, lags)
        out[c] = {"lags_s": (w["lags"] * step / data.pieces[0].rate).tolist(),
                  "autocorrelation": w["rho"].tolist(), "bound": w["bound"],
                  "white": w["white"], "share_outside": w["share_outside"],
                  "cross_lags_s": (x["lags"] * step / data.pieces[0].rate).tolist(),
                  "cross_correlation": x["r"].tolist(), "cross_bound": x["bound"],
                  "independent_of_input": x["independent"],
                  "cross_share_outside": x["share_outside"]}
    return out


def masks_for(data: Data, comp: Comparison, model: Model) -> list[dict]:
    ranges = record_ranges(data.pieces, comp.trajectories)
    return [regime_masks(p, tr, model, ranges) for p, tr in zip(data.pieces, comp.trajectories)]


def where_it_fails(data: Data, model: Model, comparison: Comparison | None = None) -> Localisation:
    """Link tests, regime split and residual tests of ``model`` on ``data`` (held-out segment)."""
    comp = comparison if comparison is not None else compare(data, model)
    fits = comp.fit_percent
    scale_held = {c: float(np.std(comp.series(c)[0])) for c in comp.channels}
    ex = excess_by_channel(comp)
    mech = [c for c in comp.channels if c in ("theta", "torque")]
    temps = [c for c in comp.channels if c in ("T_a", "T_b")]
    links: list[dict] = []
    forced = None
    thermal = float(np.mean([ex[c] for c in temps])) if temps else math.nan
    chain = float(np.mean([ex[c] for c in mech])) if mech else math.nan
    downstream = math.nan
    if temps:
        links.append({"link": "current -> heat -> temperature",
                      "test": "free-run wire temperatures against the measured ones",
                      "fit_percent": {c: fits[c] for c in temps},
                      "excess_error": thermal})
    if data.has_temperatures and mech:
        driven = temperature_driven_fit(data, model)
        forced = compare(data, driven, forced=True)
        ff = forced.fit_percent
        floor = forcing_floor(data, driven, comp if driven is model else compare(data, driven))
        raw = [excess(ff[c], data.noise[c], scale_held[c]) for c in mech]
        downstream = float(np.mean([math.sqrt(max(x * x - floor[c] ** 2, 0.0))
                                    for x, c in zip(raw, mech)]))
        links.append({"link": "temperature -> phase -> tension -> angle",
                      "test": "angle and torque of a simulation driven by the measured "
                              "(low-passed) temperatures, its phase, tension and mechanics "
                              "parameters refitted so",
                      "fit_percent": {c: ff[c] for c in mech}, "excess_error": downstream,
                      "forcing_floor": floor})
    if mech:
        links.append({"link": "current -> ... -> angle (whole chain)",
                      "test": "free-run angle and torque",
                      "fit_percent": {c: fits[c] for c in mech}, "excess_error": chain})
    scores = {"heat": thermal, "temperature": thermal, "phase": downstream, "tension": downstream,
              "mechanics": downstream, "sensor": math.nan}
    faulty: list[str] = []
    summary: list[str] = []
    if temps and thermal > EXCESS_OK:
        faulty += ["heat", "temperature"]
        summary.append(f"The heat/temperature link fails: the free-run temperatures leave "
                       f"{thermal:.1%} of their variation unexplained beyond the sensor noise.")
    if math.isfinite(downstream):
        through_heat = chain > EXCESS_OK and downstream <= HEAT_SHARE * chain
        if downstream > EXCESS_OK:
            faulty += ["phase", "tension", "mechanics"]
            summary.append(f"The phase/tension/mechanics links fail: driven by the measured "
                           f"temperatures, the angle still leaves {downstream:.1%} unexplained "
                           "beyond the noise.")
        if through_heat and "heat" not in faulty:
            faulty += ["heat", "temperature"]
            summary.append(f"Driven by the measured temperatures the angle leaves {downstream:.1%} "
                           f"unexplained, free-run {chain:.1%}: most of the angle's error enters "
                           "through the heat balance.")
        elif chain > EXCESS_OK and not faulty:
            summary.append(f"The free-run angle leaves {chain:.1%} unexplained beyond the noise, "
                           f"the temperature-driven one {downstream:.1%}: too close to the "
                           f"{EXCESS_OK:.0%} resolution of the link tests to assign the error to "
                           "a link.")
    elif mech and chain > EXCESS_OK and not temps:
        summary.append(f"The angle leaves {chain:.1%} unexplained beyond the noise; without "
                       "measured temperatures the error cannot be assigned to a link.")
    if not summary:
        summary.append("Every link is as good as the sensor noise allows on the held-out segment.")
    masks = masks_for(data, comp, model)
    rows = regime_split(comp, masks)
    worst = sorted((r for r in rows if r["concentration"] is not None and r["share_of_time"] >= 0.05),
                   key=lambda r: -(r["share_of_error"] - r["share_of_time"]))
    for r in worst[:3]:
        if r["concentration"] > 1.2:
            summary.append(f"{r['channel']}: {r['share_of_error']:.0%} of the error falls in "
                           f"'{r['region']}' ({r['share_of_time']:.0%} of the time, fit "
                           f"{r['fit_percent']:.1f} % there).")
    tests = residual_tests(comp)
    for c, t in tests.items():
        if not t["white"]:
            summary.append(f"{c}: the residual is not white ({t['share_outside']:.0%} of lags "
                           "outside the 99 % bound): the model leaves structure in it.")
    return Localisation(links=links, link_scores=scores, faulty=faulty, regimes=rows,
                        residual_tests=tests, summary=summary, comparison=comp, forced=forced,
                        masks=masks)


__all__ = ["EXCESS_OK", "HEAT_SHARE", "Localisation", "excess", "regime_split", "residual_tests",
           "where_it_fails"]
