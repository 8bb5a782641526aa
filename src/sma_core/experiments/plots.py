"""Figures of the experiments (matplotlib, Agg backend), written atomically."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .response import CUTOFF_RATIO


def _figure(rows: int = 1, height: float = 3.2):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, height * rows), squeeze=False)
    return plt, fig, axes[:, 0]


def _save(plt, fig, path: str | Path) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def plot_bandwidth(result: dict, path: str | Path) -> None:
    """Amplitude ratio and phase against frequency, with the bang-bang bound and 0.707."""
    plt, fig, (ax, axp) = _figure(2)
    pts, bnd = result["points"], result["bound_points"]
    f = [p["frequency_hz"] for p in pts]
    fb = [p["frequency_hz"] for p in bnd]
    label = f"{result['law'].upper()} {result['mode']}"
    ax.loglog(f, [p["amplitude_ratio"] for p in pts], "o-", label=f"{label} (fundamental)")
    ax.loglog(f, [p["half_peak_to_peak_ratio"] for p in pts], ".:", color="C0", alpha=0.6,
              label=f"{label} (half peak-to-peak)")
    ax.loglog(fb, [p["amplitude_ratio"] for p in bnd], "s--", color="C3",
              label="bang-bang bound (u = +-u_max in phase)")
    ax.axhline(CUTOFF_RATIO, color="k", lw=0.8, ls=":")
    for fc, color, name, y in ((result["cutoff_hz"], "C0", "cut-off", 0.55),
                               (result["bound_cutoff_hz"], "C3", "bound cut-off", 0.45)):
        if fc:
            ax.axvline(fc, color=color, lw=0.8, ls="--")
            ax.text(0.02, y * 0.4, f"{name} {fc:.3f} Hz", color=color, fontsize=8,
                    transform=ax.transAxes)
    ax.set_ylabel("output / reference amplitude")
    ax.set_title(f"{label}, amplitude {result['amplitude_display']}, rig {result['rig']}",
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    axp.semilogx(f, [p["phase_deg"] for p in pts], "o-", label=label)
    axp.semilogx(fb, [p["phase_deg"] for p in bnd], "s--", color="C3", label="bang-bang bound")
    axp.set_xlabel("frequency (Hz)")
    axp.set_ylabel("phase (deg)")
    axp.grid(True, which="both", alpha=0.3)
    axp.legend(fontsize=7)
    _save(plt, fig, path)


def plot_step(t, y, ref, u, result: dict, path: str | Path) -> None:
    """Output and reference (top), command (bottom) of a step response."""
    plt, fig, (ax, axu) = _figure(2)
    scale = math.degrees(1.0) if result["mode"] == "position" else 1.0
    unit = "deg" if result["mode"] == "position" else "N*m"
    ax.plot(t, np.asarray(ref) * scale, "k--", lw=1, label="reference")
    ax.plot(t, np.asarray(y) * scale, lw=1.2, label="measured output")
    st = result["settling_time_s"]
    if st is not None:
        ax.axvline(result["lead_in_s"] + st, color="C2", ls=":",
                   label=f"settled ({result['band'] * 100:g} %) after {st:.3f} s")
    ax.set_ylabel(unit)
    ax.set_title(f"{result['law'].upper()} {result['mode']} step: overshoot "
                 f"{result['overshoot']:.1f} %", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    axu.plot(t, u, lw=0.8)
    axu.set_ylabel("u")
    axu.set_xlabel("t (s)")
    axu.grid(alpha=0.3)
    _save(plt, fig, path)


def plot_robustness(rows: list[dict], path: str | Path) -> None:
    """Cut-off and RMS error per case, FL beside SMC."""
    plt, fig, (ax, axr) = _figure(2, height=3.6)
    labels = list(dict.fromkeys(r["label"] for r in rows))
    laws = list(dict.fromkeys(r["law"] for r in rows))
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(laws))
    for j, law in enumerate(laws):
        by = {r["label"]: r for r in rows if r["law"] == law}
        fc = [by[l]["cutoff_hz"] or np.nan for l in labels]
        rms = [by[l]["rms_error_ratio"] * 100 for l in labels]
        ax.bar(x + j * width, fc, width, label=law.upper())
        axr.bar(x + j * width, rms, width, label=law.upper())
    for a in (ax, axr):
        a.set_xticks(x + width * (len(laws) - 1) / 2)
        a.set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
        a.grid(axis="y", alpha=0.3)
        a.legend(fontsize=7)
    ax.set_ylabel("cut-off (Hz)")
    axr.set_ylabel("RMS error (% of amplitude)")
    _save(plt, fig, path)


def plot_loop_timing(periods_ms: dict, nominal_ms: float, path: str | Path) -> None:
    """Histogram of the timer's periods per executor (log counts) up to 4x nominal, 0.05 ms bins;
    longer periods are counted in the legend."""
    plt, fig, (ax,) = _figure(1, height=3.6)
    top = 4.0 * nominal_ms
    bins = np.arange(0.0, top + 0.05, 0.05)
    for name, p in periods_ms.items():
        p = np.asarray(p)
        longer = int(np.sum(p > top))
        ax.hist(np.minimum(p, top), bins=bins, histtype="step", lw=1.2,
                label=f"{name}: {p.size} periods, {longer} longer than {top:g} ms "
                      f"(max {p.max():.1f} ms)")
    ax.axvline(nominal_ms, color="k", ls=":", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("timer period (ms)")
    ax.set_ylabel("count")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    _save(plt, fig, path)


__all__ = ["plot_bandwidth", "plot_loop_timing", "plot_robustness", "plot_step"]
