"""Hardware-in-the-loop bench: the core model behind a real Modbus TCP server and a real pty.

The bench is the device side of both back-ends, so a DAQ driver is tested end
to end over the real protocols, with the model as the physics:

* :class:`BenchPlant`: ``sma_core.simulate.Stepper`` integrated in real time
  (advanced to ``time.monotonic()`` whenever it is sampled, and at least every
  5 ms by a background thread), the wire currents set by the output codes the
  host writes, the readings of ``sma_core.sensors.Sensors`` (noise, no
  quantisation) turned into raw codes by inverting the channel map's
  calibration (that is the quantisation). A device-side watchdog cuts both
  currents when no output write came for ``watchdog`` s, as an ADAM module's
  host-idle "safety value" or the serial firmware's watchdog do. An armed
  over-temperature trip (:class:`sma_core.daq.trip.TripLatch`, set by the host
  with the serial ``TRIP`` frame or the Modbus trip registers) cuts every output
  on the sample whose reading passes it, judged at every sample instant (every
  ``sample_period`` s) even while no sample is sent or polled.
* :class:`ModbusBench`: a pymodbus TCP server on 127.0.0.1 laid out as the
  channel map says (inputs, their status registers, outputs, enable coil,
  identity, sequence/timestamp/watchdog registers).
* :class:`SerialBench`: an SMA-DAQ protocol v1 device on a pseudo-terminal; the
  host opens ``path`` (a symlink to the current slave, as udev's
  ``/dev/serial/by-id`` names are), so a re-plugged device is found again.

Fault injection (for tests; each method says what the host sees):
``stop()``/``start()`` the server, ``close_pty()``/``open_pty()``,
``garbage(n)``, ``bad_checksum(n)``, ``stuck(signal)``, ``freeze()``,
``exceptions(n)`` (Modbus exception responses), ``delay(seconds, n)``,
``silence(seconds)``. Traffic is on loopback only: the server binds 127.0.0.1.

As a process (``sma-hil-bench``), controlled by JSON lines on stdin, answering
on stdout; the first line it prints is ``{"event": "ready", ...}`` with the
Modbus port and the serial path::

    sma-hil-bench --modbus-map bench_modbus --serial-map bench_serial --rig rig.yaml
    {"cmd": "fault", "backend": "serial", "fault": "garbage", "n": 5}
    {"cmd": "state"}
    {"cmd": "reset_peak"}      # start the hottest-wire record (state's "peak") anew
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import errno
import json
import math
import os
import random
import select
import sys
import tempfile
import threading
import time
import tty
from collections.abc import Mapping
from pathlib import Path

from ..model import Model
from ..rig import Rig, load_rig
from ..sensors import Sensors
from . import serial_protocol as sp
from .channels import RAW_TYPES, ChannelMap, register_code
from .trip import TripLatch

#: SCHED_FIFO priority of the bench's threads (0: normal), see :func:`realtime`.
REALTIME_PRIORITY = 0


def realtime(priority: int | None = None) -> None:
    """Put the calling thread at SCHED_FIFO ``priority`` (default :data:`REALTIME_PRIORITY`).

    The bench stands in for hardware that runs on its own: on a loaded host a
    starved bench thread would look like a silent device. Refused (no
    CAP_SYS_NICE): the thread runs at normal priority.
    """
    p = REALTIME_PRIORITY if priority is None else priority
    if p:
        with contextlib.suppress(OSError, AttributeError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(p)))


#: Sensors channel -> channel-map signal.
_SIGNAL = {"theta": "theta", "torque": "torque", "T_a": "temperature_a", "T_b": "temperature_b",
           "i_a": "current_a", "i_b": "current_b"}


class BenchPlant:
    """The model in real time, driven by output codes, read as raw codes (thread-safe)."""

    def __init__(self, cmap: ChannelMap, model: Model | None = None, *, seed: int | None = 0,
                 watchdog: float = 0.1, noise: bool = True, theta0: float = 0.0):
        from ..simulate import Stepper, steady_temperature
        self.cmap = cmap
        self.model = model if model is not None else Model()
        self.rig: Rig = self.model.rig_with_values()
        # As the simulated plant starts: wires at the steady state of the bias current (eq. 5).
        t_bias = float(steady_temperature(self.model, self.rig.i_bias))
        self.stepper = Stepper(self.model, theta0=theta0, T0=(t_bias, t_bias))
        self.sensors = Sensors(seed=seed, noise=noise, quantise=False,
                               load_cell="torque" in cmap.inputs)
        self.watchdog = float(watchdog)
        self._lock = threading.RLock()
        self.t = time.monotonic()
        #: The device's own over-temperature trip, judged every ``sample_period`` s.
        self.trip = TripLatch()
        self.trip_support = True
        self.sample_period = 0.002
        self._judged_t = self.t
        #: The hottest true wire temperatures since the start or reset_peak(), degC.
        self.peak: dict[str, float] = {}
        self.reset_peak()
        self.codes: dict[str, int] = dict(self._safe_codes())
        self.last_write = -math.inf
        self.watchdog_trips = 0
        self.tripped = True
        self.safe_log: collections.deque = collections.deque(maxlen=1000)
        self.commands = 0
        self.stuck_codes: dict[str, int] = {}
        self._reading_names = tuple(c for c, s in _SIGNAL.items() if s in cmap.inputs)
        self._raw_ranges = {name: self._raw_range(ch) for name, ch in cmap.inputs.items()}
        self._was_driving = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-plant", daemon=True)
        self._thread.start()

    def _safe_codes(self):
        codes = {name: ch.safe_code() for name, ch in self.cmap.outputs.items()}
        if self.cmap.enable is not None:
            codes["enable"] = self.cmap.enable.code(False)
        return codes

    def _raw_range(self, ch):
        if ch.raw_type:
            return RAW_TYPES[ch.raw_type]
        span = ch.calibration.raw_span()
        return (int(math.ceil(span[0])), int(math.floor(span[1]))) if span else (-2**31, 2**31 - 1)

    def _run(self):
        realtime()
        # Sampling advances the model too; this keeps it moving when nobody samples.
        while not self._stop.wait(0.005):
            self.advance()

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)

    # -------------------------------------------------------------- physics
    def currents(self) -> tuple[float, float]:
        """Wire currents (A) the outputs command now (0 when disabled or the watchdog tripped)."""
        if self.tripped or self.trip.latched:
            return 0.0, 0.0
        c, out = self.codes, self.cmap.outputs
        if self.cmap.enable is not None and c.get("enable") != self.cmap.enable.code(True):
            return 0.0, 0.0
        if "u" in out:
            return self.rig.current(out["u"].to_si(c["u"]))
        return max(0.0, out["current_a"].to_si(c["current_a"])), max(0.0, out["current_b"].to_si(c["current_b"]))

    def advance(self, now: float | None = None) -> None:
        """Integrate the model up to ``now`` (host monotonic s) with the currents applied."""
        with self._lock:
            now = time.monotonic() if now is None else now
            if not self.tripped and now - self.last_write > self.watchdog:
                self.tripped = True
                self.watchdog_trips += 1
                self._log_safe(now, "watchdog")
            # The firmware samples on its timer whether or not a frame goes out: the trip
            # is judged at every sample instant since the last one (noise-free readings).
            while self.trip.trips and self._judged_t + self.sample_period < now:
                t_k = self._judged_t + self.sample_period
                if t_k > self.t:
                    self._step(t_k)
                self._judge_trip(self._codes(self.stepper.observe(), self.trip.trips), t_k)
            if now > self.t:
                self._step(now)

    def _step(self, t: float) -> None:
        """Integrate to ``t`` at the present currents; keep the hottest wire temperatures
        (the currents are constant over a step, so a step's extreme is at one of its ends)."""
        self.stepper.advance(t - self.t, currents=self.currents())
        self.t = t
        obs = self.stepper.observe()
        for k in ("T_a", "T_b"):
            self.peak[k] = max(self.peak[k], obs[k])

    def reset_peak(self) -> None:
        """Start the hottest-temperature record anew (``state()["peak"]``)."""
        with self._lock:
            obs = self.stepper.observe()
            self.peak = {"T_a": obs["T_a"], "T_b": obs["T_b"]}

    def _judge_trip(self, codes: Mapping[str, int], now: float) -> None:
        self._judged_t = now
        if self.trip.trips:
            self.trip.judge(codes)
            self._log_safe(now, "trip")

    def set_trip(self, signal: str, trip: int, rearm: int) -> None:
        """Arm the trip of one input (raw codes; equal codes disarm it); ValueError if no such input."""
        if signal not in self.cmap.inputs:
            raise ValueError(f"no input {signal!r}; inputs: {', '.join(self.cmap.inputs)}")
        with self._lock:
            self.trip.set(signal, trip, rearm)
            self._judged_t = max(self._judged_t, self.t)

    def _codes(self, reading: Mapping[str, float], only=None) -> dict[str, int]:
        """Raw input codes of readings (by model signal), clipped to each input's raw range
        (``only``: just these inputs)."""
        codes = {}
        for c in self._reading_names:
            name = _SIGNAL[c]
            if only is not None and name not in only:
                continue
            raw = float(self.cmap.inputs[name].calibration.to_raw(reading[c]))
            lo, hi = self._raw_ranges[name]
            codes[name] = hi if not math.isfinite(raw) else int(min(max(round(raw), lo), hi))
        codes.update({k: v for k, v in self.stuck_codes.items() if only is None or k in only})
        return codes

    def in_force(self) -> dict[str, int]:
        """The output codes in force now (the safe codes while the watchdog or the trip holds)."""
        with self._lock:
            return dict(self._safe_codes()) if (self.tripped or self.trip.latched) else dict(self.codes)

    def _log_safe(self, now, why):
        """Record each change from driving a current to both currents off, and why."""
        driving = self.currents() != (0.0, 0.0)
        if self._was_driving and not driving:
            self.safe_log.append((now, why))
        self._was_driving = driving

    def write(self, codes: Mapping[str, int], now: float | None = None, reason: str = "command") -> None:
        """Output codes written by the host (a partial mapping updates those outputs)."""
        with self._lock:
            now = time.monotonic() if now is None else now
            self.advance(now)
            self.codes.update({k: int(v) for k, v in codes.items()})
            self.last_write = now
            self.tripped = False
            self.commands += 1
            self._log_safe(now, reason)

    def make_safe(self, now: float | None = None, reason: str = "host_safe") -> None:
        with self._lock:
            now = time.monotonic() if now is None else now
            self.advance(now)
            self.codes.update(self._safe_codes())
            self.last_write = now
            self.tripped = False
            self._log_safe(now, reason)

    def sample(self, now: float | None = None) -> tuple[float, dict[str, int], dict]:
        """(time, raw input codes, model observation) at ``now``."""
        with self._lock:
            now = time.monotonic() if now is None else now
            self.advance(now)
            obs = self.stepper.observe()
            codes = self._codes(self.sensors.read(obs, self._reading_names))
            # The trip judges the very codes this sample reports (as the host will).
            self._judge_trip(codes, now)
            return now, codes, obs

    def state(self) -> dict:
        with self._lock:
            ia, ib = self.currents()
            obs = self.stepper.observe()
            return {"t": self.t, "i_a": ia, "i_b": ib, "codes": dict(self.codes),
                    "tripped": self.tripped, "watchdog_trips": self.watchdog_trips,
                    "last_write": self.last_write, "commands": self.commands,
                    "trip": {k: list(v) for k, v in self.trip.trips.items()},
                    "trip_latched": self.trip.latched, "trip_events": self.trip.events,
                    "peak": dict(self.peak),
                    "theta": obs["theta"], "T_a": obs["T_a"], "T_b": obs["T_b"],
                    "safe_log": list(self.safe_log)}


# ---------------------------------------------------------------------------
# Modbus TCP

class ModbusBench:
    """A pymodbus TCP server on 127.0.0.1 serving :class:`BenchPlant` as the channel map lays it out."""

    def __init__(self, plant: BenchPlant, port: int = 0):
        from pymodbus.simulator import DataType, SimData, SimDevice
        self.plant = plant
        cmap = plant.cmap
        if cmap.backend != "modbus":
            raise ValueError("ModbusBench needs a modbus channel map")
        d = cmap.device
        self.unit = d["unit_id"]
        self.port = port or _free_port()
        self._faults = {"garbage": 0, "exceptions": 0, "delay": (0.0, 0), "frozen": False}
        self._seq = 0
        self._frozen_regs: dict[int, int] | None = None
        self._trip_regs: dict[str, list[int]] = {}
        self.requests = 0
        regs = 256
        for ch in [*cmap.inputs.values(), *cmap.outputs.values()]:
            regs = max(regs, ch.address + 2, (getattr(ch, "trip_register", None) or 0) + 2)
        for key in ("sequence_register", "timestamp_register", "watchdog_register"):
            if d.get(key) is not None:
                regs = max(regs, d[key] + 3)
        if d.get("identity"):
            regs = max(regs, d["identity"]["register"] + 2)
        coils = 32 if cmap.enable is None else max(32, (cmap.enable.address // 16 + 1) * 16)
        hr = [0] * regs
        if d.get("identity"):
            hr[d["identity"]["register"]] = d["identity"]["expect"]
        self._device = SimDevice(
            self.unit,
            simdata=([SimData(0, count=coils, values=False, datatype=DataType.BITS)],
                     [SimData(0, count=16, values=False, datatype=DataType.BITS)],
                     [SimData(0, values=hr, datatype=DataType.REGISTERS)],
                     [SimData(0, values=[0] * regs, datatype=DataType.REGISTERS)]),
            action=self._action)
        self._inputs_fc = 3 if d["table"] == "holding" else 4
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._thread: threading.Thread | None = None
        self.running = False
        self.start()

    # ------------------------------------------------------------ server
    def start(self) -> None:
        """Serve (again) on the same port."""
        if self.running:
            return
        ready = threading.Event()
        error: list = []

        def serve():
            realtime()

            async def main():
                from pymodbus.server import ModbusTcpServer
                self._loop = asyncio.get_running_loop()
                self._server = ModbusTcpServer(self._device, address=("127.0.0.1", self.port),
                                               trace_packet=self._trace_packet)
                try:
                    await self._server.serve_forever(background=True)
                except Exception as exc:  # noqa: BLE001 (reported to start())
                    error.append(exc)
                    ready.set()
                    return
                ready.set()
                await self._server.serving
            with contextlib.suppress(asyncio.CancelledError):
                asyncio.run(main())

        self._thread = threading.Thread(target=serve, name="bench-modbus", daemon=True)
        self._thread.start()
        if not ready.wait(5.0) or error:
            raise RuntimeError(f"bench Modbus server did not start on 127.0.0.1:{self.port}: "
                               f"{error[0] if error else 'timeout'}")
        self.running = True

    def stop(self) -> None:
        """Stop serving and drop connections: the host sees connection refused/reset."""
        if not self.running:
            return
        fut = asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop)
        with contextlib.suppress(Exception):
            fut.result(5.0)
        self._thread.join(timeout=5.0)
        self.running = False

    def close(self) -> None:
        self.stop()

    # ------------------------------------------------------------ faults
    def garbage(self, n: int = 1) -> None:
        """The next n responses are corrupted bytes (host: invalid frame / no valid answer)."""
        self._faults["garbage"] += int(n)

    def exceptions(self, n: int = 1) -> None:
        """The next n input reads answer with a 'device busy' exception."""
        self._faults["exceptions"] += int(n)

    def delay(self, seconds: float, n: int = 1) -> None:
        """The next n input reads answer after ``seconds`` (late or timed-out samples)."""
        self._faults["delay"] = (float(seconds), int(n))

    def stuck(self, signal: str, on: bool = True) -> None:
        """Hold one input's raw code at its present value (a stuck sensor)."""
        _stuck(self.plant, signal, on)

    def freeze(self, on: bool = True) -> None:
        """The whole device stops converting: every input register and the counter hold."""
        self._faults["frozen"] = bool(on)
        if not on:
            self._frozen_regs = None


    # ------------------------------------------------------------ data
    def _trace_packet(self, sending: bool, data: bytes) -> bytes:
        if sending and self._faults["garbage"] > 0:
            self._faults["garbage"] -= 1
            return bytes(random.getrandbits(8) for _ in range(len(data)))
        return data

    async def _action(self, fc, start, address, count, registers, values):
        from pymodbus.constants import ExcCodes
        self.requests += 1
        d = self.plant.cmap.device
        if values is None and fc == self._inputs_fc:
            secs, n = self._faults["delay"]
            if n > 0:
                self._faults["delay"] = (secs, n - 1)
                await asyncio.sleep(secs)
            if self._faults["exceptions"] > 0:
                self._faults["exceptions"] -= 1
                return ExcCodes.DEVICE_BUSY
            self._fill(registers, start, d)
            return None
        if values is not None and fc in (6, 16):
            codes = {}
            tripped = set()
            for k, v in enumerate(values):
                a = address + k
                if d.get("watchdog_register") == a:
                    self.plant.watchdog = int(v) / 1000.0
                for name, ch in self.plant.cmap.outputs.items():
                    if ch.address == a:
                        codes[name] = register_code(v, ch.raw_type)
                for name, ch in self.plant.cmap.inputs.items():
                    if ch.trip_register is not None and a in (ch.trip_register, ch.trip_register + 1):
                        self._trip_regs.setdefault(name, [0, 0])[a - ch.trip_register] = (
                            register_code(v, ch.raw_type))
                        tripped.add(name)
            # Trip registers (trip code, rearm code): armed when the two differ, off when equal.
            if self.plant.trip_support:
                for name in tripped:
                    self.plant.set_trip(name, *self._trip_regs[name])
            if codes:
                self.plant.write(codes, reason="command" if not _all_safe(self.plant, codes)
                                 else "host_safe")
        elif values is not None and fc in (5, 15) and self.plant.cmap.enable is not None:
            en = self.plant.cmap.enable
            k = en.address - address
            if 0 <= k < len(values):
                self.plant.write({"enable": int(bool(values[k]))},
                                 reason="host_safe" if int(bool(values[k])) != en.code(True) else "command")
        return None

    def _fill(self, registers, start, d):
        if self._faults["frozen"] and self._frozen_regs is not None:
            for a, v in self._frozen_regs.items():
                registers[a - start] = v
            return
        now, codes, _ = self.plant.sample()
        out = {}
        for name, ch in self.plant.cmap.inputs.items():
            out[ch.address] = codes[name] & 0xFFFF
            if ch.status_register is not None:
                lo, hi = self.plant._raw_ranges[name]
                out[ch.status_register] = int(codes[name] <= lo or codes[name] >= hi)
        self._seq = (self._seq + 1) & 0xFFFF
        if d.get("sequence_register") is not None:
            out[d["sequence_register"]] = self._seq
        if d.get("timestamp_register") is not None:
            us = (int(now * 1e6) if d["clock"] == "host_monotonic" else int((now - _EPOCH) * 1e6)) & 0xFFFFFFFF
            out[d["timestamp_register"]] = us >> 16
            out[d["timestamp_register"] + 1] = us & 0xFFFF
        for a, v in out.items():
            registers[a - start] = v
        if self._faults["frozen"]:
            self._frozen_regs = out


_EPOCH = time.monotonic()


def _all_safe(plant: BenchPlant, codes) -> bool:
    return all(plant.cmap.outputs[n].safe_code() == c for n, c in codes.items() if n in plant.cmap.outputs)


def _stuck(plant: BenchPlant, signal: str, on: bool) -> None:
    if signal not in plant.cmap.inputs:
        raise ValueError(f"no input {signal!r}; inputs: {', '.join(plant.cmap.inputs)}")
    with plant._lock:
        if on:
            plant.stuck_codes.pop(signal, None)
            _, codes, _ = plant.sample()
            plant.stuck_codes[signal] = codes[signal]
        else:
            plant.stuck_codes.pop(signal, None)


def _free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---------------------------------------------------------------------------
# Serial on a pseudo-terminal

class SerialBench:
    """An SMA-DAQ protocol v1 microcontroller on a pty, serving :class:`BenchPlant`.

    The host opens :attr:`path` (a symlink to the current pty slave).
    """

    DEVICE = "sma-hil-bench"
    FIRMWARE = "1.0.0"

    def __init__(self, plant: BenchPlant, path: str | os.PathLike | None = None, *,
                 max_rate: float = 2000.0):
        self.plant = plant
        cmap = plant.cmap
        if cmap.backend != "serial":
            raise ValueError("SerialBench needs a serial channel map")
        self.inputs = tuple(ch.address for ch in cmap.inputs.values())
        self._in_signal = {ch.address: name for name, ch in cmap.inputs.items()}
        outs = {ch.address: name for name, ch in cmap.outputs.items()}
        if cmap.enable is not None:
            outs[cmap.enable.address] = "enable"
        self.outputs = tuple(outs)
        self._out_signal = outs
        self.max_rate = float(max_rate)
        self._dir = None
        if path is None:
            self._dir = tempfile.mkdtemp(prefix="sma-hil-")
            path = os.path.join(self._dir, "ttySMA0")
        self.path = str(path)
        self.rate = 500.0
        self.streaming = False
        self._seq = 0
        self._cseq = 0
        self._status_extra = 0
        self._faults = {"garbage": 0, "checksum": 0, "silence_until": 0.0, "frozen": None}
        self._master = self._slave = None
        self._lock = threading.Lock()
        self._tx_lock = threading.Lock()
        self._pending = b""
        self._stop = threading.Event()
        self.frames_sent = 0
        self.frames_dropped = 0
        self.bad_commands = 0
        self.open_pty()
        self._reader = threading.Thread(target=self._read_loop, name="bench-serial-rx", daemon=True)
        self._writer = threading.Thread(target=self._write_loop, name="bench-serial-tx", daemon=True)
        self._reader.start()
        self._writer.start()

    # ------------------------------------------------------------ pty
    def open_pty(self) -> None:
        """Plug the device in: a new pty, the symlink pointed at it, not streaming (as after a reset)."""
        with self._lock:
            if self._master is not None:
                return
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.path + ".new"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.path)
            self._master, self._slave = master, slave
            self._pending = b""
            self.streaming = False
        # A re-plugged device boots: no trip armed until the host sends one.
        with self.plant._lock:
            self.plant.trip.clear()

    def close_pty(self) -> None:
        """Unplug: close the pty; the host's reads and writes fail (EIO), the path dangles."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None
            self.streaming = False
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        self.plant.make_safe(reason="unplugged")

    def close(self) -> None:
        self._stop.set()
        self.close_pty()
        self._reader.join(timeout=2.0)
        self._writer.join(timeout=2.0)
        if self._dir:
            with contextlib.suppress(OSError):
                os.rmdir(self._dir)

    # ------------------------------------------------------------ faults
    def garbage(self, n: int = 1) -> None:
        """The next n frames are replaced by random bytes (with a newline)."""
        self._faults["garbage"] += int(n)

    def bad_checksum(self, n: int = 1) -> None:
        """The next n sample frames carry a wrong checksum."""
        self._faults["checksum"] += int(n)

    def silence(self, seconds: float) -> None:
        """Send nothing for ``seconds`` (a hung device; the host times out)."""
        self._faults["silence_until"] = time.monotonic() + float(seconds)

    def stuck(self, signal: str, on: bool = True) -> None:
        """Hold one input's raw code at its present value."""
        _stuck(self.plant, signal, on)

    def freeze(self, on: bool = True) -> None:
        """Repeat the last frame forever, sequence number included (a hung firmware loop)."""
        self._faults["frozen"] = b"" if on else None

    def no_trip(self, on: bool = True) -> None:
        """A firmware without the TRIP frame: answered ``ERR,SYNTAX,unknown-frame``."""
        with self.plant._lock:
            self.plant.trip_support = not on
            if on:
                self.plant.trip.clear()

    # ------------------------------------------------------------ device
    def _send(self, data: bytes) -> bool:
        """Write one frame; a full buffer drops whole frames (as a USB CDC device does),
        never part of one: the rest of a partly written frame goes out first."""
        fd = self._master
        if fd is None:
            return False
        with self._tx_lock:
            try:
                if self._pending:
                    n = os.write(fd, self._pending)
                    self._pending = self._pending[n:]
                    if self._pending:
                        raise BlockingIOError
                n = os.write(fd, data)
                self._pending = data[n:]
                return True
            except BlockingIOError:
                self.frames_dropped += 1
                self._status_extra |= sp.STATUS_OVERRUN
                return False
            except OSError:
                self._pending = b""
                return False

    def _reply(self, kind: str, *fields) -> None:
        self._send(sp.encode(kind, *fields))

    def _handle(self, line: bytes) -> None:
        try:
            f = sp.decode(line)
        except sp.FrameError as exc:
            self.bad_commands += 1
            self._status_extra |= sp.STATUS_BAD_COMMAND
            self._reply("ERR", "CHECKSUM" if exc.kind == "checksum" else "SYNTAX", "bad-frame")
            return
        if f.kind == "C":
            if len(f.fields) != 1 + len(self.outputs):
                self.bad_commands += 1
                self._status_extra |= sp.STATUS_BAD_COMMAND
                return
            try:
                values = [int(v) for v in f.fields]
            except ValueError:
                self._status_extra |= sp.STATUS_BAD_COMMAND
                return
            self._cseq = values[0]
            codes = {self._out_signal[o]: v for o, v in zip(self.outputs, values[1:])}
            safe = all(self.plant._safe_codes().get(k) == v for k, v in codes.items())
            self.plant.write(codes, reason="host_safe" if safe else "command")
        elif f.kind == "HELLO":
            v = f.fields[0] if f.fields else ""
            if v != str(sp.VERSION):
                self._reply("ERR", "VERSION", f"device-speaks-{sp.VERSION}")
                return
            self._send(sp.Hello(sp.VERSION, self.DEVICE, self.FIRMWARE, self.max_rate,
                                self.inputs, self.outputs).encode())
        elif f.kind == "RATE":
            try:
                rate = float(f.fields[0])
            except (IndexError, ValueError):
                self._reply("ERR", "SYNTAX", "rate")
                return
            if not 0 < rate <= self.max_rate:
                self._reply("ERR", "RANGE", "rate")
                return
            self.rate = rate
            self.plant.sample_period = 1.0 / rate
            self._reply("OK", "RATE", f"{rate:g}")
        elif f.kind == "WDOG":
            try:
                self.plant.watchdog = int(f.fields[0]) / 1000.0
            except (IndexError, ValueError):
                self._reply("ERR", "SYNTAX", "wdog")
                return
            self._reply("OK", "WDOG", f.fields[0])
        elif f.kind == "TRIP" and self.plant.trip_support:
            try:
                field, trip, rearm = f.fields[0], int(f.fields[1]), int(f.fields[2])
                self.plant.set_trip(self._in_signal[field], trip, rearm)
            except (IndexError, ValueError, KeyError):
                self._reply("ERR", "RANGE", "trip")
                return
            self._reply("OK", "TRIP", field, trip, rearm)
        elif f.kind == "SAFE":
            self.plant.make_safe(reason="host_safe")
            self._reply("OK", "SAFE")
        elif f.kind == "START":
            self.streaming = True
            self._reply("OK", "START")
        elif f.kind == "STOP":
            self.streaming = False
            self.plant.make_safe(reason="host_stop")
            self._reply("OK", "STOP")
        else:
            self._reply("ERR", "SYNTAX", "unknown-frame")

    def _read_loop(self) -> None:
        realtime()
        buf = bytearray()
        while not self._stop.is_set():
            fd = self._master
            if fd is None:
                buf.clear()
                time.sleep(0.01)
                continue
            try:
                r, _, _ = select.select([fd], [], [], 0.02)
                if not r:
                    continue
                data = os.read(fd, 4096)
            except (OSError, ValueError) as exc:
                if getattr(exc, "errno", None) in (errno.EAGAIN,):
                    continue
                # EIO: no process has the slave open right now; keep the device plugged in.
                time.sleep(0.005)
                continue
            buf += data
            while True:
                nl = buf.find(b"\n")
                if nl < 0:
                    if len(buf) > sp.MAX_LINE:
                        buf.clear()
                    break
                line = bytes(buf[:nl + 1])
                del buf[:nl + 1]
                self._handle(line)

    def _write_loop(self) -> None:
        realtime()
        next_t = time.monotonic()
        while not self._stop.is_set():
            period = 1.0 / self.rate
            now = time.monotonic()
            if now < next_t:
                time.sleep(next_t - now)
                now = time.monotonic()
            elif now - next_t > period:
                missed = int((now - next_t) / period)
                self._seq = (self._seq + missed) % (1 << 32)
                next_t += missed * period
                self._status_extra |= sp.STATUS_OVERRUN
            next_t += period
            if not self.streaming or self._master is None:
                self._stop.wait(period)
                next_t = time.monotonic()
                continue
            if now < self._faults["silence_until"]:
                continue
            if self._faults["frozen"] is not None and self._faults["frozen"]:
                self._send(self._faults["frozen"])
                continue
            frame = self._sample_frame(now)
            if self._faults["frozen"] is not None:
                self._faults["frozen"] = frame
            if self._faults["garbage"] > 0:
                self._faults["garbage"] -= 1
                frame = bytes(random.choice(b"0123456789ABCDEF,*S$#~ ") for _ in range(len(frame) - 1)) + b"\n"
            elif self._faults["checksum"] > 0:
                self._faults["checksum"] -= 1
                crc = int(frame[-5:-1], 16) ^ 0x5A5A
                frame = frame[:-5] + b"%04X\n" % crc
            if self._send(frame):
                self.frames_sent += 1

    def _sample_frame(self, now: float) -> bytes:
        t, codes, _ = self.plant.sample(now)
        p = self.plant
        status = self._status_extra
        self._status_extra = 0
        if p.tripped:
            status |= sp.STATUS_WATCHDOG | sp.STATUS_SAFE
        if p.trip.latched:
            status |= sp.STATUS_TRIP | sp.STATUS_SAFE
        if p.currents() == (0.0, 0.0):
            status |= sp.STATUS_SAFE
        clock = p.cmap.device["clock"]
        t_us = int(t * 1e6) if clock == "host_monotonic" else int((t - _EPOCH) * 1e6)
        self._seq = (self._seq + 1) % (1 << 32)
        in_force = p.in_force()
        outputs = tuple(in_force.get(self._out_signal[o], 0) for o in self.outputs)
        return sp.SampleFrame(self._seq, t_us % (1 << 32), tuple(codes[self._in_signal[f]] for f in self.inputs),
                              outputs, self._cseq, status).encode()


# ---------------------------------------------------------------------------
# The bench process

class HilBench:
    """Both benches on one model each: ``bench.modbus`` and ``bench.serial`` (either may be None)."""

    def __init__(self, modbus_map: ChannelMap | None = None, serial_map: ChannelMap | None = None,
                 *, model: Model | None = None, seed: int | None = 0, port: int = 0,
                 serial_path: str | None = None, watchdog: float = 0.1):
        self.modbus = self.serial = None
        self.plants = []
        if modbus_map is not None:
            plant = BenchPlant(modbus_map, model, seed=seed, watchdog=watchdog)
            self.plants.append(plant)
            self.modbus = ModbusBench(plant, port)
        if serial_map is not None:
            plant = BenchPlant(serial_map, model, seed=None if seed is None else seed + 1,
                               watchdog=watchdog)
            self.plants.append(plant)
            path = serial_path or serial_map.device["port"]
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self.serial = SerialBench(plant, path)

    def close(self) -> None:
        for b in (self.modbus, self.serial):
            if b is not None:
                b.close()
        for p in self.plants:
            p.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self) -> dict:
        out: dict = {"event": "ready"}
        if self.modbus is not None:
            out["modbus"] = {"host": "127.0.0.1", "port": self.modbus.port}
        if self.serial is not None:
            out["serial"] = {"path": self.serial.path}
        return out

    def handle(self, request: Mapping) -> dict:
        """One control request (the stdin protocol of :func:`main`)."""
        cmd = request.get("cmd")
        if cmd == "state":
            out = {}
            if self.modbus is not None:
                out["modbus"] = {**self.modbus.plant.state(), "running": self.modbus.running,
                                 "requests": self.modbus.requests}
            if self.serial is not None:
                s = self.serial
                out["serial"] = {**s.plant.state(), "streaming": s.streaming,
                                 "plugged": s._master is not None, "frames_sent": s.frames_sent,
                                 "frames_dropped": s.frames_dropped, "bad_commands": s.bad_commands,
                                 "rate": s.rate}
            return {"ok": True, "state": out}
        if cmd == "fault":
            name = request.get("backend")
            bench = {"modbus": self.modbus, "serial": self.serial}.get(name)
            if bench is None:
                return {"ok": False, "error": f"no {name!r} bench running"}
            fault = request.get("fault")
            actions = {
                "stop": lambda: bench.stop(), "start": lambda: bench.start(),
                "close_pty": lambda: bench.close_pty(), "open_pty": lambda: bench.open_pty(),
                "garbage": lambda: bench.garbage(int(request.get("n", 1))),
                "bad_checksum": lambda: bench.bad_checksum(int(request.get("n", 1))),
                "exceptions": lambda: bench.exceptions(int(request.get("n", 1))),
                "delay": lambda: bench.delay(float(request["seconds"]), int(request.get("n", 1))),
                "silence": lambda: bench.silence(float(request["seconds"])),
                "stuck": lambda: bench.stuck(request["signal"], bool(request.get("on", True))),
                "freeze": lambda: bench.freeze(bool(request.get("on", True))),
                "no_trip": lambda: bench.no_trip(bool(request.get("on", True))),
            }
            if fault not in actions or not hasattr(bench, fault):
                have = ", ".join(f for f in actions if hasattr(bench, f))
                return {"ok": False, "error": f"fault {fault!r} not available on {name}; it has {have}"}
            t = time.monotonic()
            try:
                actions[fault]()
            except (KeyError, ValueError, TypeError) as exc:
                return {"ok": False, "error": f"{fault}: {exc}"}
            return {"ok": True, "t": t}
        if cmd == "reset_peak":
            for p in self.plants:
                p.reset_peak()
            return {"ok": True, "t": time.monotonic()}
        if cmd == "quit":
            return {"ok": True, "quit": True}
        return {"ok": False, "error": f"unknown cmd {cmd!r}; cmds: state, fault, reset_peak, quit"}


