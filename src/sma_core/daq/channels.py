"""Channel map and calibration of a DAQ device, read from and written to YAML.

A channel map says, for one device, which register (Modbus) or frame field
(serial) carries which signal, how its raw code becomes an SI value, and how a
commanded SI value becomes an output code::

    version: 1
    device:                       # which back-end, and how to reach it
      backend: modbus             # modbus | serial
      host: 192.168.1.10
      ...
    inputs:                       # signal -> source and calibration
      theta:
        register: 0               # Modbus holding register 0 (ADAM 40001)
        type: uint16
        calibration: {gain: 9.5874e-05, offset: -3.1416}   # SI = gain * raw + offset
        limits: [-1.6, 1.6]       # SI; a reading outside is a sensor fault
        stuck_after: 250          # identical raw codes this many samples in a row: fault
      temperature_a:
        register: 2
        calibration:
          table: [[0, -20.0], [32768, 80.0], [65535, 180.0]]   # piecewise linear raw -> SI
        trip_register: 40         # optional: the device's own over-temperature trip
                                  # (trip code at 40, rearm code at 41; sma_core.daq.trip)
    outputs:
      current_a: {register: 10, calibration: {gain: 2.4414e-4, offset: 0.0}, limits: [0.0, 0.8]}
      current_b: {register: 11, ...}
      enable: {coil: 16}          # driver enable; off in the safe state

Signals (SI units, temperatures degC):

* inputs: ``theta`` (rad, required), ``torque`` (N*m), ``temperature_a`` and
  ``temperature_b`` (degC, required: the over-temperature cut-off needs them),
  ``current_a``, ``current_b`` (A, a current-sense input if the bench has one).
* outputs, one of two drive forms:
  ``current_a`` + ``current_b`` (two analog outputs, one per wire's current
  source; 0 A is off), optionally with ``enable``; or ``u`` (one analog output
  to a differential current driver, i = i_bias +- i_gain u) with ``enable``
  required, since u = 0 still drives i_bias through both wires and only the
  enable line can cut both currents.

Calibrations map raw -> SI: ``{gain, offset}`` (SI = gain * raw + offset, eq.
"linear") or ``{table: [[raw, SI], ...]}`` (piecewise linear, raw strictly
increasing, SI strictly monotonic, a raw code outside the table is a sensor
fault: an open thermocouple reads full scale). Outputs use the inverse: raw =
round((SI - offset) / gain), clipped to ``raw_range``. An optional ``fit`` entry
records how a calibration was obtained (``sma-calibrate`` writes it); it is
kept and not used.

Errors are :class:`ChannelMapError` naming the file, line and key path, e.g.
``rig/bench.yaml:14: inputs.theta.calibration.gain: must be a non-zero finite
number, got 'abc'``. :func:`dump_channel_map` writes atomically (temp file,
then rename).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..files import atomic_file

FORMAT_VERSION = 1
BACKENDS = ("modbus", "serial")
INPUT_SIGNALS = ("theta", "torque", "temperature_a", "temperature_b", "current_a", "current_b")
REQUIRED_INPUTS = ("theta", "temperature_a", "temperature_b")
OUTPUT_SIGNALS = ("current_a", "current_b", "u", "enable")
UNITS = {"theta": "rad", "torque": "N*m", "temperature_a": "degC", "temperature_b": "degC",
         "current_a": "A", "current_b": "A", "u": "-", "enable": "-"}
RAW_TYPES = {"uint16": (0, 65535), "int16": (-32768, 32767)}


def register_code(value: int, raw_type: str | None) -> int:
    """The raw code a 16-bit Modbus register holds (two's complement for ``int16``)."""
    return value - 65536 if raw_type == "int16" and value >= 32768 else value

CLOCKS = ("device", "host_monotonic", "none")

# Defaults of the device section, per back-end (key: (default, kind, doc)).
_DEVICE_KEYS: dict[str, dict[str, tuple[Any, str, str]]] = {
    "modbus": {
        "host": ("127.0.0.1", "str", "IP address or host name of the module"),
        "port": (502, "port", "TCP port"),
        "unit_id": (1, "unit", "Modbus unit (slave) id"),
        "timeout": (0.05, "seconds", "per-request timeout, s"),
        "table": ("holding", "table", "register table of the inputs: holding (FC3) or input (FC4)"),
        "identity": (None, "identity", "{register: N, expect: value}: checked at open"),
        "sequence_register": (None, "address", "device sample counter (uint16), if the device has one"),
        "timestamp_register": (None, "address", "device clock, 2 registers big-endian uint32 us"),
        "clock": ("device", "clock", "device | host_monotonic (bench on this host)"),
        "watchdog_register": (None, "address", "device host-watchdog timeout register (ms), if any"),
        "watchdog": (0.1, "seconds", "device watchdog timeout written there, s"),
        "merge_gap": (0, "gap", "read across holes of up to this many registers in one request"),
    },
    "serial": {
        "port": (None, "str", "serial device path, e.g. /dev/ttyACM0 (required)"),
        "baudrate": (921600, "baud", "line speed; ignored by USB CDC devices"),
        "timeout": (0.05, "seconds", "no sample within this: device timeout, s"),
        "watchdog": (0.1, "seconds", "device watchdog: outputs safe without a command frame, s"),
        "clock": ("device", "clock", "device | host_monotonic (bench on this host)"),
    },
}


class ChannelMapError(ValueError):
    """A channel map is wrong; the message names the file, line and key path."""


# ---------------------------------------------------------------------------
# YAML with line numbers

class _Located(dict):
    """A mapping from YAML that remembers the line of each key (1-based)."""

    lines: dict[str, int]
    line: int


class _LineLoader(yaml.SafeLoader):
    pass


def _construct_mapping(loader, node, deep=False):
    mapping = _Located()
    mapping.lines = {}
    mapping.line = node.start_mark.line + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, (str, int, float, bool)) or key is None:
            raise ChannelMapError(f"line {key_node.start_mark.line + 1}: a key must be a name, "
                                  f"got {key!r}")
        if key in mapping:
            raise ChannelMapError(f"line {key_node.start_mark.line + 1}: key {key!r} appears twice")
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.lines[key] = key_node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class _Where:
    """Position in the document: file, key path and line, for error messages."""

    def __init__(self, source: str, path: str = "", line: int | None = None):
        self.source, self.path, self.line = source, path, line

    def child(self, mapping, key) -> _Where:
        line = getattr(mapping, "lines", {}).get(key, self.line)
        path = f"{self.path}.{key}" if self.path else str(key)
        return _Where(self.source, path, line)

    def error(self, text: str) -> ChannelMapError:
        at = f"{self.source}:{self.line}" if self.line else self.source
        return ChannelMapError(f"{at}: {self.path}: {text}" if self.path else f"{at}: {text}")


