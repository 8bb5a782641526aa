"""Timing of a periodic control loop from the instants its callback ran.

Given the steady-clock instants ``t_k`` (s) at which a timer callback started,
the nominal period ``T`` and the process's CPU time over the run:

    rate            (n - 1) / (t_last - t_first)                          Hz
    rate error      100 (rate - 1/T) T                                    %
    period error    |(t_k+1 - t_k) - T|, its p50, p99 and max              ms
    missed periods  sum over intervals of max(0, round((t_k+1 - t_k) / T) - 1)
    CPU share       CPU time of the process / wall time of the run        (1 = one core)

Given also the sequence ``q_k`` of the newest sample each period used (the
state's ``sample_sequence``):

    repeated        periods whose q_k equals q_k-1 (no new sample: the command repeated)
    skipped         sum of max(0, q_k - q_k-1 - 1) (samples no period computed on)

and the driver's drive reports over the run (``command_latency``): the
sample-to-command latency, receipt by the driver minus the stamp of the sample
the command answers (``sma_core.contract.Command``):

    over limit      commands later than 1 ms / commands answering a sample      (exact)
    p99, max        the worst report period's p99, the largest latency          ms

The instants are the stamps of the controller's state messages, recorded by the
recorder node with the driver's /diagnostics (``sma_core.experiments.ros_run``);
this module only analyses them, so it runs without ROS.
"""

from __future__ import annotations

import math

import numpy as np

from ..daq.stats import CommandLatency


def loop_timing(times_s, period_s: float, cpu_s: float | None = None,
                wall_s: float | None = None) -> dict:
    """The measures of the module docstring, as a JSON-ready dict."""
    t = np.asarray(times_s, dtype=float)
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"loop_timing: need at least 3 callback instants, got {t.size}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("loop_timing: instants must be finite and strictly increasing")
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"loop_timing: period must be > 0 s, got {period_s}")
    d = np.diff(t)
    err = np.abs(d - period_s)
    span = float(t[-1] - t[0])
    rate = (t.size - 1) / span
    missed = int(np.sum(np.maximum(0, np.rint(d / period_s) - 1)))
    wall = span if wall_s is None else float(wall_s)
    out = {
        "callbacks": int(t.size),
        "duration_s": span,
        "nominal_rate_hz": 1.0 / period_s,
        "mean_rate_hz": rate,
        "rate_error_percent": 100.0 * (rate * period_s - 1.0),
        "period_error_ms": {"p50": float(np.percentile(err, 50) * 1e3),
                            "p99": float(np.percentile(err, 99) * 1e3),
                            "max": float(err.max() * 1e3)},
        "period_ms": {"min": float(d.min() * 1e3), "max": float(d.max() * 1e3)},
        "missed_periods": missed,
        "cpu_share": (float(cpu_s) / wall) if cpu_s is not None and wall > 0 else None,
    }
    return out


def sample_use(sequences, safe=None) -> dict:
    """Periods that found no new sample and samples no period used, from the states'
    ``sample_sequence`` in time order (0: no sample yet, left out); ``safe``: the states'
    ``safe_state`` flags, counted as ``safe_periods``."""
    q = np.asarray(sequences, dtype=np.int64)
    safe_periods = int(np.sum(np.asarray(safe, dtype=bool))) if safe is not None else 0
    q = q[q > 0]
    d = np.diff(q) if q.size >= 2 else np.zeros(0, dtype=np.int64)
    return {"periods": int(q.size), "repeated": int(np.sum(d == 0)),
            "skipped": int(np.sum(np.maximum(0, d - 1))), "backwards": int(np.sum(d < 0)),
            "safe_periods": safe_periods}


def command_latency(first: dict, reports: list[dict]) -> dict:
    """The run's sample-to-command latency from a driver's drive reports (their key-values as
    dicts, :class:`sma_core.daq.stats.CommandLatency`): ``first`` the report just before the
    run, ``reports`` those of the run, in time order."""
    keys = CommandLatency
    if not reports:
        return {"commands": 0, "over_limit": 0, "over_limit_share": math.nan,
                "p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan,
                "naming_no_sample": 0, "limit": keys.OVER_LIMIT}

    def since(key):   # a count over the run
        return int(reports[-1].get(key, 0)) - int(first.get(key, 0))

    def figures(name):
        v = np.array([float(r.get(keys.FIGURE.format(name), "nan")) for r in reports])
        return v[np.isfinite(v)]

    n, over = since(keys.ANSWERING), since(keys.OVER_LIMIT)
    p50, p99, top = figures("p50"), figures("p99"), figures("max")
    return {"commands": n, "over_limit": over, "over_limit_share": over / n if n else math.nan,
            "p50_ms": float(np.median(p50)) if p50.size else math.nan,
            "p99_ms": float(p99.max()) if p99.size else math.nan,
            "max_ms": float(top.max()) if top.size else math.nan,
            "naming_no_sample": since(keys.NAMING_NONE), "limit": keys.OVER_LIMIT}


#: Issue 15's targets per machine: rate error (%) and p99 period error (ms) at most; on a
#: quiet machine no missed period either.
TARGETS = {"quiet": (0.1, 0.5), "load": (1.0, 2.0)}
#: Share of commands that may be later than the latency limit (p99 under it).
LATENCY_SHARE = 0.01


def meets_targets(timing: dict) -> dict:
    """Issue 15's targets, for each machine of :data:`TARGETS`, as booleans.

    Each: the mean rate and the p99 period error within the machine's bounds (quiet: no
    missed period); with the states' sample use, a new sample in every period and no
    safe-state period; with the driver's latency, at most 1 % of commands over its limit.
    """
    out = {}
    for machine, (rate_percent, p99_ms) in TARGETS.items():
        met = {"rate": abs(timing["rate_error_percent"]) <= rate_percent,
               "period_error_p99": timing["period_error_ms"]["p99"] < p99_ms}
        if machine == "quiet":
            met["no_missed_period"] = timing["missed_periods"] == 0
        use = timing.get("samples")
        if use is not None:
            met["new_sample_every_period"] = use["repeated"] == 0
            met["no_safe_state"] = use.get("safe_periods", 0) == 0
        latency = timing.get("command_latency")
        if latency is not None:
            met["latency_p99"] = latency["commands"] > 0 and (
                latency["over_limit"] <= LATENCY_SHARE * latency["commands"])
        out[machine] = met
    return out


__all__ = ["LATENCY_SHARE", "TARGETS", "command_latency", "loop_timing", "meets_targets",
           "sample_use"]
