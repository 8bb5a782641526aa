"""The DAQ driver loop: sample, decide, drive, publish; reconnect; never leave a current on.

ROS-free, so the whole driver is tested against the bench without DDS; the ROS
node (``sma_plant/daq_driver``) only moves its samples and commands between
topics and this loop, and maps its phases onto the lifecycle::

    configure()   open and check the device (outputs safe)        -> DeviceError on failure
    activate()    start the sampling thread; commands are taken
    deactivate()  outputs safe FIRST, then stop the thread (device stays open)
    cleanup()     outputs safe, close the device

One sample period in the sampling thread (device-clocked: one per frame;
polled: one per tick of the back-end's schedule)::

    m = daq.read()                         # SI measurement; on error outputs already safe
    safety.command(u, m.t_sample)          # every command received since the last tick
    d = safety.update(m.t_sample, T_a, T_b, device_fault=holding or behind)
    daq.apply(d.u, d.currents) if d.enabled else daq.hold_safe()
    publish(sample)

A reading older than ``stale_after`` when the loop gets it means the host is
behind its device, which keeps applying the last drive meanwhile: the outputs
are driven safe at once and held with ``DEVICE_FAULT`` ("readings N ms old: the
host is behind the device") until a fresh reading with no older frame queued
behind it (drained to the newest frame).

Errors: every :class:`DeviceError` has already driven the outputs safe (see
:meth:`Daq.read`). Then a lost link (timeout, unavailable) closes the device
and reconnects with exponential back-off; a bad frame or an untrusted reading
keeps the link, and if no good sample comes for ``reconnect_after`` s the
device is re-opened (handshake again). After any fault the drive stays cut
(``DEVICE_FAULT``) for ``recovery_samples`` good samples in a row, so a flaky
link cannot toggle the currents.

The safety logic is :class:`sma_core.safety.DriveSafety`, the same as the
simulated plant's: command watchdog, over-temperature cut-off with hysteresis,
refusal of NaN/inf commands. The over-temperature limit is also handed to the
device as its own trip (:mod:`sma_core.daq.trip`: raw codes that judge every
sample as the host does), armed at every open and when the limits change: it
cuts in the device's sample period even while this host is stalled. A device
without one is logged (warn) and shown in the diagnostics.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable

from ..contract import Sample
from ..contract.command import as_command
from ..rig import Rig
from ..safety import DriveSafety, SafetyBits, SafetyLimits, check_limit, describe
from .backend import DeviceError, DeviceTimeout, DeviceUnavailable, ProtocolError, SensorFault
from .channels import ChannelMap, ChannelMapError, default_map_path, load_channel_map
from .device import Backoff, Daq, Measurement, confirmable
from .stats import CommandLatency, DaqStats
from .trip import DISARM


def channel_map_for(value: str, device: str = "") -> ChannelMap:
    """The channel map a user names: a YAML file, or a map shipped with sma_core
    (``adam6024``, ``bench_serial``, ...), with its device address overridden by
    ``device`` (Modbus ``host:port`` or a port, serial a device path; "" = as in the map).
    ChannelMapError naming what is wrong."""
    if not value:
        raise ChannelMapError("parameter channel_map is empty: give a channel-map YAML file or "
                              "a shipped name (adam6024, serial, bench_modbus, bench_serial)")
    if value.endswith((".yaml", ".yml")) or "/" in value:
        cmap = load_channel_map(value)
    else:
        cmap = load_channel_map(default_map_path(value))
    if not device:
        return cmap
    d = dict(cmap.device)
    if cmap.backend == "modbus":
        host, sep, port = device.rpartition(":")
        try:
            d["port"] = int(port)
        except ValueError:
            raise ChannelMapError(f"parameter device: {device!r} is not host:port or a port "
                                  "number for a Modbus device") from None
        if sep and host:
            d["host"] = host
    else:
        d["port"] = device
    return dataclasses.replace(cmap, device=d)


def error_kind(exc: DeviceError) -> str:
    """The diagnostics' name for an error."""
    if isinstance(exc, DeviceTimeout):
        return "timeout"
    if isinstance(exc, DeviceUnavailable):
        return "unavailable"
    if isinstance(exc, (ProtocolError, SensorFault)):
        return exc.kind
    return "unavailable"