class BenchProcess:
    """``sma-hil-bench`` as a child process, driven through its stdin/stdout protocol.

    The device on its own process (as a real one is on its own hardware), for
    tests and benchmarks::

        with BenchProcess(modbus_map="bench_modbus", serial_map="bench_serial",
                          serial_path=tmp / "tty") as b:
            b.modbus_port, b.serial_path
            b.fault("serial", "garbage", n=5)
            b.state("serial")["i_a"]
    """

    def __init__(self, *, modbus_map: str | None = None, serial_map: str | None = None,
                 serial_path: str | os.PathLike | None = None, rig: str | os.PathLike | None = None,
                 seed: int = 0, watchdog: float = 0.1, env: Mapping[str, str] | None = None,
                 timeout: float = 60.0, realtime_priority: int = 0):
        import subprocess
        cmd = [sys.executable, "-m", "sma_core.daq.hil_bench", "--seed", str(seed),
               "--watchdog", str(watchdog), "--realtime-priority", str(realtime_priority)]
        if modbus_map:
            cmd += ["--modbus-map", str(modbus_map)]
        if serial_map:
            cmd += ["--serial-map", str(serial_map)]
        if serial_path:
            cmd += ["--serial-path", str(serial_path)]
        if rig:
            cmd += ["--rig", str(rig)]
        environ = dict(os.environ if env is None else env)
        environ.setdefault("PYTHONPATH", str(Path(__file__).resolve().parents[2]))
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=environ, start_new_session=True)
        ready = self._readline(timeout)
        if ready.get("event") != "ready":
            self.close()
            raise RuntimeError(f"sma-hil-bench did not start: {ready}")
        self.ready = ready
        self.modbus_port = ready.get("modbus", {}).get("port")
        self.serial_path = ready.get("serial", {}).get("path")

    def _readline(self, timeout: float) -> dict:
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if r else ""
        if not line:
            raise RuntimeError(f"sma-hil-bench gave no answer within {timeout} s "
                               f"(exit code {self.proc.poll()})")
        return json.loads(line)

    def request(self, **req) -> dict:
        with self._lock:
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            reply = self._readline(30.0)
        if not reply.get("ok"):
            raise RuntimeError(f"sma-hil-bench refused {req}: {reply.get('error')}")
        return reply

    def fault(self, backend: str, fault: str, **kw) -> float:
        """Inject a fault; returns the bench's monotonic time of injection."""
        return self.request(cmd="fault", backend=backend, fault=fault, **kw)["t"]

    def state(self, backend: str) -> dict:
        return self.request(cmd="state")["state"][backend]

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(Exception):
                self.request(cmd="quit")
            try:
                self.proc.wait(5.0)
            except Exception:  # noqa: BLE001
                self.proc.kill()
                self.proc.wait(5.0)
        for f in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(Exception):
                f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _map_arg(value: str | None) -> ChannelMap | None:
    """A channel map by file or shipped name (as the DAQ driver's ``channel_map``), or None."""
    if value is None:
        return None
    from .driver import channel_map_for
    return channel_map_for(value)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="sma-hil-bench",
        description="Serve the SMA model as a Modbus TCP module on 127.0.0.1 and a serial "
                    "SMA-DAQ device on a pty, for testing DAQ drivers. Control: JSON lines on stdin.")
    ap.add_argument("--modbus-map", default=None,
                    help="channel map of the Modbus device (file or shipped name, e.g. bench_modbus)")
    ap.add_argument("--serial-map", default=None,
                    help="channel map of the serial device (file or shipped name, e.g. bench_serial)")
    ap.add_argument("--port", type=int, default=0, help="Modbus TCP port on 127.0.0.1 (0: a free one)")
    ap.add_argument("--serial-path", default=None,
                    help="path of the pty symlink (default: the serial map's device port)")
    ap.add_argument("--rig", default=None, help="rig YAML of the simulated bench")
    ap.add_argument("--effects", default="", help="comma-separated effects of the model")
    ap.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    ap.add_argument("--watchdog", type=float, default=0.1, help="device watchdog, s")
    ap.add_argument("--realtime-priority", type=int, default=0, metavar="P",
                    help="run the device threads at SCHED_FIFO priority P (1..99; 0: normal), "
                         "so a loaded host does not starve the simulated hardware")
    args = ap.parse_args(argv)
    global REALTIME_PRIORITY
    if not 0 <= args.realtime_priority <= 99:
        ap.error("--realtime-priority must be in 0..99")
    REALTIME_PRIORITY = args.realtime_priority
    if args.modbus_map is None and args.serial_map is None:
        ap.error("give --modbus-map and/or --serial-map")
    try:   # every input checked before anything is served: a bad one is named, exit 2
        maps = {"--modbus-map": None, "--serial-map": None}
        for flag, value in (("--modbus-map", args.modbus_map), ("--serial-map", args.serial_map)):
            try:
                maps[flag] = _map_arg(value)
            except ValueError as error:
                raise ValueError(f"{flag}: {error}") from None
        try:
            rig = load_rig(args.rig)
        except ValueError as error:
            raise ValueError(f"--rig: {error}") from None
        try:
            model = Model(rig, effects=[e for e in args.effects.split(",") if e])
        except (ValueError, TypeError) as error:
            raise ValueError(f"--effects: {error}") from None
    except ValueError as error:
        print(f"sma-hil-bench: error: {error}", file=sys.stderr)
        return 2
    with HilBench(maps["--modbus-map"], maps["--serial-map"], model=model,
                  seed=args.seed, port=args.port, serial_path=args.serial_path,
                  watchdog=args.watchdog) as bench:
        print(json.dumps(bench.describe()), flush=True)
        for line in sys.stdin:
            line = line.strip()
            if not line:
                continue
            try:
                request = json.loads(line)
                reply = bench.handle(request) if isinstance(request, dict) else \
                    {"ok": False, "error": "a request is a JSON object"}
            except json.JSONDecodeError as exc:
                reply = {"ok": False, "error": f"not JSON: {exc}"}
            print(json.dumps(reply), flush=True)
            if reply.get("quit"):
                break
    return 0


__all__ = ["BenchPlant", "BenchProcess", "HilBench", "ModbusBench", "SerialBench", "main"]

if __name__ == "__main__":
    sys.exit(main())
