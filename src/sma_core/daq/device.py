"""A DAQ session: a back-end plus its channel map, in SI units, with fault detection.

:class:`Daq` turns raw samples into :class:`Measurement` (SI, on the host's
monotonic clock) and drive decisions into output codes. It detects what the
back-end cannot: a reading outside its limits or its calibration table, a
channel whose raw code has not changed for ``stuck_after`` samples, a device
whose own sample counter stopped, a device status bit. On every error it
drives the outputs safe first, then raises, so no caller can forget to.

Sample instant on the host clock: a device with its own clock (``clock:
device``) is mapped to the host's monotonic clock by the minimum-delay
estimate of :class:`DeviceClock`; ``host_monotonic`` (the bench on the same
host) and devices without a clock need no mapping.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import random
import time
from collections.abc import Mapping

from ..rig import Rig
from . import serial_protocol as sp
from .backend import Backend, DeviceError, DeviceInfo, DeviceTimeout, DeviceUnavailable, ProtocolError, SensorFault
from .channels import ChannelMap
from .trip import temperature_trips


def make_backend(cmap: ChannelMap) -> Backend:
    """The back-end a channel map names."""
    if cmap.backend == "modbus":
        from .modbus_tcp import ModbusBackend
        return ModbusBackend(cmap)
    if cmap.backend == "serial":
        from .serial_line import SerialBackend
        return SerialBackend(cmap)
    raise ValueError(f"{cmap.source}: unknown backend {cmap.backend!r}")


def confirmable(exc: DeviceError) -> bool:
    """Whether the link still carries answers after ``exc`` (a safe command can be confirmed)."""
    if isinstance(exc, (DeviceTimeout, DeviceUnavailable)):
        return False
    return not (isinstance(exc, ProtocolError) and exc.kind in ("garbage", "checksum"))


class DeviceClock:
    """Device time -> host monotonic time: offset = min(arrival - device time) over a window.

    The transport delay is at least zero, so the smallest (arrival - device
    time) seen is the clock offset plus the shortest delay; taking the minimum
    over ``bins`` bins of ``bin_seconds`` follows slow drift and forgets a
    device reset. Bounded: ``bins`` numbers.
    """

    def __init__(self, mode: str, bin_seconds: float = 1.0, bins: int = 10):
        self.mode = mode
        self.bin_seconds = float(bin_seconds)
        self._bins: collections.deque = collections.deque(maxlen=bins)

    def reset(self) -> None:
        self._bins.clear()

    def host_time(self, device_time: float, arrival: float) -> float:
        """Host monotonic time of the sample instant."""
        if self.mode != "device":
            return min(device_time, arrival)
        d = arrival - device_time
        b = math.floor(arrival / self.bin_seconds)
        if self._bins and self._bins[-1][0] == b:
            if d < self._bins[-1][1]:
                self._bins[-1] = (b, d)
        else:
            self._bins.append((b, d))
        offset = min(v for _, v in self._bins)
        return device_time + offset


class Backoff:
    """Reconnect delays: ``initial`` doubling to ``maximum`` s, +-``jitter`` fraction."""

    def __init__(self, initial: float = 0.05, maximum: float = 2.0, jitter: float = 0.1):
        if not (0 < initial <= maximum):
            raise ValueError(f"backoff needs 0 < initial <= maximum, got {initial}, {maximum}")
        self.initial, self.maximum, self.jitter = float(initial), float(maximum), float(jitter)
        self._next = self.initial

    def next(self) -> float:
        d = self._next
        self._next = min(self._next * 2.0, self.maximum)
        return d * (1.0 + self.jitter * (2.0 * random.random() - 1.0))

    def reset(self) -> None:
        self._next = self.initial


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One sample in SI units (temperatures degC); absent channels are NaN.

    ``t_sample``: the sampling instant, host ``time.monotonic()`` s.
    ``host_time``: arrival on the host. ``due``: when it was due (polled: the
    poll's deadline; streamed: t_sample). ``gap``: samples lost just before
    this one. ``current_a/b``: current-sense readings (NaN without them).
    """

    sequence: int
    gap: int
    t_sample: float
    host_time: float
    due: float
    theta: float
    torque: float
    temperature_a: float
    temperature_b: float
    current_a: float
    current_b: float
    status: int
    raw: Mapping[str, int]