class DaqDriver:
    """A DAQ device driven by :class:`DriveSafety`, sampled in its own thread.

    Parameters
    ----------
    cmap : ChannelMap
    publish : callable(sma_core.contract.Sample)
        Called from the sampling thread once per good sample, stamped on the system
        clock: the device's sample instant (host monotonic) plus the offset of the
        system clock taken once at construction, so stamps keep the device's spacing.
    rate : float
        Sample rate asked of the device (serial) or poll rate (Modbus), Hz.
    rig, limits : the drive law and the safety thresholds.
    recovery_samples : int
        Good samples in a row after a fault before the drive is enabled again.
    reconnect_after : float
        s without a good sample (bad frames, faulty readings) before re-opening.
    backoff : Backoff
        Delays between reconnection attempts.
    max_latency : float
        s. A device-clocked sample older than this when read, with newer ones
        already waiting (the host fell behind the device), is skipped: counted as
        dropped (a gap in the sequence) instead of acting on stale data and staying
        behind. The newest waiting sample is always used.
    stale_after : float
        s. A reading older than this when the loop gets it
        (``time.monotonic() - m.t_sample``: the host is behind its device) drives
        the outputs safe and holds them with ``DEVICE_FAULT`` until a reading no
        older than this arrives with no frame waiting behind it (the queue
        drained to the newest frame). Default 10 ms: 5 periods at 500 Hz.
    log : callable(level, message), level in "info", "warn", "error"; errors are
        throttled to one line per second with a count of those suppressed.
    daq : Daq, optional (default: built from ``cmap``).
    realtime_priority : int
        0 (default): the sampling thread runs at normal priority. 1..99: it asks
        Linux for SCHED_FIFO at that priority (needs CAP_SYS_NICE or an rtprio
        limit, e.g. ``@realtime - rtprio 99`` in /etc/security/limits.conf), so a
        busy machine cannot delay a sample, or the cut after a fault, by a
        scheduler time slice; refused: logged, and the thread runs normally.
    poll_commands : callable() -> iterable of ``sma_core.contract.Command`` (or float u), optional
        Called at each tick for the commands received since the last one (a node
        taking them straight from its subscription); default: those handed to
        :meth:`command`. Their sample-to-command latency is in the diagnostics.
    """

    def __init__(self, cmap: ChannelMap, publish: Callable[[Sample], None], *,
                 rate: float = 500.0, rig: Rig | None = None, limits: SafetyLimits | None = None,
                 recovery_samples: int = 50, reconnect_after: float = 0.5,
                 max_latency: float = 0.1, stale_after: float = 0.01,
                 backoff: Backoff | None = None, log: Callable[[str, str], None] | None = None,
                 daq: Daq | None = None, realtime_priority: int = 0,
                 poll_commands: Callable[[], Iterable] | None = None):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
        if isinstance(recovery_samples, float) and not recovery_samples.is_integer():
            raise ValueError(f"recovery_samples must be a whole number, got {recovery_samples!r}")
        self.recovery_samples = int(check_limit("recovery_samples", recovery_samples))
        self.stale_after = check_limit("stale_after", stale_after)
        self.cmap = cmap
        self.rate = float(rate)
        self.rig = rig if rig is not None else Rig()
        self.daq = daq if daq is not None else Daq(cmap, rig=self.rig)
        self.safety = DriveSafety(self.rig, limits)
        self.publish = publish
        self._poll_commands = poll_commands
        if not 0 <= int(realtime_priority) <= 99:
            raise ValueError(f"realtime_priority must be in 0..99, got {realtime_priority!r}")
        self.realtime_priority = int(realtime_priority)
        self.realtime = False
        self.commands_received = 0
        self.commands_refused = 0
        self.reconnect_after = float(reconnect_after)
        self.max_latency = float(max_latency)
        self.behind = False          # holding the drive off: the host is behind the device
        self.behind_events = 0       # times the host fell behind (readings older than stale_after)
        self.behind_worst = 0.0      # s, oldest reading seen
        self._behind_log_t = -math.inf
        self._behind_suppressed = 0
        self.backoff = backoff if backoff is not None else Backoff()
        self._log = log or (lambda level, msg: None)
        self.stats = DaqStats(1.0 / self.rate)
        self.latency = CommandLatency()
        self.info = None
        self.connected = False
        self.state = "unconfigured"
        self._commands: collections.deque = collections.deque(maxlen=64)
        self._commands_lock = threading.Lock()
        self._drive_lock = threading.Lock()
        self._active = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.switch_interval = sys.getswitchinterval()  # s, the GIL's while sampling
        self._switch_interval_before: float | None = None
        self._hold = self.recovery_samples
        self._last_good = time.monotonic()
        self._last_seq: int | None = None
        self._pub_seq = 0
        self._last_pub_t: float | None = None
        self._skipped_pending = 0
        self._err_t = 0.0
        self._err_suppressed = 0
        self.last_sample: Sample | None = None
        #: system clock - monotonic clock, ns: a sample's stamp is its instant plus this.
        self.clock_offset_ns = time.time_ns() - time.monotonic_ns()
        self.trips: dict[str, tuple[int, int]] = {}
        self._trip_report: str | None = None
        self._arm_trip()

    def monotonic(self, sample: Sample) -> float:
        """The instant of ``sample`` on the host's monotonic clock, s."""
        return (sample.stamp_ns - self.clock_offset_ns) * 1e-9

    def final_sample(self) -> Sample | None:
        """After the cut (shutdown): the last sample again, one tick on, currents 0, ``u`` NaN,
        DEVICE_FAULT; None when nothing was sampled. It becomes :attr:`last_sample`."""
        last = self.last_sample
        if last is None:
            return None
        self.last_sample = last.cut(self.clock_offset_ns + time.monotonic_ns(), last.sequence + 1)
        return self.last_sample

    # ------------------------------------------------------------ limits
    def set_limits(self, limits: SafetyLimits) -> None:
        """New safety thresholds: the host's at once, the device's trip re-armed."""
        self.safety.set_limits(limits)
        with self._drive_lock:
            try:
                self._arm_trip()
            except DeviceError as exc:
                self._log("error", f"re-arming the device trip failed: {exc}")

    def _arm_trip(self) -> None:
        lim = self.safety.limits
        try:
            self.trips = self.daq.set_temperature_trip(lim.temperature_limit,
                                                       lim.temperature_hysteresis)
        except ValueError as exc:
            self.trips = {}
            self.daq.backend.set_trips({n: DISARM for n in ("temperature_a", "temperature_b")
                                        if n in self.cmap.inputs})
            self._log("warn", f"no device trip: {exc}")

    def trip_status(self) -> str:
        """What the device's own trip is: armed codes, or why there is none."""
        armed = self.daq.backend.trips_armed
        if self.trips and armed >= set(self.trips):
            cal = {n: self.cmap.inputs[n].to_si for n in self.trips}
            return "armed: " + "; ".join(
                f"{n} past code {t} ({cal[n](t):.2f} degC), rearm at {r} ({cal[n](r):.2f} degC)"
                for n, (t, r) in self.trips.items())
        if self.trips and armed:
            return f"partly armed ({', '.join(sorted(armed))} of {', '.join(self.trips)})"
        return "none: the device has no over-temperature trip of its own"

    def _report_trip(self) -> None:
        status = self.trip_status()
        if status == self._trip_report:
            return
        self._trip_report = status
        if status.startswith("armed"):
            self._log("info", f"device trip {status}")
        else:
            self._log("warn", f"device trip {status}: only this host cuts an over-temperature, "
                              "and a host stalled after an enabled write is stopped only by the "
                              f"device watchdog ({self.cmap.device.get('watchdog', 'none')} s)")

    # ------------------------------------------------------------ lifecycle
    def configure(self) -> str:
        """Open and check the device; returns its description. Raises DeviceError."""
        self.info = self.daq.open(self.rate)
        self._report_trip()
        self.stats = DaqStats(self.info.period)
        self.connected = True
        self.state = "inactive"
        self._hold = self.recovery_samples
        self._log("info", f"DAQ ready: {self.info.description}")
        return self.info.description

    def activate(self) -> None:
        """Start sampling and accepting commands."""
        if self._thread is not None:
            return
        with self._commands_lock:
            self._commands.clear()
        if self._poll_commands is not None:
            # Commands queued while inactive are stale: the watchdog must not see them as new.
            list(self._poll_commands())
        self._stop.clear()
        self._active = True
        self._hold = self.recovery_samples
        self.behind = False
        self.state = "active"
        self._set_switch_interval()
        self._thread = threading.Thread(target=self._run, name="daq-sampling", daemon=True)
        self._thread.start()

    def _set_switch_interval(self) -> None:
        """GIL switch interval of the process: an eighth of the sample period.

        Every blocking call of the sampling thread (a socket write, a wait for a
        frame) releases the GIL, and taking it back waits until the thread that
        holds it (the node's executor) is asked to let go: up to the interval,
        5 ms by default, longer than the 2 ms period at 500 Hz and also under
        SCHED_FIFO. ``test/bench/gil_switch.py`` on a 2-core host, one busy Python
        thread: a 20-byte socket write by a SCHED_FIFO thread took up to 10.1 ms
        (99th percentile 5.2 ms) at 5 ms, up to 0.3 ms (0.02 ms) at 0.25 ms.
        Restored at :meth:`deactivate`.
        """
        if self._switch_interval_before is None:
            self._switch_interval_before = sys.getswitchinterval()
        self.switch_interval = min(self._switch_interval_before, self.info.period / 8.0)
        sys.setswitchinterval(self.switch_interval)

    def deactivate(self) -> bool:
        """Outputs safe first, then stop sampling. True if the device took the safe state."""
        with self._drive_lock:
            self._active = False
            took = self.daq.safe()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._switch_interval_before is not None:
            sys.setswitchinterval(self._switch_interval_before)
            self.switch_interval = self._switch_interval_before
            self._switch_interval_before = None
        self.state = "inactive" if self.connected else "unconfigured"
        return took

    def cleanup(self) -> None:
        """Outputs safe, device closed."""
        if self._thread is not None:
            self.deactivate()
        self.daq.safe()
        self.daq.close()
        self.connected = False
        self.state = "unconfigured"

    def shutdown(self) -> None:
        """Safe and closed, from any state (SIGINT, SIGTERM, errors)."""
        self.deactivate()
        self.cleanup()

    # ------------------------------------------------------------ commands
    def command(self, command) -> None:
        """A drive command received (any thread; a ``Command`` or a float u); applied at the
        next sample."""
        if self._active:
            with self._commands_lock:
                self._commands.append(as_command(command))

    # ------------------------------------------------------------ sampling
    def _error(self, exc: DeviceError) -> None:
        kind = error_kind(exc)
        self.stats.error(kind, str(exc), getattr(exc, "channel", None) if kind in
                         ("range", "stuck", "status") else None)
        self._count_safe()
        self._hold = self.recovery_samples
        now = time.monotonic()
        if now - self._err_t >= 1.0:
            more = f" ({self._err_suppressed} more errors in the last second)" if self._err_suppressed else ""
            self._log("error", f"DAQ {kind}: {exc}; outputs driven safe{more}")
            self._err_t = now
            self._err_suppressed = 0
        else:
            self._err_suppressed += 1
        if isinstance(exc, (DeviceTimeout, DeviceUnavailable)) or now - self._last_good > self.reconnect_after:
            self._disconnect(kind)

    def _count_safe(self) -> None:
        """Into the statistics: the safe command the device interface last timed."""
        if self.daq.last_safe_latency is not None:
            self.stats.safe(self.daq.last_safe_latency, self.daq.last_safe_confirmed,
                            self.daq.last_safe_cut)
            self.daq.last_safe_latency = None

    def _disconnect(self, why: str) -> None:
        self.daq.safe(confirm=False)
        self.daq.close()
        if self.connected:
            self.stats.disconnects += 1
            self._log("warn", f"DAQ disconnected ({why}); reconnecting with back-off")
        self.connected = False
        self.state = "reconnecting"

    def _reconnect(self) -> None:
        delay = self.backoff.next()
        if self._stop.wait(delay):
            return
        try:
            self.info = self.daq.open(self.rate)
        except DeviceError as exc:
            self.stats.connect_failures += 1
            self.stats.last_error = f"reconnect: {exc}"
            return
        except Exception as exc:  # noqa: BLE001 (a half-dead device may raise anything)
            self.stats.connect_failures += 1
            self.stats.last_error = f"reconnect: {type(exc).__name__}: {exc}"
            return
        self.backoff.reset()
        self.stats.reconnects += 1
        self.stats.reset_windows()
        self.connected = True
        self.state = "active"
        self._hold = self.recovery_samples
        self._last_good = time.monotonic()
        self._last_seq = None
        self._log("info", f"DAQ reconnected: {self.info.description}")
        self._report_trip()

    def _set_priority(self) -> None:
        if not self.realtime_priority:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
            self.realtime = True
            self._log("info", f"sampling thread at SCHED_FIFO priority {self.realtime_priority}")
        except (OSError, AttributeError) as exc:
            self._log("warn", f"realtime_priority {self.realtime_priority} refused ({exc}); "
                              "sampling at normal priority")

    def _run(self) -> None:
        self._set_priority()
        try:
            self._sample_loop()
        except BaseException as exc:  # noqa: BLE001 (a bug must not leave a current on)
            with self._drive_lock:
                self.daq.safe()
            self.state = "failed"
            self.stats.last_error = f"sampling thread failed: {type(exc).__name__}: {exc}"
            try:
                self._log("error", f"DAQ sampling stopped by an internal error, outputs safe: "
                                   f"{type(exc).__name__}: {exc}")
            except Exception:  # noqa: BLE001
                pass
            raise

    def _sample_loop(self) -> None:
        self._last_good = time.monotonic()
        self._last_seq = None
        while not self._stop.is_set():
            if not self.connected:
                self._reconnect()
                continue
            try:
                m = self.daq.read()
            except DeviceError as exc:
                if self._stop.is_set():
                    break
                self._error(exc)
                continue
            self._last_good = m.host_time
            backlog = getattr(self.daq.backend, "backlog", None)
            # Age of the reading, s: how far the host runs behind the device it drives.
            now = time.monotonic()
            age = now - m.t_sample
            if age > self.stale_after:
                self._fell_behind(age, now)
            elif self.behind and not (backlog is not None and backlog()):
                self._caught_up(age)
            if backlog is not None and age > self.max_latency and backlog():
                self.stats.skipped += 1
                self._skipped_pending += 1
                continue
            try:
                if not self._tick(m):
                    break
            except DeviceError as exc:
                self.daq.safe_after(time.monotonic(), confirmable(exc))
                self._error(exc)
        with self._drive_lock:
            self.daq.safe()

    def _log_transition(self, sample: Sample) -> None:
        """A log line at each change of the safety state."""
        last = self.last_sample
        bits = sample.safety
        if last is not None and last.safety == bits:
            return
        if bits:
            self._log("warn" if bits == SafetyBits.STALE_COMMAND else "error",
                      f"currents cut ({describe(bits)})")
        else:
            self._log("info", "drive enabled")

    def _fell_behind(self, age: float, detected: float) -> None:
        """A reading ``age`` s old, found so at ``detected`` (monotonic s): outputs safe
        now, held with DEVICE_FAULT until caught up."""
        self.behind_worst = max(self.behind_worst, age)
        if self.behind:
            return
        self.behind = True
        self.behind_events += 1
        with self._drive_lock:
            if self._active:
                # Cut at once (never raises): the device applies the last drive until told.
                self.daq.safe_after(detected, True)
                self._count_safe()
        msg = (f"readings {age * 1e3:.0f} ms old: the host is behind the device; outputs "
               f"held safe (DEVICE_FAULT) until a reading within {self.stale_after * 1e3:g} ms")
        self.stats.last_error = msg
        now = time.monotonic()
        if now - self._behind_log_t >= 1.0:
            more = (f" ({self._behind_suppressed} more times in the last second)"
                    if self._behind_suppressed else "")
            self._log("warn", msg + more)
            self._behind_log_t = now
            self._behind_suppressed = 0
        else:
            self._behind_suppressed += 1

    def _caught_up(self, age: float) -> None:
        self.behind = False
        if time.monotonic() - self._behind_log_t < 1.0 and self._behind_suppressed:
            return
        self._log("info", f"caught up with the device: reading {age * 1e3:.1f} ms old, "
                          "no frame waiting; the drive may be enabled again")

    def _tick(self, m: Measurement) -> bool:
        if self._poll_commands is not None:
            pending = list(self._poll_commands())
        else:
            with self._commands_lock:
                pending = list(self._commands)
                self._commands.clear()
        for command in map(as_command, pending):
            self.commands_received += 1
            self.latency.record(command)
            if not self.safety.command(command.u, m.t_sample):
                self.commands_refused += 1
        holding = self._hold > 0
        if holding:
            self._hold -= 1
        # Stale readings (older than stale_after, s) never enable the drive.
        d = self.safety.update(m.t_sample, m.temperature_a, m.temperature_b,
                               device_fault=holding or self.behind)
        with self._drive_lock:
            if not self._active:
                return False
            if d.enabled:
                applied, u_applied = self.daq.apply(d.u, d.currents)
            else:
                self.daq.hold_safe()
                applied, u_applied = (0.0, 0.0), d.u
        i_a = m.current_a if math.isfinite(m.current_a) else applied[0]
        i_b = m.current_b if math.isfinite(m.current_b) else applied[1]
        # Published sequence: +1 per sample period across reconnects too (a device that
        # restarts its counter must not make the sequence go back), gaps = lost samples.
        if self._last_pub_t is None:
            gap, seq = 0, 0
        else:
            if self._last_seq is None:
                gap = max(0, round((m.t_sample - self._last_pub_t) / self.info.period) - 1)
            else:
                gap = m.gap + self._skipped_pending
            seq = self._pub_seq + gap + 1
        self._pub_seq, self._last_pub_t = seq, m.t_sample
        self._skipped_pending = 0
        sample = Sample(self.clock_offset_ns + round(m.t_sample * 1e9), seq, m.theta, m.torque,
                        m.temperature_a, m.temperature_b, i_a, i_b, u_applied, d.u_requested,
                        int(d.bits))
        self.publish(sample)
        self._log_transition(sample)
        self.last_sample = sample
        self.stats.sample(gap, m.host_time, m.due, time.monotonic() - m.t_sample)
        self._last_seq = m.sequence
        self.stats.repeated = self.daq.repeated
        self.stats.device_watchdog = self.daq.device_watchdog
        self.stats.drive(bool(d.bits & SafetyBits.OVER_TEMPERATURE), not d.enabled)
        return True


__all__ = ["DaqDriver", "channel_map_for", "error_kind"]
