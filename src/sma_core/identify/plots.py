"""The report's figures (PNG, matplotlib's Agg backend): what a person looks at first.

* ``compare.png``: measurement against the baseline (and the model with the
  verdict's effect), every channel, the held-out segment shaded;
* ``links.png``: the link tests, error beyond the noise per link;
* ``regimes.png``: where the error lives, share of error against share of
  time per operating regime and channel;
* ``residuals.png``: residual autocorrelation and residual-input
  cross-correlation with their 99 % bounds (as ``resid``);
* ``candidates.png``: delta BIC of every candidate, signature present or not;
* ``ladder.png``: the error falling rung by rung.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .compare import Comparison
from .problem import PREDICTS

UNITS = {"theta": "rad", "torque": "N m", "T_a": "degC", "T_b": "degC"}
LABEL = {"theta": "angle theta", "torque": "load torque", "T_a": "wire a temperature T_a",
         "T_b": "wire b temperature T_b"}


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], **kw):
    """``fig, axes`` as ``pyplot.subplots`` gives them, on a :class:`~matplotlib.figure.Figure`
    of its own: no pyplot state, so the threads of a batch can draw at once."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=100, bbox_inches="tight")
    return path


def plot_compare(path: Path, baseline: Comparison, improved: Comparison | None = None,
                 improved_label: str = "", piece: int = 0) -> Path:
    """Measured vs model for every channel of one piece; held-out segment shaded."""
    data = baseline.data
    p = data.pieces[piece]
    chans = baseline.channels
    fig, axes = subplots(len(chans), 1, figsize=(11, 2.4 * len(chans) + 0.6), sharex=True,
                         squeeze=False)
    t = p.t
    fits = baseline.fit_percent
    fits2 = improved.fit_percent if improved is not None else {}
    for ax, c in zip(axes[:, 0], chans):
        ax.axvspan(t[p.cut], t[-1], color="0.92", zorder=0)
        ax.plot(t, p.y[c], color="k", lw=0.8, label="measured")
        ax.plot(t, baseline.trajectories[piece][PREDICTS[c]], color="tab:red", lw=1.0,
                label=f"baseline ({fits[c]:.1f} %)")
        if improved is not None:
            ax.plot(t, improved.trajectories[piece][PREDICTS[c]], color="tab:blue", lw=1.0,
                    ls="--", label=f"{improved_label} ({fits2[c]:.1f} %)")
        ax.set_ylabel(f"{c} [{UNITS[c]}]")
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[0, 0].set_title("Measurement and free-run model; shaded: held-out segment "
                         "(fit % of the held-out segment in the legend)", fontsize=10)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def plot_links(path: Path, links: list[dict], ok_level: float) -> Path:
    fig, ax = subplots(figsize=(8, 0.9 * max(len(links), 1) + 1.2))
    names = [lk["link"] for lk in links]
    vals = [100 * lk["excess_error"] if math.isfinite(lk["excess_error"]) else 0.0 for lk in links]
    colors = ["tab:red" if v > 100 * ok_level else "tab:green" for v in vals]
    ax.barh(range(len(vals)), vals, color=colors)
    ax.set_yticks(range(len(vals)), names, fontsize=9)
    ax.axvline(100 * ok_level, color="k", ls=":", lw=1)
    ax.invert_yaxis()
    ax.set_xlabel("error beyond the sensor noise [% of the signal's variation], held-out")
    ax.set_title("Link tests of the causal chain (green: as good as the noise allows)", fontsize=10)
    return _save(fig, path)


def plot_regimes(path: Path, rows: list[dict], channels: Sequence[str]) -> Path:
    regimes = list(dict.fromkeys(r["region"] for r in rows))
    fig, axes = subplots(1, len(channels), figsize=(3.3 * len(channels) + 1, 5.5),
                         sharey=True, squeeze=False)
    for ax, c in zip(axes[0], channels):
        err = [next((r["share_of_error"] for r in rows if r["region"] == g and r["channel"] == c), 0)
               for g in regimes]
        tim = [next((r["share_of_time"] for r in rows if r["region"] == g and r["channel"] == c), 0)
               for g in regimes]
        y = np.arange(len(regimes))
        ax.barh(y - 0.2, np.array(tim) * 100, height=0.4, color="0.7", label="share of time")
        ax.barh(y + 0.2, np.array(err) * 100, height=0.4, color="tab:red", label="share of error")
        ax.set_title(c, fontsize=10)
        ax.set_xlim(0, 100)
        ax.set_xlabel("%")
    axes[0, 0].set_yticks(np.arange(len(regimes)), regimes, fontsize=9)
    axes[0, 0].invert_yaxis()
    axes[0, -1].legend(loc="lower right", fontsize=8)
    fig.suptitle("Where the held-out error lives: red bar longer than grey = the error gathers there",
                 fontsize=10)
    return _save(fig, path)


