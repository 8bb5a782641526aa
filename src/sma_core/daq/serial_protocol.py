"""The SMA-DAQ serial line protocol, version 1: frames, checksum, parsing.

Specified in ``docs/serial-protocol.md``; this module is its reference
implementation, used by the serial back-end (host side) and by the
hardware-in-the-loop bench (device side). Every frame is one ASCII line::

    TYPE,field,field,...*CCCC\\n

``CCCC`` is the CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection,
xorout 0) of every byte before ``*``, as four upper-case hex digits. A ``\\r``
before the ``\\n`` is tolerated. A line longer than :data:`MAX_LINE` bytes, a
missing or malformed checksum, or a field that is not printable ASCII is
garbage; a well-formed line whose checksum does not match is a checksum error.
"""

from __future__ import annotations

import binascii
import dataclasses
import re

VERSION = 1
MAX_LINE = 200
_BODY = re.compile(rb"^[A-Z]{1,8}(?:,[A-Za-z0-9_.:+\-]*)*$")
_HEX4 = re.compile(rb"^[0-9A-F]{4}$")

#: Status bits of a sample frame.
STATUS_WATCHDOG = 1     # outputs held safe: no valid command frame within the watchdog time
STATUS_SAFE = 2         # outputs in the safe state (SAFE/STOP/watchdog/boot)
STATUS_BAD_COMMAND = 4  # a command frame with a bad checksum or syntax arrived since the last sample
STATUS_ADC_FAULT = 8    # the device's converter reported an error
STATUS_OVERRUN = 16     # the device missed its sample deadline (a sequence gap follows)
STATUS_TRIP = 32        # outputs held safe by the device's own input trip (TRIP frame)
STATUS_NAMES = {STATUS_WATCHDOG: "watchdog", STATUS_SAFE: "safe", STATUS_BAD_COMMAND: "bad_command",
                STATUS_ADC_FAULT: "adc_fault", STATUS_OVERRUN: "overrun", STATUS_TRIP: "trip"}


class FrameError(ValueError):
    """A line that is not a valid frame; ``kind`` is ``"checksum"`` or ``"garbage"``."""

    def __init__(self, message: str, kind: str):
        super().__init__(message)
        self.kind = kind


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789": 0x29B1)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode(kind: str, *fields) -> bytes:
    """One frame: ``kind,f1,f2,...*CRC\\n`` (fields are str() of each item)."""
    body = ",".join([kind, *(str(f) for f in fields)]).encode("ascii")
    return body + b"*%04X\n" % crc16(body)


@dataclasses.dataclass(frozen=True)
class Frame:
    kind: str
    fields: tuple[str, ...]


def decode(line: bytes) -> Frame:
    """Parse one line (with or without its newline); raises :class:`FrameError`."""
    if len(line) > MAX_LINE:
        raise FrameError(f"line of {len(line)} bytes is longer than {MAX_LINE}", "garbage")
    line = line.rstrip(b"\n").rstrip(b"\r")
    star = line.rfind(b"*")
    if star < 0:
        raise FrameError(f"no checksum in {line[:40]!r}", "garbage")
    body, crc = line[:star], line[star + 1:]
    if not _HEX4.match(crc):
        raise FrameError(f"malformed checksum {crc[:8]!r}", "garbage")
    if not _BODY.match(body):
        raise FrameError(f"not a frame: {line[:40]!r}", "garbage")
    parts = body.split(b",")
    if int(crc, 16) != crc16(body):
        raise FrameError(f"checksum {crc.decode()} does not match {crc16(body):04X} "
                         f"in {line[:40]!r}", "checksum")
    return Frame(parts[0].decode(), tuple(p.decode() for p in parts[1:]))


def integer(text: str, what: str) -> int:
    """A decimal integer field; a malformed one is garbage."""
    try:
        return int(text, 10)
    except ValueError:
        raise FrameError(f"{what} {text!r} is not a decimal integer", "garbage") from None


@dataclasses.dataclass(frozen=True)
class Hello:
    """The device's answer to ``HELLO``: protocol version, identity and its fields."""

    version: int
    device: str
    firmware: str
    max_rate: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def encode(self) -> bytes:
        return encode("HELLO", self.version, self.device, self.firmware, f"{self.max_rate:g}",
                      ":".join(self.inputs), ":".join(self.outputs))

    @classmethod
    def parse(cls, frame: Frame) -> Hello:
        if frame.kind != "HELLO" or len(frame.fields) < 1:
            raise FrameError(f"expected a HELLO frame, got {frame.kind}", "garbage")
        version = integer(frame.fields[0], "HELLO version")
        if version != VERSION:
            # Other fields of another version need not parse: report the version alone.
            return cls(version, "", "", 0.0, (), ())
        if len(frame.fields) != 6:
            raise FrameError(f"HELLO of version 1 has 6 fields, got {len(frame.fields)}", "garbage")
        try:
            rate = float(frame.fields[3])
        except ValueError:
            raise FrameError(f"HELLO max rate {frame.fields[3]!r} is not a number", "garbage") from None
        inputs = tuple(f for f in frame.fields[4].split(":") if f)
        outputs = tuple(f for f in frame.fields[5].split(":") if f)
        return cls(version, frame.fields[1], frame.fields[2], rate, inputs, outputs)


@dataclasses.dataclass(frozen=True)
class SampleFrame:
    """``S,seq,t_us,<inputs...>,<outputs...>,cseq,status``: one sample and the outputs applied."""

    seq: int
    t_us: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    cseq: int
    status: int

    def encode(self) -> bytes:
        return encode("S", self.seq, self.t_us, *self.inputs, *self.outputs, self.cseq, self.status)

    @classmethod
    def parse(cls, frame: Frame, n_inputs: int, n_outputs: int) -> SampleFrame:
        n = 2 + n_inputs + n_outputs + 2
        if frame.kind != "S":
            raise FrameError(f"expected a sample frame, got {frame.kind}", "garbage")
        if len(frame.fields) != n:
            raise FrameError(f"sample frame has {len(frame.fields)} fields, expected {n} "
                             f"(seq, t_us, {n_inputs} inputs, {n_outputs} outputs, cseq, status)",
                             "garbage")
        v = [integer(f, "sample field") for f in frame.fields]
        return cls(v[0], v[1], tuple(v[2:2 + n_inputs]), tuple(v[2 + n_inputs:n - 2]),
                   v[n - 2], v[n - 1])


def command(cseq: int, outputs) -> bytes:
    """``C,cseq,<outputs...>``: set the outputs (raw codes, in the HELLO output order)."""
    return encode("C", cseq % (1 << 32), *(int(o) for o in outputs))


def trip(field: str, trip_code: int, rearm_code: int) -> bytes:
    """``TRIP,field,trip,rearm``: the device cuts every output while ``field`` is past ``trip``
    (latched until every tripped input is back at ``rearm``); ``sma_core.daq.trip``."""
    return encode("TRIP", field, int(trip_code), int(rearm_code))


def status_text(status: int) -> str:
    """Names of the status bits set (``"ok"`` for 0)."""
    names = [name for bit, name in STATUS_NAMES.items() if status & bit]
    unknown = status & ~sum(STATUS_NAMES)
    if unknown:
        names.append(f"0x{unknown:x}")
    return "|".join(names) or "ok"


__all__ = ["FrameError", "Frame", "Hello", "MAX_LINE", "SampleFrame", "VERSION", "command",
           "crc16", "decode", "encode", "integer", "status_text", "trip"]
