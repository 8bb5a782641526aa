"""Timing of a periodic control loop from the instants its callback ran.

Given the steady-clock instants ``t_k`` (s) at which a timer callback started,
the nominal period ``T`` and the process's CPU time over the run:

    rate            (n - 1) / (t_last - t_first)                          Hz
    rate error      100 (rate - 1/T) T                                    %
    period error    |(t_k+1 - t_k) - T|, its p50, p99 and max              ms
    missed periods  sum over intervals of max(0, round((t_k+1 - t_k) / T) - 1)
    CPU share       CPU time of the process / wall time of the run        (1 = one core)

The instants are the stamps of the controller's state messages, recorded by the
recorder node (``sma_core.experiments.ros_run``); this module only analyses them,
so it runs without ROS.
"""

from __future__ import annotations

import math

import numpy as np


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


def meets_targets(timing: dict, rate_tolerance_percent: float = 0.5,
                  p99_limit_ms: float = 1.0) -> dict:
    """The issue's targets: mean rate within 0.5 % of nominal, p99 period error under 1 ms."""
    return {"rate_within_tolerance": abs(timing["rate_error_percent"]) <= rate_tolerance_percent,
            "p99_under_limit": timing["period_error_ms"]["p99"] < p99_limit_ms}


__all__ = ["loop_timing", "meets_targets"]
