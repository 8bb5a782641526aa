"""The simulated plant's DAQ loop: pacing, lockstep, the command hand-off. ROS-free.

``sma_plant/plant`` runs it around :class:`sma_core.bench.SimulatedDAQ`, as
``sma_plant/daq_driver`` runs :class:`sma_core.daq.driver.DaqDriver` around a
device; the node only moves commands in and samples out (callbacks).

Time (docs/driver-contract.md, *Time*). In real time the ticks are paced on the
steady clock at absolute deadlines (no drift) and sample k is stamped
``origin_ns + round(k * 1e9 / rate)``, the origin the system clock when the
loop starts (tick 0's deadline, after the node's seconds of start-up): stamps
are exactly periodic and a late wake-up delays publication, never a stamp.
Faster than real time the plant is the clock: stamps from 0 (sim time), paced
at ``time_scale`` times real time (0: as fast as it goes); with ``lockstep``
sim time is held at 0 until a client both publishes commands and reads
samples, then each tick waits (at most ``lockstep_timeout`` wall s) for the
command answering the previous sample or a later one (its ``sample_stamp``, or
its stamp when it names none). The watchdog counts the plant's time.

One tick::

    commands since the last tick -> daq.command(u)       (the safety logic)
    s = daq.sample(); publish(s); daq.advance()
    (lockstep) wait for the answer to s
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import numpy as np

from ..contract import Command, Sample
from ..contract.report import drive_status, sampling_status
from ..safety import SafetyBits, describe
from .stats import CommandLatency

#: Poll period of a lockstep tick waiting for its command, s.
LOCKSTEP_POLL = 50e-6


class PlantLoop:
    """The loop of the simulated plant; settings may change between ticks (live parameters).

    Parameters
    ----------
    daq : sma_core.bench.SimulatedDAQ
    take_commands : callable() -> iterable of ``sma_core.contract.Command``: the
        commands received since the last call (in sim time, ``stamp_ns`` is the
        stamp of the sample each answers).
    publish : callable(Sample): one sample, every tick.
    report : callable(sample, [(name, Status), ...]): the diagnostics, every
        ``diagnostics_period`` wall s and once at the end.
    peers_matched : callable() -> bool: a client publishes commands and reads samples.
    commander_present : callable() -> bool: a command publisher is matched.
    log : callable(level, message), level in info, warn, error.
    real_time, time_scale, lockstep, lockstep_timeout, diagnostics_period : see above.
    clock_ns : callable() -> int, the system clock in ns (read once, at the start of
        :meth:`run`: the stamp of tick 0 in real time).
    outbox : callable() -> (key-values, warning or None) of the publishing queue.
    """

    def __init__(self, daq, *, take_commands: Callable[[], Iterable[Command]],
                 publish: Callable[[Sample], None], report, peers_matched, commander_present,
                 log, real_time: bool = True, time_scale: float = 0.0, lockstep: bool = True,
                 lockstep_timeout: float = 1.0, diagnostics_period: float = 1.0,
                 clock_ns: Callable[[], int] = time.time_ns, outbox=lambda: ((), None)):
        self.daq = daq
        self._take, self._publish, self._report = take_commands, publish, report
        self._peers_matched, self._commander = peers_matched, commander_present
        self._log, self._outbox = log, outbox
        self.real_time = bool(real_time)
        self.time_scale = float(time_scale)
        self.lockstep = bool(lockstep)
        self.lockstep_timeout = float(lockstep_timeout)
        self.diagnostics_period = float(diagnostics_period)
        self._clock_ns = clock_ns
        daq.origin_ns = 0
        self.commands_received = 0
        self.commands_refused = 0
        self._answered_ns = -1          # newest stamp a command answered
        self.latency = CommandLatency()
        self._queue: list[float] = []
        self._logged_bits = -1
        self._reanchor = True
        self.last_stats = None

    def set_time_scale(self, scale: float) -> None:
        self.time_scale = float(scale)
        self._reanchor = True

    # ------------------------------------------------------------ commands
    def _fetch(self) -> None:
        """Queue the commands received since the last call, noting the newest answered stamp."""
        for command in self._take():
            self._queue.append(command.u)
            self.latency.record(command)
            answered = command.sample_stamp_ns or command.stamp_ns
            self._answered_ns = max(self._answered_ns, int(answered))

    def _drain(self) -> None:
        """Hand every command that reached the plant before this tick to the safety logic."""
        self._fetch()
        for u in self._queue:
            self.commands_received += 1
            if not self.daq.command(u):
                self.commands_refused += 1
        self._queue.clear()

    def _wait_for_peers(self, stop) -> None:
        """Lockstep: hold sim time until a client (command writer, sample reader) is there."""
        if self._peers_matched():
            return
        self._log("info", "lockstep: sim time held until a node publishes commands and reads "
                          "samples")
        while not (stop.is_set() or self._peers_matched()):
            time.sleep(0.01)

    def _wait_for_answer(self, stamp_ns: int, stop) -> None:
        """Lockstep: poll for the command answering the sample stamped ``stamp_ns``."""
        if not self._commander():
            return
        deadline = time.monotonic() + self.lockstep_timeout
        while not stop.is_set():
            self._fetch()
            if self._answered_ns >= stamp_ns or time.monotonic() > deadline:
                return
            time.sleep(LOCKSTEP_POLL)

    # ------------------------------------------------------------ reports
    def _log_transition(self, s: Sample) -> None:
        bits = s.safety
        if bits == self._logged_bits:
            return
        t = s.stamp_ns * 1e-9 - self.daq.origin_ns * 1e-9
        if bits:
            level = "warn" if bits == SafetyBits.STALE_COMMAND else "error"
            self._log(level, f"t={t:.3f} s: currents cut ({describe(bits)}): "
                             + "; ".join(self.daq.reasons))
        else:
            self._log("info", f"t={t:.3f} s: drive enabled")
        self._logged_bits = bits

    def statuses(self, s: Sample, stats: dict, message: str | None = None):
        """[(name, Status)] of the drive and the sampling."""
        drive = drive_status(s, self.daq.reasons, self.commands_received,
                             self.commands_refused, self.daq.safety.limits,
                             extra=self.latency.key_values() if self.real_time else ())
        if message:
            drive.message = message
        outbox, held_up = self._outbox()
        sampling = sampling_status(
            target_hz=self.daq.rate_hz, achieved_hz=stats["rate_hz"], speed=stats["speed"],
            real_time=self.real_time, samples=s.sequence + 1, late=stats["late"],
            lateness_p99=stats["p99"], lateness_max=stats["max"], outbox=outbox,
            held_up=held_up)
        return [("drive", drive), ("sampling", sampling)]

    def describe(self) -> str:
        if self.real_time:
            return "real time"
        return ("faster than real time, " + (f"{self.time_scale:g}x" if self.time_scale > 0
                                             else "as fast as possible")
                + (", lockstep" if self.lockstep else ""))

    # ------------------------------------------------------------ the loop
    def run(self, stop) -> Sample:
        """Tick until ``stop`` (a threading.Event) is set; then cut the drive, publish that
        last sample (currents 0, DEVICE_FAULT) and report it. Returns it."""
        daq = self.daq
        period = daq.period
        lateness, late = [], 0
        if self.real_time:  # tick k's deadline is wall0 + k T, its stamp origin + k T
            daq.origin_ns = int(self._clock_ns())
        wall0 = time.monotonic()
        diag_wall, diag_k = wall0, daq.k
        anchor_wall, anchor_k = wall0, daq.k
        s = None
        if not self.real_time and self.lockstep:
            self._wait_for_peers(stop)
        while not stop.is_set():
            k = daq.k
            deadline = None
            if self.real_time:
                deadline = wall0 + k * period
            elif self.time_scale > 0:
                if self._reanchor:
                    anchor_wall, anchor_k = time.monotonic(), k
                    self._reanchor = False
                deadline = anchor_wall + (k - anchor_k) * period / self.time_scale
            if deadline is not None:
                delay = deadline - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                behind = time.monotonic() - deadline
                lateness.append(behind)
                late += behind > period
            self._drain()
            s = daq.sample()
            self._publish(s)
            self._log_transition(s)
            daq.advance()
            now = time.monotonic()
            if now - diag_wall >= self.diagnostics_period:
                window = np.asarray(lateness) if lateness else np.zeros(1)
                self.last_stats = {"rate_hz": (daq.k - diag_k) / (now - diag_wall),
                                   "speed": (daq.k - diag_k) * period / (now - diag_wall),
                                   "late": late, "p99": float(np.percentile(window, 99)),
                                   "max": float(window.max())}
                self._report(s, self.statuses(s, self.last_stats))
                lateness.clear()
                diag_wall, diag_k = now, daq.k
            if not self.real_time and self.lockstep:
                self._wait_for_answer(s.stamp_ns, stop)
        # Currents off first, then tell the readers.
        final = daq.cut("drive off: the plant is shutting down")
        self._publish(final)
        stats = self.last_stats or {"rate_hz": 0.0, "speed": 0.0, "late": late, "p99": 0.0,
                                    "max": 0.0}
        self._report(final, self.statuses(final, stats, message="drive off: shut down"))
        self._log("info", f"stopped after {daq.k} samples; currents cut")
        return final


__all__ = ["LOCKSTEP_POLL", "PlantLoop"]
