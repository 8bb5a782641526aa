"""The simulated bench in one process: model + sensors + driver safety, at the DAQ rate, no ROS.

The same tick as the plant node (``sma_plant/plant``), so a controller tested
here behaves the same over DDS. At each DAQ tick ``k`` (``t_k = k / rate_hz``):

1. the sensors read the state at ``t_k`` (``sma_core.sensors``, eq. S1);
2. the command that reached the driver since the previous tick is handed to the
   safety logic (``sma_core.safety``), which decides the currents for
   ``[t_k, t_k+1)``: the clipped drive law, or (0, 0) A when a safety bit is set;
3. the current sensors read those currents; sample ``k`` is complete;
4. the controller gets sample ``k`` and returns the next command;
5. the model integrates to ``t_k+1`` with the currents held (``Stepper``).

With ``command_delay=1`` (default) the command computed from sample ``k`` acts
from ``t_k+1`` on, as over ROS (the reply reaches the driver within the period
and is applied at the next tick) and on a real DAQ. ``command_delay=0`` is the
ideal loop: the command computed from the readings at ``t_k`` acts from ``t_k``
(the controller then sees the currents, ``u`` and ``safety`` of tick ``k - 1``).

Rows of the result follow the record convention of ``sma_core.simulate``:
``u``, ``i_a``, ``i_b`` of row ``k`` are held over ``[t_k, t_k+1)``, so
``simulate(model, rec.t, currents=(rec.i_a, rec.i_b))`` replays the run (up to
the sensor noise).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping

import numpy as np

from .contract import CHANNEL_FIELDS, Sample, samples_to_record
from .drive import clip_command
from .model import Model
from .safety import DriveDecision, DriveSafety, SafetyBits, SafetyLimits
from .sensors import Sensors
from .simulate import CHANNELS as MODEL_CHANNELS
from .simulate import DEFAULT_DT_MAX, Stepper

#: The simulated bench's rig when none is named (``sma_plant/plant``, ``./sma bench``): the
#: shipped rig ``torque``, the paper's bench with the elastic load of its torque experiments
#: (k_load = 0.02 N*m/rad). Both modes run on it out of the box: torque control needs the
#: load, and position control still tracks (in-process, SMC at 10 deg: amplitude ratio 0.998
#: at 0.2 Hz, 0.83 at 1 Hz against 0.95 without the load; docs/control.md). The rig
#: defaults of ``sma_core.rig`` (no load) stay what a rig file's missing key takes.
DEFAULT_RIG = "torque"

#: Columns of a :class:`BenchRecord`, besides ``t``.
COLUMNS: tuple[str, ...] = ("u", "u_requested", "i_a", "i_b", "theta", "torque", "T_a", "T_b",
                            "safety")
#: The sensor channels read before the drive decision (the currents are read after it).
_STATE_CHANNELS = ("theta", "torque", "T_a", "T_b")
_CURRENT_CHANNELS = ("i_a", "i_b")

#: A controller: ``controller(t, sample) -> u`` (or None: no command sent this tick).
#: ``sample`` gives ``theta, torque, T_a, T_b, i_a, i_b, u, u_requested, safety`` of tick
#: ``k`` by name (``sample["T_a"]``; with ``command_delay=1`` a ``sma_core.contract.Sample``);
#: ``t`` is ``t_k``, s.
Controller = Callable[[float, Mapping[str, float]], "float | None"]


@dataclasses.dataclass
class BenchRecord:
    """A closed-loop run: one array per column, at times ``t`` (s).

    ``u`` applied command (NaN while the drive is cut), ``u_requested`` last
    command received (NaN: none or not finite), ``i_a``/``i_b`` measured
    currents (A), ``theta`` (rad), ``torque`` (N*m), ``T_a``/``T_b`` (degC)
    measured, ``safety`` (``sma_msgs/Sample.safety`` bits, uint8). ``true`` holds
    the model's noise-free channels (``sma_core.simulate.CHANNELS``) at each
    ``t``; ``currents`` the exact currents applied (A).
    """

    t: np.ndarray
    data: dict[str, np.ndarray]
    true: dict[str, np.ndarray]
    currents: tuple[np.ndarray, np.ndarray]
    rate_hz: float

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.data[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns are t, {', '.join(COLUMNS)}") from None

    def __getattr__(self, name: str) -> np.ndarray:
        data = self.__dict__.get("data")
        if data is not None and name in data:
            return data[name]
        raise AttributeError(name)

    def __len__(self) -> int:
        return self.t.size

    @property
    def enabled(self) -> np.ndarray:
        """True where the drive was enabled (safety == 0)."""
        return self.data["safety"] == 0

    def to_record(self, *, rig=None, on_gap: str = "refuse"):
        """A :class:`sma_core.records.types.Record` of the run, by the contract's rules
        (:func:`sma_core.contract.samples_to_record`): where the drive was cut (``u``
        NaN) the input is the measured currents and ``u`` is the extra column
        ``u_applied``; ``t`` as it is here; ``sequence``, ``u_requested`` and ``safety``
        are extra columns."""
        columns = {"stamp_ns": np.round(self.t * 1e9).astype(np.int64),
                   "sequence": np.arange(len(self), dtype=np.int64) + round(self.t[0] * self.rate_hz)}
        for c in COLUMNS:
            columns[CHANNEL_FIELDS.get(c, c)] = self.data[c]
        return samples_to_record(columns, source="in-process bench", on_gap=on_gap, rig=rig,
                                 origin_ns=0)

    def segment(self, start: int, stop: int) -> BenchRecord:
        """Samples ``start:stop`` (time kept as it is)."""
        sl = slice(start, stop)
        return BenchRecord(self.t[sl], {k: v[sl] for k, v in self.data.items()},
                           {k: v[sl] for k, v in self.true.items()},
                           (self.currents[0][sl], self.currents[1][sl]), self.rate_hz)


class _Unguarded:
    """No safety logic: the drive law on the last command (0 before the first)."""

    def __init__(self, rig):
        self.rig = rig
        self._u = 0.0
        self._u_requested = math.nan

    def command(self, u: float, now: float) -> bool:
        self._u_requested = float(u)
        self._u = clip_command(u, self.rig)
        return True

    def update(self, now: float, T_a: float, T_b: float) -> DriveDecision:
        u = self._u
        return DriveDecision((self.rig.i_bias + self.rig.i_gain * u,
                              self.rig.i_bias - self.rig.i_gain * u),
                             u, self._u_requested, SafetyBits.OK, ())


def _make_safety(safety, rig):
    if safety is True:
        return DriveSafety(rig)
    if safety is False or safety is None:
        return _Unguarded(rig)
    if isinstance(safety, SafetyLimits):
        return DriveSafety(rig, safety)
    if isinstance(safety, DriveSafety):
        return safety
    raise TypeError(f"safety must be True, False, a SafetyLimits or a DriveSafety, got {safety!r}")


class SimulatedDAQ:
    """The simulated bench one DAQ tick at a time: what the plant node and
    :func:`run_closed_loop` both run (steps 1-3 and 5 of the module docstring).

    Parameters
    ----------
    model : Model
    rate_hz : DAQ rate, Hz.
    sensors : Sensors, optional (default: noise and quantisation on, unseeded).
    safety : True, False, a SafetyLimits or a DriveSafety (see :func:`run_closed_loop`).
    dt_max, theta0, T0, xi0 : as ``sma_core.simulate.Stepper``.

    One tick::

        daq.command(u)          # each command that arrived since the last tick
        s = daq.sample()        # sample k at t_k = k / rate_hz (a sma_core.contract.Sample)
        daq.advance()           # integrate to t_k+1 with the currents of sample k
    """

    def __init__(self, model: Model, rate_hz: float = 500.0, *, sensors: Sensors | None = None,
                 safety: bool | SafetyLimits | DriveSafety = True,
                 dt_max: float = DEFAULT_DT_MAX, theta0: float = 0.0,
                 T0: tuple[float, float] | None = None, xi0: tuple[float, float] | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.stepper = Stepper(model, theta0=theta0, T0=T0, xi0=xi0, dt_max=dt_max)
        self.rig = self.stepper.rig
        self.safety = _make_safety(safety, self.rig)
        self.sensors = sensors if sensors is not None else Sensors()
        self.k = 0
        #: Stamp of tick 0, ns: 0 (sim time), or the system clock at start (a real-time plant).
        self.origin_ns = 0
        self.reasons: tuple[str, ...] = ()
        self.observation: dict[str, float] = {}
        self.decision: DriveDecision | None = None
        self._reading: dict[str, float] | None = None

    @property
    def time(self) -> float:
        """Time of the current tick, t_k = k / rate_hz (s)."""
        return self.k * self.period

    def command(self, u: float) -> bool:
        """A command that reached the driver before the current tick (False: refused, NaN/inf)."""
        return self.safety.command(u, self.time)

    def read(self) -> dict[str, float]:
        """Step 1: the state sensors (theta, torque, T_a, T_b) at t_k."""
        self.observation = self.stepper.observe()
        self._reading = self.sensors.read(self.observation, _STATE_CHANNELS)
        return dict(self._reading)

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current tick: ``origin_ns + round(k * 1e9 / rate_hz)`` (exactly periodic)."""
        return self.origin_ns + round(self.k * 1e9 / self.rate_hz)

    def sample(self) -> Sample:
        """Steps 1-3: sample k (:class:`sma_core.contract.Sample`), with the drive decision
        for [t_k, t_k+1); its reasons, when the drive is cut, in :attr:`reasons`."""
        reading = self._reading if self._reading is not None else self.read()
        self._reading = None
        return self._decided(self.safety.update(self.time, reading["T_a"], reading["T_b"]),
                             reading)

    def cut(self, reason: str) -> Sample:
        """Drive off now (shutdown, device error): sample k with currents (0, 0) and DEVICE_FAULT."""
        reading = self._reading if self._reading is not None else self.read()
        self._reading = None
        d = self.safety.cut(reason) if hasattr(self.safety, "cut") else DriveDecision(
            (0.0, 0.0), math.nan, math.nan, SafetyBits.DEVICE_FAULT, (reason,))
        return self._decided(d, reading)

    def _decided(self, d: DriveDecision, reading: dict[str, float]) -> Sample:
        self.decision = d
        self.reasons = d.reasons
        i_a, i_b = d.currents
        reading.update(self.sensors.read({"i_a": i_a, "i_b": i_b}, _CURRENT_CHANNELS))
        return Sample.from_channels(self.stamp_ns, self.k, reading, u=d.u,
                                    u_requested=d.u_requested, safety=int(d.bits))

    def advance(self) -> None:
        """Step 5: integrate one DAQ period holding the currents of the last sample."""
        if self.decision is None:
            raise RuntimeError("advance() before sample(): no currents decided for this period")
        self.stepper.advance(self.period, currents=self.decision.currents)
        self.decision = None
        self.k += 1