class Daq:
    """A back-end and its channel map: SI in, SI out, faults detected, safe on error.

    Parameters
    ----------
    cmap : ChannelMap
    backend : Backend, optional
        Default: the one ``cmap.backend`` names.
    rig : Rig, optional
        The drive law, for a differential (``u``) output.
    frozen_after : int
        A device sample counter that has not advanced for this many samples in a
        row is a frozen device (fault). Polled devices repeat a counter now and
        then when polled faster than they convert; a few repeats are counted, not faults.
    """

    def __init__(self, cmap: ChannelMap, backend: Backend | None = None, *, rig: Rig | None = None,
                 frozen_after: int = 25):
        self.cmap = cmap
        self.backend = backend if backend is not None else make_backend(cmap)
        self.rig = rig if rig is not None else Rig()
        self.frozen_after = int(frozen_after)
        self.clock = DeviceClock(cmap.device.get("clock", "device"))
        self.info: DeviceInfo | None = None
        self._last_seq: int | None = None
        self._last_dev_seq: int | None = None
        self._dev_repeats = 0
        self._stuck = {name: [None, 0] for name, ch in cmap.inputs.items() if ch.stuck_after}
        self.safe_outputs = {name: ch.safe_code() for name, ch in cmap.outputs.items()}
        if cmap.enable is not None:
            self.safe_outputs["enable"] = cmap.enable.code(False)
        self.repeated = 0
        self.device_watchdog = 0
        self.last_safe_latency: float | None = None
        self.last_safe_confirmed = math.nan
        self.last_safe_cut = False
        self.outputs_safe = True

    # ------------------------------------------------------------ lifecycle
    def open(self, rate: float) -> DeviceInfo:
        """Connect and check the device; outputs left safe. Raises DeviceError."""
        self.info = self.backend.open(rate)
        self.outputs_safe = True
        self._last_seq = self._last_dev_seq = None
        self._dev_repeats = 0
        for s in self._stuck.values():
            s[0], s[1] = None, 0
        self.clock.reset()
        return self.info

    def close(self) -> None:
        self.backend.close()

    @property
    def is_open(self) -> bool:
        return self.backend.is_open

    # ------------------------------------------------------------ sampling
    def read(self) -> Measurement:
        """The next sample in SI units. On any fault: outputs safe first, then DeviceError."""
        try:
            raw = self.backend.read()
            return self._convert(raw)
        except DeviceError as exc:
            self.safe_after(time.monotonic(), confirmable(exc))
            raise

    def _convert(self, raw) -> Measurement:
        if self._last_seq is not None and raw.sequence <= self._last_seq:
            raise ProtocolError(f"sample sequence {raw.sequence} does not advance "
                                f"(last {self._last_seq}): a repeated or reordered frame", "sequence")
        gap = 0 if self._last_seq is None else raw.sequence - self._last_seq - 1
        self._last_seq = raw.sequence
        if raw.device_sequence is not None:
            if self._last_dev_seq is not None and raw.device_sequence == self._last_dev_seq:
                self._dev_repeats += 1
                self.repeated += 1
                if self._dev_repeats >= self.frozen_after:
                    raise SensorFault(f"the device's sample counter has stayed at "
                                      f"{raw.device_sequence} for {self._dev_repeats} polls: "
                                      "the device is frozen", "device", "frozen")
            else:
                self._dev_repeats = 0
            self._last_dev_seq = raw.device_sequence
        if raw.status & sp.STATUS_ADC_FAULT:
            raise SensorFault("the device reports a converter fault", "device", "adc")
        if raw.status & sp.STATUS_WATCHDOG:
            self.device_watchdog += 1
        for name in raw.flagged:
            raise SensorFault(f"{name}: the device's status register flags the input "
                              "(over/under range or open circuit)", name, "status")
        si = {}
        for name, ch in self.cmap.inputs.items():
            code = raw.values[name]
            value = ch.to_si(code)
            why = ch.fault(code, value)
            if why:
                raise SensorFault(why, name, "range")
            st = self._stuck.get(name)
            if st is not None:
                if code == st[0]:
                    st[1] += 1
                    if st[1] >= ch.stuck_after:
                        raise SensorFault(f"{name}: raw code {code} unchanged for {st[1]} samples "
                                          f"(stuck_after {ch.stuck_after}): a stuck sensor or "
                                          "converter", name, "stuck")
                else:
                    st[0], st[1] = code, 1
            si[name] = value
        t_sample = self.clock.host_time(raw.device_time, raw.host_time)
        due = raw.scheduled if raw.scheduled is not None else t_sample
        nan = math.nan
        return Measurement(raw.sequence, gap, t_sample, raw.host_time, due, si["theta"],
                           si.get("torque", nan), si["temperature_a"], si["temperature_b"],
                           si.get("current_a", nan), si.get("current_b", nan), raw.status,
                           dict(raw.values))

    def set_temperature_trip(self, limit: float, hysteresis: float) -> dict[str, tuple[int, int]]:
        """Ask the device to cut by itself past ``limit`` degC, rearm below ``limit - hysteresis``.

        The raw codes (:func:`sma_core.daq.trip.temperature_trips`) make the device
        judge each sample as the host's safety does. ValueError if a limit is outside
        an input's calibration; DeviceError if the link fails while arming.
        """
        trips = temperature_trips(self.cmap.inputs, limit, hysteresis)
        self.backend.set_trips(trips)
        return trips

    # ------------------------------------------------------------ outputs
    def output_codes(self, u: float, currents: tuple[float, float]) -> tuple[dict, tuple[float, float], float]:
        """Codes for a drive decision, and the currents (A) and u those codes command."""
        out = self.cmap.outputs
        codes: dict[str, int] = {}
        if self.cmap.drive == "differential":
            codes["u"] = out["u"].to_raw(u)
            u_applied = out["u"].to_si(codes["u"])
            applied = self.rig.current(u_applied)
        else:
            codes["current_a"] = out["current_a"].to_raw(currents[0])
            codes["current_b"] = out["current_b"].to_raw(currents[1])
            applied = (out["current_a"].to_si(codes["current_a"]),
                       out["current_b"].to_si(codes["current_b"]))
            u_applied = u
        if self.cmap.enable is not None:
            codes["enable"] = self.cmap.enable.code(True)
        return codes, applied, u_applied

    def apply(self, u: float, currents: tuple[float, float]) -> tuple[tuple[float, float], float]:
        """Write an enabled drive; returns the currents (A) and u the written codes command."""
        codes, applied, u_applied = self.output_codes(u, currents)
        self.backend.write(codes)
        self.outputs_safe = False
        return applied, u_applied

    def hold_safe(self) -> None:
        """Write the safe codes as a normal output update (keeps a device watchdog fed)."""
        self.backend.write(self.safe_outputs)
        self.outputs_safe = True

    def safe_after(self, detected: float, confirm: bool) -> bool:
        """Safe outputs for a fault detected at ``detected`` (monotonic s).

        Records ``last_safe_latency``: from detection to the safe command handed
        to the link (what the host controls; the device acts on arrival),
        ``last_safe_confirmed``: to the device's acknowledgement (NaN: none), and
        ``last_safe_cut``: whether the last output written was a drive (the command
        cut a current) rather than the safe state already (a repeat of it).
        """
        self.last_safe_cut = not self.outputs_safe
        self.backend.last_safe_sent = None
        took = self.safe(confirm)
        done = time.monotonic()
        sent = self.backend.last_safe_sent
        self.last_safe_latency = (sent if sent is not None else done) - detected
        self.last_safe_confirmed = done - detected if (took and confirm) else math.nan
        return took

    def safe(self, confirm: bool = True) -> bool:
        """Drive both currents off now. True if the device took it (or, with
        ``confirm=False``, if the command was sent); never raises."""
        try:
            self.backend.safe(confirm)
        except DeviceError:
            return False
        except Exception:  # noqa: BLE001 (a dead connection may raise anything)
            return False
        self.outputs_safe = True
        return True


__all__ = ["Backoff", "Daq", "DeviceClock", "Measurement", "make_backend"]
