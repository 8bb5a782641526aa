"""Counters and windowed figures of a DAQ driver, for its diagnostics. Bounded memory.

Everything here is O(1) per sample and of fixed size: rings of the last
``window`` latencies and arrival times, and counters whose keys are fixed sets
(error kinds, channel names).
"""

from __future__ import annotations

import math

import numpy as np


class Ring:
    """The last ``size`` floats pushed (a fixed numpy buffer)."""

    def __init__(self, size: int):
        if size < 1:
            raise ValueError(f"ring size must be >= 1, got {size}")
        self._a = np.full(size, np.nan)
        self._n = 0

    def push(self, x: float) -> None:
        self._a[self._n % self._a.size] = x
        self._n += 1

    def values(self) -> np.ndarray:
        """The stored values, oldest first."""
        if self._n < self._a.size:
            return self._a[:self._n].copy()
        k = self._n % self._a.size
        return np.concatenate([self._a[k:], self._a[:k]])

    def __len__(self) -> int:
        return min(self._n, self._a.size)

    def clear(self) -> None:
        self._n = 0


class DaqStats:
    """What the diagnostics report: rate, latency, lost/late samples, faults, reconnects."""

    ERROR_KINDS = ("timeout", "unavailable", "checksum", "garbage", "exception", "sequence",
                   "device_error", "version", "identity", "refused", "range", "stuck", "status",
                   "frozen", "adc")

    def __init__(self, period: float, window: int = 5000):
        self.period = float(period)
        self.samples = 0
        self.late = 0
        self.dropped = 0
        self.gaps = 0
        self.repeated = 0
        self.skipped = 0
        self.errors = {k: 0 for k in self.ERROR_KINDS}
        self.sensor_faults: dict[str, int] = {}
        self.disconnects = 0
        self.reconnects = 0
        self.connect_failures = 0
        self.safe_events = 0
        self.safe_latency_max = 0.0
        self.cut_events = 0
        self.cut_latency_max = 0.0
        self.safe_confirmed_max = 0.0
        self.device_watchdog = 0
        self.over_temperature_samples = 0
        self.over_temperature_events = 0
        self.cut_samples = 0
        self.last_error = ""
        self._hot = False
        self._latency = Ring(window)
        self._arrivals = Ring(max(16, int(round(1.0 / self.period)) + 1))

    def sample(self, gap: int, host_time: float, due: float, latency: float) -> None:
        """A sample published: ``gap`` samples lost before it, arrival, due time, latency (s)."""
        self.samples += 1
        if gap > 0:
            self.gaps += 1
            self.dropped += gap
        if host_time - due > self.period:
            self.late += 1
        self._latency.push(latency)
        self._arrivals.push(host_time)

    def drive(self, over_temperature: bool, cut: bool) -> None:
        """The drive decision of one sample."""
        if over_temperature:
            self.over_temperature_samples += 1
            if not self._hot:
                self.over_temperature_events += 1
        self._hot = over_temperature
        if cut:
            self.cut_samples += 1

    def error(self, kind: str, message: str, channel: str | None = None) -> None:
        self.errors[kind if kind in self.errors else "garbage"] += 1
        if channel is not None:
            self.sensor_faults[channel] = self.sensor_faults.get(channel, 0) + 1
        self.last_error = message

    def safe(self, latency: float, confirmed: float = math.nan, cut: bool = False) -> None:
        """A fault's safe command was sent ``latency`` s after detection (acknowledged
        ``confirmed`` s after it; NaN when the link could not answer); ``cut``: it found
        the drive on (not a repeat of the safe state while a fault persists)."""
        self.safe_events += 1
        self.safe_latency_max = max(self.safe_latency_max, latency)
        if cut:
            self.cut_events += 1
            self.cut_latency_max = max(self.cut_latency_max, latency)
        if confirmed == confirmed:
            self.safe_confirmed_max = max(self.safe_confirmed_max, confirmed)

    def rate(self) -> float:
        """Samples per second over the last second or so (NaN with fewer than 2 samples)."""
        t = self._arrivals.values()
        if t.size < 2 or t[-1] <= t[0]:
            return math.nan
        return (t.size - 1) / (t[-1] - t[0])

    def latency(self) -> dict[str, float]:
        """Median, p99 and max of the last ``window`` sample->publish latencies, s."""
        v = self._latency.values()
        if v.size == 0:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        p50, p99 = np.percentile(v, [50, 99])
        return {"p50": float(p50), "p99": float(p99), "max": float(v.max())}

    def reset_windows(self) -> None:
        """Forget windowed figures (after a reconnect the old arrivals mean nothing)."""
        self._arrivals.clear()

    def snapshot(self) -> dict:
        """All figures as plain values."""
        return {
            "samples": self.samples, "rate": self.rate(), "late": self.late,
            "dropped": self.dropped, "gaps": self.gaps, "repeated": self.repeated,
            "skipped": self.skipped,
            "errors": dict(self.errors), "sensor_faults": dict(self.sensor_faults),
            "disconnects": self.disconnects, "reconnects": self.reconnects,
            "connect_failures": self.connect_failures, "safe_events": self.safe_events,
            "safe_latency_max": self.safe_latency_max, "cut_events": self.cut_events,
            "cut_latency_max": self.cut_latency_max,
            "safe_confirmed_max": self.safe_confirmed_max, "device_watchdog": self.device_watchdog,
            "over_temperature_samples": self.over_temperature_samples,
            "over_temperature_events": self.over_temperature_events,
            "cut_samples": self.cut_samples, "latency": self.latency(),
            "last_error": self.last_error,
        }