def plot_residuals(path: Path, tests: dict) -> Path:
    chans = list(tests)
    fig, axes = subplots(len(chans), 2, figsize=(11, 2.2 * len(chans) + 0.6), squeeze=False)
    for i, c in enumerate(chans):
        t = tests[c]
        ax = axes[i, 0]
        # one LineCollection per panel, not a Rectangle per lag (bar): the same picture,
        # drawn in a fraction of the time
        ax.vlines(t["lags_s"], 0.0, t["autocorrelation"], color="tab:blue", lw=2.5)
        ax.axhspan(-t["bound"], t["bound"], color="tab:orange", alpha=0.3)
        ax.set_ylabel(c)
        ax.set_title("residual autocorrelation" + (" (white)" if t["white"] else " (not white)"),
                     fontsize=9)
        ax = axes[i, 1]
        lags = t["cross_lags_s"]
        ax.vlines(lags, 0.0, t["cross_correlation"], color="tab:purple", lw=2.5)
        ax.axhspan(-t["cross_bound"], t["cross_bound"], color="tab:orange", alpha=0.3)
        ax.set_title("residual-input cross-correlation"
                     + (" (independent)" if t["independent_of_input"] else " (input left in it)"),
                     fontsize=9)
    axes[-1, 0].set_xlabel("lag [s]")
    axes[-1, 1].set_xlabel("lag [s]")
    fig.suptitle("Residual tests on the held-out segment; shaded: 99 % bounds of a white residual",
                 fontsize=10)
    fig.subplots_adjust(hspace=0.45)
    return _save(fig, path)


def plot_candidates(path: Path, candidates: list[dict], threshold: float) -> Path:
    names = [c["effect"] for c in candidates]
    vals = [c["delta_bic"] for c in candidates]
    colors = ["tab:green" if c["signature_present"] else "0.6" for c in candidates]
    fig, ax = subplots(figsize=(9, 0.38 * len(names) + 1.5))
    sv = [math.copysign(math.log10(1 + abs(v)), v) for v in vals]
    ax.barh(range(len(names)), sv, color=colors)
    ax.set_yticks(range(len(names)), names, fontsize=9)
    ax.invert_yaxis()
    ax.axvline(-math.log10(1 + abs(threshold)), color="k", ls=":", lw=1)
    ticks = [-1000, -100, -10, 0, 10, 100]
    ax.set_xticks([math.copysign(math.log10(1 + abs(v)), v) for v in ticks], [str(v) for v in ticks])
    for i, v in enumerate(vals):
        ax.text(sv[i], i, f" {v:+.1f}", va="center", fontsize=8)
    ax.set_xlabel("delta BIC (held-out, effective samples); left of the dotted line: worth its "
                  "parameters")
    ax.set_title("Which effect is missing (green: its residual signature is present)", fontsize=10)
    return _save(fig, path)


def plot_ladder(path: Path, ladder: list[dict]) -> Path:
    labels = ["baseline" if not r["added"] else f"+ {r['added']}" for r in ladder]
    chans = [c for c in ladder[0]["fit_percent"]
             if all(r["fit_percent"].get(c) is not None for r in ladder)]
    fig, (ax1, ax2) = subplots(1, 2, figsize=(11, 3.8))
    x = np.arange(len(ladder))
    for c in chans:
        err = [np.nan if r["fit_percent"][c] is None else 100 - r["fit_percent"][c] for r in ladder]
        ax1.plot(x, err, marker="o", label=c)
    ax1.set_yscale("log")
    ax1.set_xticks(x, labels, rotation=15, fontsize=9)
    ax1.set_ylabel("100 - fit % (held-out), log")
    ax1.set_title("The error falls as effects are added", fontsize=10)
    ax1.legend(fontsize=8)
    ax2.plot(x, [r["bic"] for r in ladder], marker="s", color="k")
    ax2.set_xticks(x, labels, rotation=15, fontsize=9)
    ax2.set_ylabel("BIC (held-out)")
    ax2.set_title("BIC of each model version (lower is better)", fontsize=10)
    return _save(fig, path)


__all__ = ["plot_candidates", "plot_compare", "plot_ladder", "plot_links", "plot_regimes",
           "plot_residuals"]