def _mapping(value, where: _Where, allowed: tuple[str, ...] | None = None) -> Mapping:
    if not isinstance(value, Mapping):
        raise where.error(f"must be a mapping, got {type(value).__name__} {value!r}")
    if allowed is not None:
        unknown = [k for k in value if k not in allowed]
        if unknown:
            w = where.child(value, unknown[0])
            raise w.error(f"unknown key {unknown[0]!r}; allowed: {', '.join(allowed)}")
    return value


def _number(value, where: _Where, *, nonzero=False, positive=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise where.error(f"must be a finite number, got {value!r}")
    if nonzero and value == 0:
        raise where.error("must be a non-zero finite number, got 0")
    if positive and value <= 0:
        raise where.error(f"must be a positive number, got {value!r}")
    return float(value)


def _integer(value, where: _Where, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise where.error(f"must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise where.error(f"must be an integer in [{lo}, {hi}], got {value}")
    return int(value)


def _pair(value, where: _Where, *, increasing=True) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise where.error(f"must be a list [low, high], got {value!r}")
    lo = _number(value[0], where)
    hi = _number(value[1], where)
    if increasing and not lo < hi:
        raise where.error(f"low must be below high, got [{lo}, {hi}]")
    return lo, hi


# ---------------------------------------------------------------------------
# Calibrations

@dataclasses.dataclass(frozen=True)
class Linear:
    """SI = gain * raw + offset."""

    gain: float
    offset: float
    fit: Mapping | None = None

    def to_si(self, raw):
        """SI value(s) of raw code(s)."""
        return self.gain * np.asarray(raw, dtype=float) + self.offset

    def to_raw(self, si):
        """Raw code(s) (float, not rounded) that read as ``si``."""
        return (np.asarray(si, dtype=float) - self.offset) / self.gain

    def si_of(self, raw: float) -> float:
        """Scalar :meth:`to_si` (plain floats: the per-sample path)."""
        return self.gain * raw + self.offset

    def raw_of(self, si: float) -> float:
        """Scalar :meth:`to_raw`."""
        return (si - self.offset) / self.gain

    def raw_span(self) -> tuple[float, float] | None:
        """The raw range the calibration is defined on (None: everywhere)."""
        return None

    def to_yaml(self) -> dict:
        out = {"gain": self.gain, "offset": self.offset}
        if self.fit:
            out["fit"] = dict(self.fit)
        return out


@dataclasses.dataclass(frozen=True)
class Table:
    """Piecewise linear raw -> SI through points (raw strictly increasing, SI strictly monotonic)."""

    raw: tuple[float, ...]
    si: tuple[float, ...]
    fit: Mapping | None = None

    def to_si(self, raw):
        """SI value(s); raw outside the table gives NaN (the caller reports a fault)."""
        r = np.asarray(raw, dtype=float)
        out = np.interp(r, self.raw, self.si)
        return np.where((r < self.raw[0]) | (r > self.raw[-1]), np.nan, out)

    def to_raw(self, si):
        """Raw code(s) (float) that read as ``si``; outside the table's SI range: NaN."""
        s = np.asarray(si, dtype=float)
        xs, ys = np.asarray(self.si), np.asarray(self.raw)
        if xs[0] > xs[-1]:
            xs, ys = xs[::-1], ys[::-1]
        out = np.interp(s, xs, ys)
        return np.where((s < xs[0]) | (s > xs[-1]), np.nan, out)

    def si_of(self, raw: float) -> float:
        """Scalar :meth:`to_si` (NaN outside the table)."""
        r = self.raw
        if not r[0] <= raw <= r[-1]:
            return math.nan
        k = min(max(bisect.bisect_right(r, raw) - 1, 0), len(r) - 2)
        return self.si[k] + (self.si[k + 1] - self.si[k]) * (raw - r[k]) / (r[k + 1] - r[k])

    def raw_of(self, si: float) -> float:
        """Scalar :meth:`to_raw`."""
        return float(self.to_raw(si))

    def raw_span(self) -> tuple[float, float]:
        return self.raw[0], self.raw[-1]

    def to_yaml(self) -> dict:
        out: dict = {"table": [[_plain(r), s] for r, s in zip(self.raw, self.si)]}
        if self.fit:
            out["fit"] = dict(self.fit)
        return out


def _plain(x: float):
    return int(x) if float(x).is_integer() else float(x)


def _calibration(value, where: _Where):
    m = _mapping(value, where, ("gain", "offset", "table", "fit"))
    fit = m.get("fit")
    if fit is not None:
        _mapping(fit, where.child(m, "fit"))
    if "table" in m:
        if "gain" in m or "offset" in m:
            raise where.error("give either gain/offset or table, not both")
        w = where.child(m, "table")
        rows = m["table"]
        if not isinstance(rows, list) or len(rows) < 2:
            raise w.error(f"must be a list of at least two [raw, SI] points, got {rows!r}")
        raw, si = [], []
        for k, row in enumerate(rows):
            wk = _Where(w.source, f"{w.path}[{k}]", w.line)
            if not isinstance(row, (list, tuple)) or len(row) != 2:
                raise wk.error(f"must be a [raw, SI] pair, got {row!r}")
            raw.append(_number(row[0], wk))
            si.append(_number(row[1], wk))
        dr, ds = np.diff(raw), np.diff(si)
        if not np.all(dr > 0):
            k = int(np.flatnonzero(dr <= 0)[0]) + 1
            raise w.error(f"raw codes must strictly increase; point {k} ({raw[k]}) "
                          f"is not above point {k - 1} ({raw[k - 1]})")
        if not (np.all(ds > 0) or np.all(ds < 0)):
            raise w.error("SI values must be strictly monotonic (a table must be invertible)")
        return Table(tuple(raw), tuple(si), fit)
    if "gain" not in m:
        raise where.error("needs gain and offset (SI = gain * raw + offset) or a table")
    gain = _number(m["gain"], where.child(m, "gain"), nonzero=True)
    offset = _number(m.get("offset", 0.0), where.child(m, "offset"))
    return Linear(gain, offset, fit)


# ---------------------------------------------------------------------------
# Channels

@dataclasses.dataclass(frozen=True)
class InputChannel:
    """One analog input: where it is, how raw becomes SI, and when a reading is a fault."""

    name: str
    address: int | str              # register number (modbus) or field name (serial)
    calibration: Linear | Table
    raw_type: str | None = None     # modbus: uint16 | int16
    limits: tuple[float, float] | None = None
    stuck_after: int = 0
    status_register: int | None = None
    description: str = ""
    trip_register: int | None = None  # modbus: the device's trip code here, its rearm code next

    def to_si(self, raw: float) -> float:
        """SI value of one raw code (NaN outside a table)."""
        return self.calibration.si_of(raw)

    def fault(self, raw: float, value: float) -> str | None:
        """Why a reading is not to be trusted, or None."""
        if not math.isfinite(value):
            span = self.calibration.raw_span()
            return f"{self.name}: raw code {raw:g} is outside the calibration table {span}"
        if self.limits is not None and not self.limits[0] <= value <= self.limits[1]:
            return (f"{self.name} = {value:.6g} {UNITS[self.name]} is outside its limits "
                    f"[{self.limits[0]:g}, {self.limits[1]:g}]")
        return None


@dataclasses.dataclass(frozen=True)
class OutputChannel:
    """One analog output: SI command -> raw code, clipped to limits and to the raw range."""

    name: str
    address: int | str
    calibration: Linear | Table
    raw_range: tuple[int, int]
    raw_type: str | None = None
    limits: tuple[float, float] | None = None
    safe_raw: int | None = None
    description: str = ""

    def to_raw(self, si: float) -> int:
        """Raw code for an SI command, after clipping to ``limits`` and ``raw_range``."""
        if not math.isfinite(si):
            raise ValueError(f"{self.name}: command {si!r} is not a finite number")
        if self.limits is not None:
            si = min(max(si, self.limits[0]), self.limits[1])
        raw = self.calibration.raw_of(si)
        if not math.isfinite(raw):
            raise ValueError(f"{self.name}: {si!r} {UNITS[self.name]} is outside the output table")
        return int(min(max(round(raw), self.raw_range[0]), self.raw_range[1]))

    def to_si(self, raw: int) -> float:
        """The SI value a raw code commands."""
        return self.calibration.si_of(raw)

    def safe_code(self) -> int:
        """The code of the safe state: ``safe_raw``, else the code of 0 (A or u)."""
        return self.safe_raw if self.safe_raw is not None else self.to_raw(0.0)


@dataclasses.dataclass(frozen=True)
class EnableOutput:
    """A digital output enabling the current driver (off = both currents cut)."""

    address: int | str
    active_high: bool = True
    description: str = ""

    def code(self, enabled: bool) -> int:
        return int(enabled == self.active_high)


@dataclasses.dataclass(frozen=True)
class ChannelMap:
    """A device's channel map: back-end settings, inputs and outputs (see the module docstring)."""

    backend: str
    device: Mapping[str, Any]
    inputs: Mapping[str, InputChannel]
    outputs: Mapping[str, OutputChannel]
    enable: EnableOutput | None
    source: str = "<mapping>"

    @property
    def drive(self) -> str:
        """``"currents"`` (two current outputs) or ``"differential"`` (one u output)."""
        return "differential" if "u" in self.outputs else "currents"

    def with_calibration(self, channel: str, calibration) -> ChannelMap:
        """A copy with one channel's calibration replaced."""
        if channel in self.inputs:
            inputs = dict(self.inputs)
            inputs[channel] = dataclasses.replace(inputs[channel], calibration=calibration)
            return dataclasses.replace(self, inputs=inputs)
        if channel in self.outputs:
            outputs = dict(self.outputs)
            outputs[channel] = dataclasses.replace(outputs[channel], calibration=calibration)
            return dataclasses.replace(self, outputs=outputs)
        raise ChannelMapError(f"{self.source}: no channel {channel!r}; channels: "
                              f"{', '.join([*self.inputs, *self.outputs])}")

    def to_yaml(self) -> dict:
        """The map as plain data, in the file's layout."""
        addr_key = "register" if self.backend == "modbus" else "field"
        inputs = {}
        for name, ch in self.inputs.items():
            d: dict = {addr_key: ch.address}
            if ch.raw_type:
                d["type"] = ch.raw_type
            d["calibration"] = ch.calibration.to_yaml()
            if ch.limits:
                d["limits"] = list(ch.limits)
            if ch.stuck_after:
                d["stuck_after"] = ch.stuck_after
            if ch.status_register is not None:
                d["status_register"] = ch.status_register
            if ch.trip_register is not None:
                d["trip_register"] = ch.trip_register
            if ch.description:
                d["description"] = ch.description
            inputs[name] = d
        outputs: dict = {}
        for name, ch in self.outputs.items():
            d = {addr_key: ch.address}
            if ch.raw_type:
                d["type"] = ch.raw_type
            d["calibration"] = ch.calibration.to_yaml()
            d["raw_range"] = list(ch.raw_range)
            if ch.limits:
                d["limits"] = list(ch.limits)
            if ch.safe_raw is not None:
                d["safe_raw"] = ch.safe_raw
            if ch.description:
                d["description"] = ch.description
            outputs[name] = d
        if self.enable is not None:
            d = {("coil" if self.backend == "modbus" else "field"): self.enable.address}
            if not self.enable.active_high:
                d["active_high"] = False
            if self.enable.description:
                d["description"] = self.enable.description
            outputs["enable"] = d
        return {"version": FORMAT_VERSION, "device": {"backend": self.backend, **self.device},
                "inputs": inputs, "outputs": outputs}


def _device(value, where: _Where) -> tuple[str, dict]:
    m = _mapping(value, where)
    if "backend" not in m:
        raise where.error(f"needs 'backend' ({' | '.join(BACKENDS)})")
    backend = m["backend"]
    if backend not in BACKENDS:
        raise where.child(m, "backend").error(f"must be one of {', '.join(BACKENDS)}, got {backend!r}")
    keys = _DEVICE_KEYS[backend]
    _mapping(m, where, ("backend", *keys))
    out: dict[str, Any] = {}
    for key, (default, kind, _doc) in keys.items():
        w = where.child(m, key)
        v = m.get(key, default)
        if v is None:
            out[key] = None
            continue
        if kind == "str":
            if not isinstance(v, str) or not v:
                raise w.error(f"must be a non-empty string, got {v!r}")
        elif kind == "port":
            v = _integer(v, w, 1, 65535)
        elif kind == "unit":
            v = _integer(v, w, 0, 255)
        elif kind == "baud":
            v = _integer(v, w, 300, 100_000_000)
        elif kind == "seconds":
            v = _number(v, w, positive=True)
        elif kind == "gap":
            v = _integer(v, w, 0, 124)
        elif kind == "address":
            v = _integer(v, w, 0, 65535)
        elif kind == "table":
            if v not in ("holding", "input"):
                raise w.error(f"must be 'holding' or 'input', got {v!r}")
        elif kind == "clock":
            if v not in CLOCKS:
                raise w.error(f"must be one of {', '.join(CLOCKS)}, got {v!r}")
        elif kind == "identity":
            im = _mapping(v, w, ("register", "expect"))
            for k in ("register", "expect"):
                if k not in im:
                    raise w.error(f"needs '{k}'")
            v = {"register": _integer(im["register"], w.child(im, "register"), 0, 65535),
                 "expect": _integer(im["expect"], w.child(im, "expect"), 0, 65535)}
        out[key] = v
    if backend == "serial" and out["port"] is None:
        raise where.error("a serial device needs 'port' (e.g. /dev/ttyACM0)")
    return backend, out


def _address(m, where: _Where, backend: str, name: str, *, coil=False) -> int | str:
    key = ("coil" if coil else "register") if backend == "modbus" else "field"
    if key not in m:
        raise where.error(f"needs '{key}' (which {'coil' if coil else 'register' if backend == 'modbus' else 'frame field'} "
                          f"carries {name})")
    w = where.child(m, key)
    if backend == "modbus":
        return _integer(m[key], w, 0, 65535)
    v = m[key]
    if not isinstance(v, str) or not v or any(c in v for c in ",*: \t\r\n"):
        raise w.error(f"must be a frame field name (no spaces, ',', ':' or '*'), got {v!r}")
    return v


def _raw_type(m, where: _Where, backend: str) -> str | None:
    if backend != "modbus":
        if "type" in m:
            raise where.child(m, "type").error("only Modbus registers have a type")
        return None
    t = m.get("type", "uint16")
    if t not in RAW_TYPES:
        raise where.child(m, "type").error(f"must be one of {', '.join(RAW_TYPES)}, got {t!r}")
    return t


def _description(m, where: _Where) -> str:
    d = m.get("description", "")
    if not isinstance(d, str):
        raise where.child(m, "description").error(f"must be text, got {d!r}")
    return d


def _input(name, value, where: _Where, backend: str) -> InputChannel:
    addr_key = "register" if backend == "modbus" else "field"
    m = _mapping(value, where, (addr_key, "type", "calibration", "limits", "stuck_after",
                                "status_register", "trip_register", "description"))
    address = _address(m, where, backend, name)
    raw_type = _raw_type(m, where, backend)
    if "calibration" not in m:
        raise where.error("needs 'calibration' ({gain, offset} or {table})")
    cal = _calibration(m["calibration"], where.child(m, "calibration"))
    limits = _pair(m["limits"], where.child(m, "limits")) if "limits" in m else None
    stuck = _integer(m.get("stuck_after", 0), where.child(m, "stuck_after"), 0, 10_000_000)
    status = None
    if "status_register" in m:
        if backend != "modbus":
            raise where.child(m, "status_register").error("only Modbus inputs have a status register")
        status = _integer(m["status_register"], where.child(m, "status_register"), 0, 65535)
    trip = None
    if "trip_register" in m:
        w = where.child(m, "trip_register")
        if backend != "modbus":
            raise w.error("only Modbus inputs name a trip register (a serial device takes the TRIP frame)")
        if name not in ("temperature_a", "temperature_b"):
            raise w.error(f"a trip register is for the wire temperatures, not {name}")
        trip = _integer(m["trip_register"], w, 0, 65534)
    return InputChannel(name, address, cal, raw_type, limits, stuck, status, _description(m, where),
                        trip)


def _output(name, value, where: _Where, backend: str) -> OutputChannel:
    addr_key = "register" if backend == "modbus" else "field"
    m = _mapping(value, where, (addr_key, "type", "calibration", "raw_range", "limits",
                                "safe_raw", "description"))
    address = _address(m, where, backend, name)
    raw_type = _raw_type(m, where, backend)
    if "calibration" not in m:
        raise where.error("needs 'calibration' ({gain, offset} or {table}: SI = gain * raw + offset)")
    cal = _calibration(m["calibration"], where.child(m, "calibration"))
    if "raw_range" in m:
        w = where.child(m, "raw_range")
        lo, hi = _pair(m["raw_range"], w)
        if not (float(lo).is_integer() and float(hi).is_integer()):
            raise w.error(f"must be integer codes, got [{lo}, {hi}]")
        raw_range = (int(lo), int(hi))
        if raw_type:
            tlo, thi = RAW_TYPES[raw_type]
            if raw_range[0] < tlo or raw_range[1] > thi:
                raise w.error(f"[{raw_range[0]}, {raw_range[1]}] does not fit a {raw_type} register")
    elif raw_type:
        raw_range = RAW_TYPES[raw_type]
    else:
        raise where.error("needs 'raw_range' [min, max] (the output's code range)")
    limits = _pair(m["limits"], where.child(m, "limits")) if "limits" in m else None
    safe_raw = None
    if "safe_raw" in m:
        safe_raw = _integer(m["safe_raw"], where.child(m, "safe_raw"), raw_range[0], raw_range[1])
    ch = OutputChannel(name, address, cal, raw_range, raw_type, limits, safe_raw,
                       _description(m, where))
    try:
        ch.safe_code()
    except ValueError as exc:
        raise where.error(f"has no code for the safe value 0 {UNITS[name]} ({exc}); give safe_raw")
    if name in ("current_a", "current_b") and safe_raw is None and abs(ch.to_si(ch.safe_code())) > 1e-3:
        raise where.error(f"the code nearest 0 A ({ch.safe_code()}) commands "
                          f"{ch.to_si(ch.safe_code()):.4g} A: the safe state would not be off; "
                          "fix the calibration or give safe_raw")
    return ch


def channel_map_from_mapping(data, source: str = "<mapping>") -> ChannelMap:
    """Build and check a :class:`ChannelMap` from parsed YAML (see the module docstring)."""
    top = _Where(source, "", getattr(data, "line", None))
    m = _mapping(data, top, ("version", "device", "inputs", "outputs"))
    version = m.get("version")
    if version != FORMAT_VERSION:
        raise top.child(m, "version").error(
            f"must be {FORMAT_VERSION} (the channel-map format this suite reads), got {version!r}")
    for key in ("device", "inputs", "outputs"):
        if key not in m:
            raise top.error(f"needs a '{key}' section")
    backend, device = _device(m["device"], top.child(m, "device"))

    wi = top.child(m, "inputs")
    im = _mapping(m["inputs"], wi, INPUT_SIGNALS)
    missing = [s for s in REQUIRED_INPUTS if s not in im]
    if missing:
        raise wi.error(f"needs {', '.join(missing)} (required inputs: {', '.join(REQUIRED_INPUTS)})")
    inputs = {name: _input(name, im[name], wi.child(im, name), backend) for name in im}

    wo = top.child(m, "outputs")
    om = _mapping(m["outputs"], wo, OUTPUT_SIGNALS)
    has_currents = "current_a" in om or "current_b" in om
    if "u" in om and has_currents:
        raise wo.error("give either u (differential driver) or current_a and current_b, not both")
    if "u" in om:
        if "enable" not in om:
            raise wo.error("a differential output u needs an 'enable' output: u = 0 still drives "
                           "i_bias through both wires, only the enable line cuts both currents")
    elif not ("current_a" in om and "current_b" in om):
        raise wo.error("needs current_a and current_b (two current outputs) or u with enable")
    outputs = {name: _output(name, om[name], wo.child(om, name), backend)
               for name in om if name != "enable"}
    enable = None
    if "enable" in om:
        we = wo.child(om, "enable")
        em = _mapping(om["enable"], we, (("coil" if backend == "modbus" else "field"),
                                         "active_high", "description"))
        ah = em.get("active_high", True)
        if not isinstance(ah, bool):
            raise we.child(em, "active_high").error(f"must be true or false, got {ah!r}")
        enable = EnableOutput(_address(em, we, backend, "enable", coil=True), ah,
                              _description(em, we))

    # Two channels on one register/field would read one signal twice.
    seen: dict = {}
    for kind, chans in (("input", inputs), ("output", outputs)):
        for name, ch in chans.items():
            key = (kind, ch.address)
            if key in seen:
                raise top.error(f"{kind}s {seen[key]} and {name} both use "
                                f"{'register' if backend == 'modbus' else 'field'} {ch.address!r}")
            seen[key] = name
    if backend == "modbus":
        reserved = {device.get("sequence_register"): "device.sequence_register"}
        ts = device.get("timestamp_register")
        if ts is not None:
            reserved[ts] = reserved[ts + 1] = "device.timestamp_register"
        for name, ch in inputs.items():
            if ch.address in reserved and ch.address is not None:
                raise top.error(f"input {name} uses register {ch.address}, which is "
                                f"{reserved[ch.address]}")
    return ChannelMap(backend, device, inputs, outputs, enable, source)


def load_channel_map(path: str | os.PathLike) -> ChannelMap:
    """Load and check a channel-map YAML file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ChannelMapError(f"{path}: cannot read channel map: {exc.strerror}") from exc
    return parse_channel_map(text, path)


def parse_channel_map(text: str, path: str | os.PathLike) -> ChannelMap:
    """Check a channel map's YAML text; errors name ``path``, line and key."""
    try:
        data = yaml.load(text, Loader=_LineLoader)  # noqa: S506 (a SafeLoader subclass)
    except ChannelMapError as exc:
        raise ChannelMapError(f"{path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ChannelMapError(f"{path}: not valid YAML: {exc}") from exc
    if data is None:
        raise ChannelMapError(f"{path}: the file is empty")
    return channel_map_from_mapping(data, source=str(path))


def dump_channel_map(cmap: ChannelMap, path: str | os.PathLike, header: str = "") -> Path:
    """Write a channel map YAML atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    body = yaml.safe_dump(cmap.to_yaml(), sort_keys=False, default_flow_style=None, width=100)
    text = (header.rstrip() + "\n" if header else "") + body
    channel_map_from_mapping(yaml.load(body, Loader=_LineLoader), source=str(path))
    with atomic_file(path) as f:
        f.write(text)
    return path


def default_map_path(name: str) -> Path:
    """Path of a channel map shipped with the suite (``adam6024``, ``serial``, ``bench_modbus``, ...)."""
    p = Path(__file__).with_name("maps") / f"{name}.yaml"
    if not p.exists():
        known = sorted(q.stem for q in p.parent.glob("*.yaml"))
        raise ChannelMapError(f"no shipped channel map {name!r}; shipped: {', '.join(known)}")
    return p


__all__ = ["BACKENDS", "ChannelMap", "ChannelMapError", "EnableOutput", "FORMAT_VERSION",
           "INPUT_SIGNALS", "InputChannel", "Linear", "OUTPUT_SIGNALS", "OutputChannel",
           "REQUIRED_INPUTS", "Table", "UNITS", "channel_map_from_mapping", "default_map_path",
           "dump_channel_map", "load_channel_map"]