class CommandLatency:
    """Sample-to-command latency of the commands a driver takes (``Command.latency_ns``).

    Counts since start (commands answering a sample, those over :attr:`LIMIT_S`,
    those naming no sample) and, per report, the median, p99 and max of the
    latencies since the previous report (at most ``window`` of them).
    """

    #: The loop's latency target, s (issue 15: p99 under 1 ms).
    LIMIT_S = 1e-3
    #: The diagnostics' keys: the counts since start, and a report period's figure
    #: (``FIGURE.format("p50" | "p99" | "max")``, ms).
    ANSWERING = "commands_answering_a_sample"
    OVER_LIMIT = f"commands_over_{1e3 * LIMIT_S:g}_ms"
    NAMING_NONE = "commands_naming_no_sample"
    FIGURE = "command_latency_{}_ms"

    def __init__(self, window: int = 5000):
        self._ring = Ring(window)
        self.answering = 0
        self.over_limit = 0
        self.naming_none = 0

    def record(self, command) -> None:
        """One ``sma_core.contract.Command`` received."""
        latency_ns = command.latency_ns
        if latency_ns is None:
            self.naming_none += 1
            return
        latency = latency_ns * 1e-9
        self.answering += 1
        if latency > self.LIMIT_S:
            self.over_limit += 1
        self._ring.push(latency)

    def take(self) -> dict[str, float]:
        """Median, p99 and max (s) of the latencies since the last call (NaN: none); clears them."""
        v = self._ring.values()
        self._ring.clear()
        if v.size == 0:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        p50, p99 = np.percentile(v, [50, 99])
        return {"p50": float(p50), "p99": float(p99), "max": float(v.max())}

    def key_values(self) -> list[tuple[str, str]]:
        """The diagnostics' key-values (a report period's figures, :meth:`take`, and the counts)."""
        figures = self.take()
        return [*((self.FIGURE.format(k), f"{1e3 * v:.3f}") for k, v in figures.items()),
                (self.ANSWERING, str(self.answering)), (self.OVER_LIMIT, str(self.over_limit)),
                (self.NAMING_NONE, str(self.naming_none))]


__all__ = ["CommandLatency", "DaqStats", "Ring"]
