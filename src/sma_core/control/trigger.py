"""When the control loop computes: on each new sample, with a timer as the watchdog.

A free-running timer of period T samples the driver's stream at a random phase:
a tick comes 0 to T after the sample it acts on, and about one tick in five
finds no new sample and repeats its command (issue 15). Computing on arrival
acts on every sample as soon as it is there; the loop's ``rate_hz`` timer stays
as the watchdog, and computes only when no sample came for ``watchdog_periods``
periods, so the safe state still follows a lost stream.

Rules (T = 1 / rate_hz, s; stamps are the driver's, ns):

    compute on a sample   when  stamp - stamp of the last sample computed on >= min_spacing * T
                          (or < 0: the driver restarted its clock)
                          and  delay - best delay <= behind_periods * T
    compute on the timer  when  now - instant of the last computation          >= watchdog_periods * T

The first keeps a driver faster than the controller's rate from making it
compute more often (a 1 kHz stream: every other sample); it reads the driver's
stamps, not the arrival instants, so the arrivals' jitter drops no sample of a
stream at the controller's rate. The second keeps a controller that fell
behind (a queue of samples on a loaded machine) from acting on old samples one
by one: ``delay`` is the receiving host's clock minus the sample's stamp, and
the best delay its running minimum (allowed to rise by ``DELAY_DRIFT`` s per s,
so a clock offset between hosts cancels and a clock step is followed); a sample
that waited ``behind_periods`` longer than the best has successors waiting,
which are acted on instead. Samples not computed on are still observed (the
estimators see every sample).

Both bounds sit above what the stream's own jitter reaches, so they act only
on a backlog or a lost stream: a sample published late upstream (the driver's
tick woke late) has no successor waiting, and passing it over, or computing
before it on the watchdog, would cost a period (docs/control.md, "Acting on
the newest sample", has the runs with bounds of 1 and 1.5 periods).
"""

from __future__ import annotations

import math

#: Trigger names of the ``trigger`` parameter.
TRIGGERS = ("sample", "timer")
#: Least stamp spacing, in periods, between two samples the loop computes on.
MIN_SPACING = 0.75
#: Periods without a computation after which the watchdog timer computes.
WATCHDOG_PERIODS = 2.5
#: Periods a sample may have waited beyond the best delay and still be computed on.
BEHIND_PERIODS = 5.0
#: Rate at which the best delay may rise, s per s of stamps (follows clock drift and steps).
DELAY_DRIFT = 1e-3


class SampleTrigger:
    """Decides, per sample and per watchdog tick, whether the loop computes now.

    Parameters
    ----------
    period : control period T, s (> 0).
    min_spacing, watchdog_periods, behind_periods : the rules of the module docstring,
        in periods.
    """

    def __init__(self, period: float, min_spacing: float = MIN_SPACING,
                 watchdog_periods: float = WATCHDOG_PERIODS,
                 behind_periods: float = BEHIND_PERIODS):
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s, got {period!r}")
        if not 0 < min_spacing <= 1:
            raise ValueError(f"min_spacing must be in (0, 1] periods, got {min_spacing!r}")
        if not watchdog_periods > 1:
            raise ValueError(f"watchdog_periods must be > 1 period, got {watchdog_periods!r}")
        if not behind_periods > 0:
            raise ValueError(f"behind_periods must be > 0, got {behind_periods!r}")
        self.period = float(period)
        self._spacing_ns = int(round(min_spacing * period * 1e9))
        self._watchdog_s = watchdog_periods * period
        self._behind_ns = behind_periods * period * 1e9
        self._stamp_ns: int | None = None     # stamp of the last sample computed on
        self._computed_s = -math.inf          # instant of the last computation (any cause)
        self._best_ns: float | None = None    # running minimum of the delay, ns
        self._best_stamp_ns = 0
        self.on_samples = 0                   # computations on a sample
        self.on_watchdog = 0                  # computations by the watchdog (no new sample)
        self.passed_over = 0                  # samples only observed: newer ones were waiting

    def _behind(self, stamp_ns: int, delay_ns: int) -> bool:
        """Whether the sample waited ``behind_periods`` more than the best delay (best kept)."""
        if self._best_ns is None or stamp_ns < self._best_stamp_ns:
            self._best_ns = delay_ns
        else:
            risen = self._best_ns + DELAY_DRIFT * (stamp_ns - self._best_stamp_ns)
            self._best_ns = min(float(delay_ns), risen)
        self._best_stamp_ns = stamp_ns
        return delay_ns - self._best_ns > self._behind_ns

    def sample(self, stamp_ns: int, now: float, delay_ns: int | None = None) -> bool:
        """A sample stamped ``stamp_ns`` arrived at ``now`` (s), ``delay_ns`` after its stamp by
        the receiving host's clock (None: not known): compute on it?"""
        if delay_ns is not None and self._behind(int(stamp_ns), int(delay_ns)):
            self.passed_over += 1
            return False
        if self._stamp_ns is not None and 0 <= stamp_ns - self._stamp_ns < self._spacing_ns:
            return False
        self._stamp_ns = int(stamp_ns)
        self._computed_s = now
        self.on_samples += 1
        return True

    def watchdog(self, now: float) -> bool:
        """The timer ticked at ``now`` (s): compute without a new sample?"""
        if now - self._computed_s < self._watchdog_s:
            return False
        self._computed_s = now
        self.on_watchdog += 1
        return True


__all__ = ["BEHIND_PERIODS", "DELAY_DRIFT", "MIN_SPACING", "SampleTrigger", "TRIGGERS",
           "WATCHDOG_PERIODS"]
