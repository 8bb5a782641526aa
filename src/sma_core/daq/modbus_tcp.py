"""Modbus TCP back-end: an analog I/O module of the Advantech ADAM-60xx kind (pymodbus).

The host polls: each :meth:`ModbusBackend.read` waits for the next tick of its
own schedule (``rate`` Hz, absolute deadlines; a tick missed entirely is
skipped and shows as a sequence gap), then reads the input registers in as few
requests as the register layout allows (contiguous runs; ``merge_gap`` lets a
request span a hole of that many registers when the device answers for them).
The drive outputs are written with one "write multiple registers" request
(FC16) per contiguous run; the enable line is a coil (FC5), written when it
changes and on every safe().

Default register map (``maps/adam6024.yaml``; 0-based protocol addresses, the
ADAM manual's 4xxxx numbers are these + 40001, 0xxxx coils these + 1)::

    holding 0..3     AI0..AI3: theta, torque, temperature_a, temperature_b (uint16 codes)
    holding 10, 11   AO0, AO1: current_a, current_b commands (12-bit codes)
    holding 20..23   AI0..AI3 status (0 = normal; over/under range, open circuit)
    holding 210      module name (0x6024), checked at open
    coil 16          DO0: current-driver enable

Optional, for devices that have them (a microcontroller Modbus server, the
bench; an ADAM has none): ``sequence_register`` (a uint16 counter the device
advances per conversion: it tells a fresh sample from a repeated one),
``timestamp_register`` (uint32 microseconds, two registers, high word first)
and ``watchdog_register`` (the device's host-idle timeout in ms: no output
write for that long and it drives its outputs safe by itself). Per temperature
input, ``trip_register``: the device's own over-temperature trip, the trip code
at that register and the rearm code at the next (:mod:`sma_core.daq.trip`),
written at every open and when the limits change; equal codes disarm it.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Mapping

from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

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
from .channels import ChannelMap, register_code
from .immediate import send_now
from .serial_line import nearest_wrap

MAX_REGISTERS_PER_READ = 125  # Modbus limit of FC3/FC4


def register_runs(addresses, merge_gap: int = 0,
                  limit: int = MAX_REGISTERS_PER_READ) -> list[tuple[int, int]]:
    """Contiguous (start, count) runs covering ``addresses``, bridging holes of <= merge_gap."""
    runs: list[list[int]] = []
    for a in sorted(set(addresses)):
        if runs and a - (runs[-1][0] + runs[-1][1]) <= merge_gap and a - runs[-1][0] < limit:
            runs[-1][1] = a - runs[-1][0] + 1
        else:
            runs.append([a, 1])
    return [(s, c) for s, c in runs]


class ModbusBackend(Backend):
    """A Modbus TCP analog I/O module, from a channel map with ``backend: modbus``."""

    kind = "modbus"

    def __init__(self, cmap: ChannelMap, *, quiet: bool = True, open_timeout: float = 1.0):
        if cmap.backend != "modbus":
            raise ValueError(f"{cmap.source}: channel map is for backend {cmap.backend!r}, not modbus")
        if quiet:
            # pymodbus logs every timeout at ERROR level; this back-end raises instead.
            logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        self.cmap = cmap
        d = cmap.device
        self.host, self.port, self.unit = d["host"], d["port"], d["unit_id"]
        self.timeout = float(d["timeout"])
        # The first requests after connecting may be slow (device and server warming up).
        self.open_timeout = max(float(open_timeout), self.timeout)
        self._client: ModbusTcpClient | None = None
        self._lock = threading.Lock()
        self.period = 0.0
        self._next = None
        self._tick = 0
        self._dev_seq: int | None = None
        self._dev_t: int | None = None
        self._enable_level: bool | None = None
        self.last_safe_sent: float | None = None
        # What to read each tick.
        addrs = []
        for ch in cmap.inputs.values():
            addrs.append(ch.address)
            if ch.status_register is not None:
                addrs.append(ch.status_register)
        if d["sequence_register"] is not None:
            addrs.append(d["sequence_register"])
        if d["timestamp_register"] is not None:
            addrs += [d["timestamp_register"], d["timestamp_register"] + 1]
        self._read_runs = register_runs(addrs, d.get("merge_gap", 0) or 0)
        self._out_runs = register_runs([ch.address for ch in cmap.outputs.values()], 0)
        self._out_by_address = {ch.address: name for name, ch in cmap.outputs.items()}
        # The safe state's requests, encoded once: a cut sends bytes, it builds nothing.
        self._safe_requests = self._safe_frames(
            {name: ch.safe_code() for name, ch in cmap.outputs.items()})
        self._enable_safe_level = None if cmap.enable is None else bool(cmap.enable.code(False))

    @property
    def is_open(self) -> bool:
        c = self._client
        return c is not None and c.connected

    # ------------------------------------------------------------------ I/O
    def _call(self, what: str, fn, *args, no_response: bool = False, **kwargs):
        client = self._client
        if client is None or not client.connected:
            # Never let pymodbus reconnect inside a request: reconnection is the caller's
            # (with back-off), and a connect attempt must not stall a sample period.
            raise DeviceUnavailable(f"modbus {self.host}:{self.port}: not connected")
        try:
            rr = fn(*args, device_id=self.unit, no_response_expected=no_response, **kwargs)
            if no_response:
                return None
        except ConnectionException as exc:
            raise DeviceUnavailable(f"modbus {self.host}:{self.port}: {what}: {exc}") from exc
        except ModbusIOException as exc:
            raise DeviceTimeout(f"modbus {self.host}:{self.port}: {what}: no valid answer within "
                                f"{self.timeout:g} s ({exc})") from exc
        except ModbusException as exc:
            raise ProtocolError(f"modbus {self.host}:{self.port}: {what}: {exc}", "garbage") from exc
        except OSError as exc:
            raise DeviceUnavailable(f"modbus {self.host}:{self.port}: {what}: {exc}") from exc
        if rr is None:
            raise DeviceTimeout(f"modbus {self.host}:{self.port}: {what}: no answer")
        if rr.isError():
            code = getattr(rr, "exception_code", None)
            raise ProtocolError(f"modbus {self.host}:{self.port}: {what}: exception response "
                                f"(code {code})", "exception")
        return rr

    def _read_registers(self, start: int, count: int) -> list[int]:
        client = self._client
        fn = (client.read_holding_registers if self.cmap.device["table"] == "holding"
              else client.read_input_registers)
        rr = self._call(f"read {count} registers at {start}", fn, start, count=count)
        regs = list(rr.registers)
        if len(regs) != count:
            raise ProtocolError(f"modbus {self.host}:{self.port}: asked for {count} registers at "
                                f"{start}, got {len(regs)}", "garbage")
        return regs

    # ------------------------------------------------------------ interface
    def open(self, rate: float) -> DeviceInfo:
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate}")
        self.close()
        d = self.cmap.device
        client = ModbusTcpClient(self.host, port=self.port, timeout=self.open_timeout, retries=0)
        try:
            connected = client.connect()
        except OSError as exc:
            raise DeviceUnavailable(f"modbus {self.host}:{self.port}: cannot connect: {exc}") from exc
        if not connected:
            client.close()
            raise DeviceUnavailable(f"modbus {self.host}:{self.port}: connection refused or timed out")
        self._client = client
        self._dev_seq = self._dev_t = None
        self._enable_level = None
        try:
            with self._lock:
                ident = d.get("identity")
                if ident:
                    rr = self._call("read identity", client.read_holding_registers,
                                    ident["register"], count=1)
                    if rr.registers[0] != ident["expect"]:
                        raise ProtocolError(
                            f"modbus {self.host}:{self.port}: register {ident['register']} reads "
                            f"0x{rr.registers[0]:04X}, expected 0x{ident['expect']:04X}: not the "
                            "module the channel map describes", "identity")
                if d["watchdog_register"] is not None:
                    self._call("write watchdog", client.write_register, d["watchdog_register"],
                               int(round(d["watchdog"] * 1000)))
                self._write_trips(client)
                for start, count in self._read_runs:
                    self._read_registers(start, count)
            self.safe()
        except (DeviceError, ValueError):
            self.close()
            raise
        client.comm_params.timeout_connect = self.timeout  # shared with its transaction manager
        self.period = 1.0 / rate
        self._next = None
        self._tick = 0
        return DeviceInfo(f"modbus tcp {self.host}:{self.port} unit {self.unit}, polled at {rate:g} Hz",
                          self.period, d["timestamp_register"] is not None and d["clock"] != "none",
                          d["sequence_register"] is not None)

    def _write_trips(self, client) -> None:
        """The trip codes into each input's trip registers (those without one: no trip)."""
        armed = set()
        for name, (trip, rearm) in self.trips.items():
            reg = self.cmap.inputs[name].trip_register
            if reg is None:
                continue
            self._call(f"write trip of {name}", client.write_registers, reg,
                       [int(trip) & 0xFFFF, int(rearm) & 0xFFFF])
            armed.add(name)
        self.trips_armed = frozenset(armed)

    def set_trips(self, trips: Mapping[str, tuple[int, int]]) -> None:
        self.trips = dict(trips)
        self.trips_armed = frozenset()
        if self.is_open:
            with self._lock:
                self._write_trips(self._client)

    def read(self) -> RawSample:
        now = time.monotonic()
        if self._next is None:
            self._next = now
        elif now < self._next:
            time.sleep(self._next - now)
        else:
            missed = int((now - self._next) / self.period)
            self._tick += missed
            self._next += missed * self.period
        scheduled = self._next
        self._next += self.period
        sequence = self._tick
        self._tick += 1
        d = self.cmap.device
        regs: dict[int, int] = {}
        with self._lock:
            t0 = time.monotonic()
            for start, count in self._read_runs:
                for k, v in enumerate(self._read_registers(start, count)):
                    regs[start + k] = v
            t1 = time.monotonic()
        values = {}
        flagged = []
        for name, ch in self.cmap.inputs.items():
            values[name] = register_code(regs[ch.address], ch.raw_type)
            if ch.status_register is not None and regs[ch.status_register]:
                flagged.append(name)
        dev_seq = None
        if d["sequence_register"] is not None:
            self._dev_seq = dev_seq = unwrap(self._dev_seq, regs[d["sequence_register"]], 16)
        if d["timestamp_register"] is not None and d["clock"] != "none":
            raw_t = (regs[d["timestamp_register"]] << 16) | regs[d["timestamp_register"] + 1]
            if d["clock"] == "host_monotonic":
                self._dev_t = nearest_wrap(raw_t, 32, int(t1 * 1e6))
            else:
                self._dev_t = unwrap(self._dev_t, raw_t, 32)
            device_time = self._dev_t * 1e-6
        else:
            device_time = 0.5 * (t0 + t1)
        return RawSample(sequence, dev_seq, device_time, t1, scheduled, values, {}, 0, tuple(flagged))

    def write(self, outputs: Mapping[str, int]) -> None:
        client = self._client
        with self._lock:
            for start, count in self._out_runs:
                codes = [int(outputs[self._out_by_address[a]]) & 0xFFFF for a in range(start, start + count)]
                self._call(f"write outputs at {start}", client.write_registers, start, codes)
            en = self.cmap.enable
            if en is not None and "enable" in outputs:
                level = bool(outputs["enable"])
                if level != self._enable_level:
                    self._call("write enable", client.write_coil, en.address, level)
                    self._enable_level = level

    def safe(self, confirm: bool = True) -> None:
        """Both currents off: the safe codes of every output, then the enable line off.

        The requests are pre-encoded and written straight to the socket with the
        GIL held (:func:`~sma_core.daq.immediate.send_now`: no blocking call, so no
        GIL hand-over of its own, between detection, the cut and ``last_safe_sent``),
        the cut first;
        with ``confirm`` each answer is read and checked. Without it (the link
        just timed out or garbled an answer) nothing is awaited: once every
        request has been handed to TCP, input pending on the socket is discarded
        (a close with unread data would reset the connection and could drop the
        cut) and the connection is closed.
        """
        with self._lock:
            client = self._client
            if client is None or not client.connected:
                raise DeviceUnavailable(f"modbus {self.host}:{self.port}: not connected")
            sock = getattr(client, "socket", None)
            if sock is None:
                raise DeviceUnavailable(f"modbus {self.host}:{self.port}: not connected")
            frames = self._safe_requests
            if self._enable_safe_level is not None:
                self._enable_level = self._enable_safe_level
            # Pre-encoded requests, one send each: the first (every current output to its
            # 0 A code) is the cut and is on the wire at once. Many Modbus TCP devices (and
            # pymodbus's server) take one request at a time, so the next goes after the
            # answer when confirming, and is sent blind otherwise.
            for k, frame in enumerate(frames):
                try:
                    sent = send_now(sock.fileno(), frame)
                    if sent < len(frame):  # send buffer full: wait for room, GIL released
                        sock.setblocking(True)
                        sock.sendall(frame[sent:])
                except OSError as exc:
                    self.close()
                    raise DeviceUnavailable(f"modbus {self.host}:{self.port}: safe: {exc}") from exc
                if k == 0:
                    self.last_safe_sent = time.monotonic()
                if confirm:
                    self._read_answers(client, 1, "safe outputs")
            if confirm:
                return
            self._enable_level = None
            self._discard_input(client)
            sock = getattr(client, "socket", None)
            if sock is not None:
                try:
                    sock.shutdown(socket.SHUT_WR)
                except OSError:
                    pass
            self.close()

    def _safe_frames(self, outputs) -> list[bytes]:
        """Modbus TCP requests of the safe state: FC16 per output run, then FC5 enable off.

        Transaction ids 0xFF00.. (pymodbus counts up from 1; the answers are read, or
        the connection closed, before pymodbus sends again, so they never meet).
        """
        frames = []
        pdus = []
        for start, count in self._out_runs:
            codes = [outputs[self._out_by_address[a]] & 0xFFFF for a in range(start, start + count)]
            pdus.append(bytes([0x10]) + start.to_bytes(2, "big") + count.to_bytes(2, "big")
                        + bytes([2 * count]) + b"".join(c.to_bytes(2, "big") for c in codes))
        en = self.cmap.enable
        if en is not None:
            level = bool(en.code(False))
            pdus.append(bytes([0x05]) + en.address.to_bytes(2, "big")
                        + (b"\xff\x00" if level else b"\x00\x00"))
        for k, pdu in enumerate(pdus):
            frames.append((0xFF00 + k).to_bytes(2, "big") + b"\x00\x00"
                          + (len(pdu) + 1).to_bytes(2, "big") + bytes([self.unit]) + pdu)
        return frames

    def _discard_input(self, client) -> None:
        sock = getattr(client, "socket", None)
        if sock is None:
            return
        sock.setblocking(False)
        try:
            while sock.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            pass

    def _read_answers(self, client, n: int, what: str) -> None:
        """Read ``n`` Modbus TCP answers (MBAP framed) to requests sent without waiting."""
        for _ in range(n):
            try:
                head = client.recv(7)
                if len(head) < 7:
                    raise DeviceTimeout(f"modbus {self.host}:{self.port}: {what}: no answer within "
                                        f"{self.timeout:g} s")
                length = int.from_bytes(head[4:6], "big")
                if not 2 <= length <= 254:
                    raise ProtocolError(f"modbus {self.host}:{self.port}: {what}: bad MBAP length "
                                        f"{length}", "garbage")
                body = client.recv(length - 1)
            except ConnectionException as exc:
                raise DeviceUnavailable(f"modbus {self.host}:{self.port}: {what}: {exc}") from exc
            except OSError as exc:
                raise DeviceUnavailable(f"modbus {self.host}:{self.port}: {what}: {exc}") from exc
            if len(body) < length - 1:
                raise DeviceTimeout(f"modbus {self.host}:{self.port}: {what}: answer cut short")
            if body[0] & 0x80:
                raise ProtocolError(f"modbus {self.host}:{self.port}: {what}: exception response "
                                    f"(code {body[1] if len(body) > 1 else '?'})", "exception")

    def close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            try:
                client.close()
            except Exception:  # noqa: BLE001 (closing a connection that may be gone)
                pass


__all__ = ["ModbusBackend", "register_runs"]