def run_closed_loop(model: Model, controller: Controller, duration: float, rate_hz: float = 500.0,
                    *, noise: bool = True, seed: int | np.random.Generator | None = None,
                    safety: bool | SafetyLimits | DriveSafety = True,
                    sensors: Sensors | None = None, command_delay: int = 1,
                    dt_max: float = DEFAULT_DT_MAX, theta0: float = 0.0,
                    T0: tuple[float, float] | None = None,
                    xi0: tuple[float, float] | None = None) -> BenchRecord:
    """Run ``controller`` on the simulated bench for ``duration`` s at ``rate_hz``.

    Parameters
    ----------
    model : Model
        The plant (baseline plus any effects, e.g. a hidden one for a test).
    controller : callable ``controller(t, sample) -> u | None``
        Called once per tick with sample ``k`` (see :data:`Controller`); its
        return value is the command sent to the driver (None: nothing sent,
        which the watchdog sees; NaN: refused by the driver).
    duration : s; ``round(duration * rate_hz)`` samples.
    rate_hz : DAQ rate, Hz.
    noise : sensor noise and ADC quantisation on (``sma_core.sensors``); False: ideal sensors.
    seed : seed of the sensor noise.
    safety : True (default limits of ``sma_core.safety``), a ``SafetyLimits``,
        a ``DriveSafety``, or False (no safety logic: drive law on the last command).
    sensors : a configured :class:`Sensors` (overrides ``noise`` and ``seed``).
    command_delay : 1 (as over ROS and on a DAQ) or 0 (ideal loop); see the module docstring.
    dt_max : largest internal integration step, s (>= 1 kHz by default).
    theta0, T0, xi0 : initial state (``Stepper``); T0 default: steady state at the bias current.

    Returns
    -------
    BenchRecord
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if command_delay not in (0, 1):
        raise ValueError(f"command_delay must be 0 or 1 sample, got {command_delay!r}")
    if sensors is None:
        sensors = Sensors(seed=seed, noise=noise, quantise=noise)
    daq = SimulatedDAQ(model, rate_hz, sensors=sensors, safety=safety, dt_max=dt_max,
                       theta0=theta0, T0=T0, xi0=xi0)
    n = int(round(duration * rate_hz))
    if n < 1:
        raise ValueError(f"duration {duration} s at {rate_hz} Hz gives no sample")
    t = np.arange(n) * daq.period
    data = {c: np.empty(n) for c in COLUMNS}
    data["safety"] = np.empty(n, dtype=np.uint8)
    true = {c: np.empty(n) for c in MODEL_CHANNELS}
    cur_a = np.empty(n)
    cur_b = np.empty(n)
    pending = None
    previous = {"i_a": math.nan, "i_b": math.nan, "u": math.nan, "u_requested": math.nan,
                "safety": int(SafetyBits.STALE_COMMAND)}
    for k in range(n):
        if command_delay == 0:
            reading = daq.read()
            pending = controller(daq.time, {**reading, **previous})
        if pending is not None:
            daq.command(pending)
        sample = daq.sample()
        for c in COLUMNS:
            data[c][k] = sample[c]
        obs = daq.observation
        for c in MODEL_CHANNELS:
            true[c][k] = obs[c]
        cur_a[k], cur_b[k] = daq.decision.currents
        true["i_a"][k] = cur_a[k]
        true["i_b"][k] = cur_b[k]
        if command_delay == 1:
            pending = controller(daq.time, sample)
        else:
            previous = {c: sample[c] for c in previous}
            pending = None
        if k < n - 1:
            daq.advance()
    return BenchRecord(t, data, true, (cur_a, cur_b), float(rate_hz))


def run_open_loop(model: Model, command, duration: float, rate_hz: float = 500.0,
                  **kwargs) -> BenchRecord:
    """The bench driven by a command of time: ``command(t) -> u`` or an array of one u per sample.

    Sample ``k`` applies ``command(t_k)`` over ``[t_k, t_k+1)`` (no delay), through
    the same sensors and safety as :func:`run_closed_loop` (keyword arguments as there).
    """
    n = int(round(duration * rate_hz))
    if callable(command):
        fn = command
    else:
        u = np.asarray(command, dtype=float)
        if u.shape != (n,):
            raise ValueError(f"command must have one value per sample: shape ({n},) for "
                             f"{duration} s at {rate_hz} Hz, got {u.shape}")
        fn = lambda tk: u[int(round(tk * rate_hz))]  # noqa: E731
    kwargs.setdefault("command_delay", 0)
    if kwargs["command_delay"] != 0:
        raise ValueError("run_open_loop applies command(t_k) at t_k: command_delay must be 0")
    return run_closed_loop(model, lambda tk, sample: fn(tk), duration, rate_hz, **kwargs)


def sine_command(amplitude: float = 3.0, frequency: float = 0.1, offset: float = 0.0,
                 phase: float = 0.0) -> Callable[[float], float]:
    """u(t) = offset + amplitude sin(2 pi frequency t + phase) (frequency in Hz, phase in rad)."""
    for name, v in (("amplitude", amplitude), ("frequency", frequency), ("offset", offset),
                    ("phase", phase)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if frequency < 0:
        raise ValueError(f"frequency must be >= 0 Hz, got {frequency!r}")
    w = 2.0 * math.pi * frequency
    return lambda t: offset + amplitude * math.sin(w * t + phase)


__all__ = ["BenchRecord", "COLUMNS", "Controller", "DEFAULT_RIG", "SimulatedDAQ", "run_closed_loop", "run_open_loop",
           "sine_command"]
