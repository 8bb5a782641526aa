"""Serial-line back-end: a microcontroller DAQ speaking the SMA-DAQ protocol (pyserial).

The protocol (``docs/serial-protocol.md``, :mod:`sma_core.daq.serial_protocol`)
is device-clocked: after ``START`` the device sends one sample frame per period
and the host answers each with a command frame. ``open`` runs the handshake::

    host: STOP            (in case the device still streams from an earlier session)
    host: HELLO,1         device: HELLO,1,<device>,<firmware>,<max rate>,<inputs>,<outputs>
    host: RATE,<hz>       device: OK,RATE,<hz>
    host: WDOG,<ms>       device: OK,WDOG,<ms>
    host: SAFE            device: OK,SAFE
    host: START           device: OK,START, then S frames

and checks that the device speaks version 1 and has every field the channel
map names. The port is opened exclusively (a second driver on the same device
fails at open, it does not steal samples).
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Mapping

import serial

from . import serial_protocol as sp
from .backend import (
    Backend,
    DeviceError,
    DeviceInfo,
    DeviceTimeout,
    DeviceUnavailable,
    ProtocolError,
    RawSample,
    unwrap,
)
from .channels import ChannelMap
from .immediate import write_now


def nearest_wrap(raw: int, bits: int, reference: int) -> int:
    """The integer congruent to ``raw`` mod 2**bits nearest ``reference``."""
    modulus = 1 << bits
    return reference + ((raw - reference + modulus // 2) % modulus) - modulus // 2


class SerialBackend(Backend):
    """A DAQ on a serial line (USB CDC or UART), from a channel map with ``backend: serial``."""

    kind = "serial"

    def __init__(self, cmap: ChannelMap, *, handshake_timeout: float = 1.0):
        if cmap.backend != "serial":
            raise ValueError(f"{cmap.source}: channel map is for backend {cmap.backend!r}, not serial")
        self.cmap = cmap
        self.port = cmap.device["port"]
        self.timeout = float(cmap.device["timeout"])
        self.handshake_timeout = float(handshake_timeout)
        self._ser: serial.Serial | None = None
        self._fd: int | None = None
        self._buf = bytearray()
        self._write_lock = threading.Lock()
        self._hello: sp.Hello | None = None
        self._cseq = 0
        self._seq: int | None = None
        self._t_us: int | None = None
        self._in_index: dict[str, int] = {}
        self._out_names: list[str] = []
        self.period = 0.0
        self.ignored_frames = 0
        self.last_safe_sent: float | None = None
        self.trip_supported = True

    # ------------------------------------------------------------------ I/O
    @property
    def is_open(self) -> bool:
        return self._ser is not None and self._ser.is_open

    def _send(self, data: bytes, *, immediate: bool = False) -> None:
        """Write ``data``; with ``immediate`` first with the GIL held, as far as the port
        takes it without waiting (:func:`~sma_core.daq.immediate.write_now`)."""
        ser = self._ser
        if ser is None:
            raise DeviceUnavailable(f"{self.port}: not open")
        try:
            with self._write_lock:
                sent = 0
                if immediate and self._fd is not None:
                    try:
                        sent = write_now(self._fd, data)
                    except ValueError:  # a blocking descriptor: all of it the ordinary way
                        pass
                if sent < len(data):  # the rest waits for room, GIL released
                    ser.write(data[sent:])
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeout(f"{self.port}: write timed out ({exc})") from exc
        except (serial.SerialException, OSError) as exc:
            raise DeviceUnavailable(f"{self.port}: write failed: {exc}") from exc

    def _line(self, deadline: float) -> bytes:
        """The next complete line, or DeviceTimeout at ``deadline`` (monotonic s)."""
        ser = self._ser
        if ser is None:
            raise DeviceUnavailable(f"{self.port}: not open")
        while True:
            nl = self._buf.find(b"\n")
            if nl >= 0:
                line = bytes(self._buf[:nl + 1])
                del self._buf[:nl + 1]
                return line
            if len(self._buf) > sp.MAX_LINE:
                # No newline in a whole frame's length: garbage; resynchronise at the next newline.
                junk = bytes(self._buf[:40])
                self._buf.clear()
                raise ProtocolError(f"{self.port}: {sp.MAX_LINE}+ bytes without a newline "
                                    f"({junk!r}...)", "garbage")
            now = time.monotonic()
            if now >= deadline:
                raise DeviceTimeout(f"{self.port}: no complete frame within {self.timeout:g} s")
            try:
                if self._fd is not None:
                    # POSIX: wait and read on the descriptor pyserial opened and configured
                    # (a third of the CPU of Serial.read at 500 frames/s).
                    ready, _, _ = select.select([self._fd], [], [], deadline - now)
                    if not ready:
                        continue
                    data = os.read(self._fd, 4096)
                    if not data:
                        raise DeviceUnavailable(f"{self.port}: the device hung up")
                else:
                    waiting = ser.in_waiting
                    data = ser.read(waiting if waiting else 1)
            except (serial.SerialException, OSError, TypeError, ValueError) as exc:
                # TypeError/ValueError: a port closed under the read by another thread.
                raise DeviceUnavailable(f"{self.port}: read failed: {exc}") from exc
            self._buf += data

    def _frame(self, deadline: float) -> sp.Frame:
        line = self._line(deadline)
        try:
            return sp.decode(line)
        except sp.FrameError as exc:
            raise ProtocolError(f"{self.port}: {exc}", exc.kind) from None

    def _request(self, frame: bytes, what: str) -> sp.Frame:
        """Send a handshake frame and wait for its OK/ERR (or HELLO), skipping anything else."""
        self._send(frame)
        deadline = time.monotonic() + self.handshake_timeout
        while True:
            try:
                f = self._frame(deadline)
            except ProtocolError:
                continue
            except DeviceTimeout:
                raise DeviceTimeout(f"{self.port}: no answer to {what} within "
                                    f"{self.handshake_timeout:g} s (is it an SMA-DAQ device?)") from None
            if what == "HELLO" and f.kind == "HELLO":
                return f
            if f.kind == "ERR" and f.fields and (f.fields[0] in (what, "VERSION", "SYNTAX")
                                                 or f.fields[-1] == what.lower()):
                raise ProtocolError(f"{self.port}: device refused {what}: {','.join(f.fields)}",
                                    "version" if "VERSION" in f.fields else "refused")
            if f.kind == "OK" and f.fields and f.fields[0] == what:
                return f

    # ------------------------------------------------------------ interface
    def open(self, rate: float) -> DeviceInfo:
        self.close()
        dev = self.cmap.device
        try:
            self._ser = serial.Serial(self.port, baudrate=dev["baudrate"], timeout=min(0.01, self.timeout),
                                      write_timeout=self.timeout, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._ser = None
            raise DeviceUnavailable(f"{self.port}: cannot open: {exc}") from exc
        try:
            self._fd = self._ser.fileno() if os.name == "posix" else None
        except (AttributeError, serial.SerialException):
            self._fd = None
        self._buf.clear()
        self._seq = self._t_us = None
        try:
            self._send(sp.encode("STOP"))
            self._discard(0.05)
            hello = sp.Hello.parse(self._request(sp.encode("HELLO", sp.VERSION), "HELLO"))
            if hello.version != sp.VERSION:
                raise ProtocolError(f"{self.port}: device speaks SMA-DAQ protocol version "
                                    f"{hello.version}; this driver speaks {sp.VERSION}", "version")
            self._check_fields(hello)
            if rate > hello.max_rate:
                raise ProtocolError(f"{self.port}: rate {rate:g} Hz is above the device's "
                                    f"maximum {hello.max_rate:g} Hz", "refused")
            ok = self._request(sp.encode("RATE", f"{rate:g}"), "RATE")
            actual = float(ok.fields[1]) if len(ok.fields) > 1 else rate
            self._request(sp.encode("WDOG", int(round(dev["watchdog"] * 1000))), "WDOG")
            self._arm_trips()
            self._request(sp.encode("SAFE"), "SAFE")
            self._request(sp.encode("START"), "START")
        except (DeviceError, ValueError):
            self.close()
            raise
        self._hello = hello
        self.period = 1.0 / actual
        return DeviceInfo(f"serial {self.port}: {hello.device} firmware {hello.firmware}, "
                          f"protocol v{hello.version}, {actual:g} Hz",
                          self.period, dev["clock"] != "none", True)

    def _arm_trips(self) -> None:
        """The handshake's TRIP frames; a firmware without them (``ERR,SYNTAX``) arms none."""
        self.trips_armed = frozenset()
        self.trip_supported = True
        armed = set()
        for name, (trip, rearm) in self.trips.items():
            field = self.cmap.inputs[name].address
            try:
                ok = self._request(sp.trip(field, trip, rearm), "TRIP")
            except ProtocolError as exc:
                if "SYNTAX,unknown-frame" in str(exc):
                    self.trip_supported = False
                    return
                raise
            if tuple(ok.fields[1:]) == (field, str(trip), str(rearm)):
                armed.add(name)
        self.trips_armed = frozenset(armed)

    def set_trips(self, trips: Mapping[str, tuple[int, int]]) -> None:
        """While streaming the TRIP frames go out at once; read() takes their OK answers."""
        self.trips = dict(trips)
        self.trips_armed = frozenset()
        if self._hello is not None and self.is_open and self.trip_supported:
            for name, (trip, rearm) in self.trips.items():
                self._send(sp.trip(self.cmap.inputs[name].address, trip, rearm))

    def _trip_answer(self, f: sp.Frame) -> None:
        by_field = {self.cmap.inputs[n].address: n for n in self.trips}
        if len(f.fields) == 4 and f.fields[1] in by_field:
            name = by_field[f.fields[1]]
            if tuple(str(c) for c in self.trips[name]) == tuple(f.fields[2:]):
                self.trips_armed = self.trips_armed | {name}

    def _discard(self, duration: float) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end:
            try:
                self._line(end)
            except (ProtocolError, DeviceTimeout):
                pass
        self._buf.clear()

    def _check_fields(self, hello: sp.Hello) -> None:
        inputs = {name: ch.address for name, ch in self.cmap.inputs.items()}
        missing = [f"{name} (field {field!r})" for name, field in inputs.items()
                   if field not in hello.inputs]
        if missing:
            raise ProtocolError(f"{self.port}: the device has no input field for "
                                f"{', '.join(missing)}; its inputs: {', '.join(hello.inputs)}",
                                "identity")
        self._in_index = {name: hello.inputs.index(field) for name, field in inputs.items()}
        outputs = {name: ch.address for name, ch in self.cmap.outputs.items()}
        if self.cmap.enable is not None:
            outputs["enable"] = self.cmap.enable.address
        by_field = {field: name for name, field in outputs.items()}
        unknown = [f for f in outputs.values() if f not in hello.outputs]
        if unknown:
            raise ProtocolError(f"{self.port}: the device has no output field "
                                f"{', '.join(map(repr, unknown))}; its outputs: "
                                f"{', '.join(hello.outputs)}", "identity")
        uncovered = [f for f in hello.outputs if f not in by_field]
        if uncovered:
            raise ProtocolError(f"{self.port}: the channel map does not say what device output(s) "
                                f"{', '.join(map(repr, uncovered))} are; every output must be mapped",
                                "identity")
        self._out_names = [by_field[f] for f in hello.outputs]

    def read(self) -> RawSample:
        hello = self._hello
        if hello is None or self._ser is None:
            raise DeviceUnavailable(f"{self.port}: not open")
        deadline = time.monotonic() + self.timeout
        while True:
            f = self._frame(deadline)
            if f.kind == "S":
                break
            if f.kind == "OK" and tuple(f.fields[:1]) == ("TRIP",):
                self._trip_answer(f)
                continue
            if f.kind == "ERR":
                raise ProtocolError(f"{self.port}: device error {','.join(f.fields)}", "device_error")
            self.ignored_frames += 1
        host_time = time.monotonic()
        try:
            s = sp.SampleFrame.parse(f, len(hello.inputs), len(hello.outputs))
        except sp.FrameError as exc:
            raise ProtocolError(f"{self.port}: {exc}", exc.kind) from None
        self._seq = unwrap(self._seq, s.seq, 32)
        if self.cmap.device["clock"] == "host_monotonic":
            self._t_us = nearest_wrap(s.t_us, 32, int(host_time * 1e6))
        else:
            self._t_us = unwrap(self._t_us, s.t_us, 32)
        values = {name: s.inputs[i] for name, i in self._in_index.items()}
        outputs = dict(zip(self._out_names, s.outputs))
        return RawSample(self._seq, None, self._t_us * 1e-6, host_time, None, values,
                         outputs, s.status)

    def backlog(self) -> bool:
        """Whether a complete frame is already waiting behind the one just read."""
        if b"\n" in self._buf:
            return True
        try:
            return self._ser is not None and self._ser.in_waiting > sp.MAX_LINE
        except (serial.SerialException, OSError, TypeError, ValueError):
            return False

    def write(self, outputs: Mapping[str, int]) -> None:
        codes = [int(outputs[name]) for name in self._out_names]
        self._cseq = (self._cseq + 1) % (1 << 32)
        self._send(sp.command(self._cseq, codes))

    def safe(self, confirm: bool = True) -> None:
        """SAFE sent, never awaited (its OK,SAFE answer interleaves with the sample stream).

        Written with the GIL held (:func:`~sma_core.daq.immediate.write_now`: no blocking
        call, so no GIL hand-over of its own, before ``last_safe_sent``); the ordinary way
        if the port's buffer is full or the descriptor is unknown or blocking.
        """
        self._send(sp.encode("SAFE"), immediate=True)
        self.last_safe_sent = time.monotonic()

    def close(self) -> None:
        ser, self._ser = self._ser, None
        self._fd = None
        self._hello = None
        if ser is None:
            return
        try:
            if ser.is_open:
                with self._write_lock:
                    ser.write(sp.encode("SAFE") + sp.encode("STOP"))
        except Exception:  # noqa: BLE001 (closing a port that may be gone)
            pass
        try:
            ser.close()
        except Exception:  # noqa: BLE001
            pass


__all__ = ["SerialBackend", "nearest_wrap"]
