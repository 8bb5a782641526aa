"""The current driver's safety logic, shared by the simulated plant and the real DAQ driver.

Three conditions cut the drive, each reported as a bit of ``sma_msgs/Sample.safety``:

- ``STALE_COMMAND`` (1): no valid command for ``command_timeout`` s (watchdog), or
  none yet since start. Cleared by the next valid command.
- ``OVER_TEMPERATURE`` (2): a measured wire temperature above
  ``temperature_limit`` degC. Latched until both wires read below
  ``temperature_limit - temperature_hysteresis`` (re-enable hysteresis). Judged on
  every finite reading, also while ``DEVICE_FAULT`` holds the drive off.
- ``INVALID_COMMAND`` (4): the last command received was NaN or inf. It is
  refused (does not feed the watchdog, is not applied); cleared by the next
  finite command.
- ``DEVICE_FAULT`` (8): the driver reports a device error, or a temperature
  reading is not finite (the wire cannot be shown to be cool).

Whenever any bit is set both currents are cut: ``(i_a, i_b) = (0, 0)`` A,
applied directly. No drive command gives that (``i = i_bias +- i_gain u`` cannot
make both currents zero), so the applied ``u`` is then NaN ("no drive-law
command"). Otherwise the command is clipped to [-u_max, u_max] and the drive
law gives the currents (``sma_core.drive``).

Time is whatever clock the caller ticks with (s): the DAQ's sample clock, or
the simulation time. The logic is evaluated once per DAQ tick: commands that
arrived since the previous tick are handed in with :meth:`DriveSafety.command`
stamped with the tick's time, then :meth:`DriveSafety.update` decides.
"""

from __future__ import annotations

import dataclasses
import enum
import math

from .drive import clip_command
from .rig import Rig


class SafetyBits(enum.IntFlag):
    """The bits of ``sma_msgs/Sample.safety`` (same values as the message constants)."""

    OK = 0
    STALE_COMMAND = 1
    OVER_TEMPERATURE = 2
    INVALID_COMMAND = 4
    DEVICE_FAULT = 8


#: Default watchdog time, s: 50 DAQ periods at 500 Hz. A controller at the DAQ rate
#: that misses this many replies has stopped; the wire heats by at most
#: i^2 R dt / (m_w c_p) = 0.64*30*0.1/0.17 = 11 degC at the full 0.8 A in that time.
DEFAULT_COMMAND_TIMEOUT = 0.1
#: Default wire temperature limit, degC: above the hottest steady state the drive can
#: reach on the default rig (109 degC at 0.8 A, eq. 5), so normal driving never trips
#: it, with the margin kept small because overheating a Flexinol wire degrades its memory.
DEFAULT_TEMPERATURE_LIMIT = 130.0
#: Default re-enable hysteresis, degC: the drive comes back below 120 degC, so noise
#: (0.1 degC rms) on a reading at the limit cannot toggle it.
DEFAULT_TEMPERATURE_HYSTERESIS = 10.0


@dataclasses.dataclass(frozen=True)
class SafetyBound:
    """The physically meaningful range of one safety threshold, and why."""

    name: str
    lower: float
    upper: float
    unit: str
    why: str
    lower_open: bool = False       # True: ``lower`` itself is refused

    def contains(self, value: float) -> bool:
        low_ok = value > self.lower if self.lower_open else value >= self.lower
        return low_ok and value <= self.upper

    def describe(self) -> str:
        return f"{'(' if self.lower_open else '['}{self.lower:g}, {self.upper:g}] {self.unit}"


#: Range of each threshold, the one place the library, the nodes' parameter ranges and
#: the tests take them from.
SAFETY_BOUNDS: dict[str, SafetyBound] = {b.name: b for b in (
    SafetyBound("command_timeout", 1e-3, 10.0, "s",
                "below one period of a 1 kHz DAQ it would cut between any two commands; above "
                "ten thermal time constants of the default wire (0.83 s, eq. 5) it limits "
                "nothing, the stopped controller's last command having held the wire at its "
                "steady state for most of it"),
    SafetyBound("temperature_limit", 0.0, 200.0, "degC",
                "a wire limit between the ice point and 200 degC: above that Nitinol loses the "
                "memory that makes it an actuator (its makers advise against heating far past "
                "A_f, about 90 degC), so the cut would protect nothing"),
    SafetyBound("temperature_hysteresis", 0.0, 100.0, "degC",
                "the re-enable band below the limit; wider than 100 degC the drive would come "
                "back only below the room"),
    SafetyBound("stale_after", 1e-3, 1.0, "s",
                "the age of a reading beyond which the host is behind its device and the drive "
                "is cut; under 1 ms a 1 kHz DAQ's own readings would count as stale, over 1 s "
                "(more than the default wire's thermal time constant, 0.83 s, eq. 5) a device "
                "could heat a wire to its steady state before the host saw it"),
    SafetyBound("recovery_samples", 1.0, 1e6, "samples",
                "good samples in a row before the drive is enabled again after a device fault; "
                "at least one, and a million (33 min at 500 Hz) already never recovers"),
)}


@dataclasses.dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the driver's safety logic (s, degC), each in its :data:`SAFETY_BOUNDS`.

    Refused (ValueError naming the threshold, its value and its range) whoever builds
    one: the nodes, the in-process bench, a user's script, ``dataclasses.replace``."""

    command_timeout: float = DEFAULT_COMMAND_TIMEOUT
    temperature_limit: float = DEFAULT_TEMPERATURE_LIMIT
    temperature_hysteresis: float = DEFAULT_TEMPERATURE_HYSTERESIS

    def __post_init__(self) -> None:
        check_limits(self.command_timeout, self.temperature_limit, self.temperature_hysteresis)


def check_limit(name: str, value) -> float:
    """``value`` as a float when it is a number in the range of :data:`SAFETY_BOUNDS[name]`;
    else ValueError naming the threshold, the value, the range and why."""
    bound = SAFETY_BOUNDS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number ({bound.unit}), got {value!r}")
    value = float(value)
    if not math.isfinite(value) or not bound.contains(value):
        raise ValueError(f"{name} = {value!r} {bound.unit} is outside {bound.describe()}: "
                         f"{bound.why}")
    return value


def check_limits(command_timeout: float, temperature_limit: float,
                 temperature_hysteresis: float) -> None:
    """Raise ValueError naming the first threshold outside its :data:`SAFETY_BOUNDS`."""
    check_limit("command_timeout", command_timeout)
    check_limit("temperature_limit", temperature_limit)
    check_limit("temperature_hysteresis", temperature_hysteresis)


@dataclasses.dataclass(frozen=True)
class DriveDecision:
    """What the driver applies over the next DAQ period."""

    currents: tuple[float, float]  # (i_a, i_b), A
    u: float                       # applied command after clipping; NaN when the drive is cut
    u_requested: float             # last command received (NaN: none, or it was NaN/inf)
    bits: SafetyBits               # why the drive is cut (OK: enabled)
    reasons: tuple[str, ...]       # one sentence per bit set

    @property
    def enabled(self) -> bool:
        return self.bits == SafetyBits.OK


class DriveSafety:
    """Watchdog, over-temperature cut-off with hysteresis and invalid-command refusal.

    Parameters
    ----------
    rig : Rig
        Gives the drive law and its clipping (i_bias, i_gain, u_max).
    limits : SafetyLimits, optional

    Use, once per DAQ tick at time ``now`` (s)::

        safety.command(u, now)             # for each command received since the last tick
        d = safety.update(now, T_a, T_b)   # measured temperatures, degC
        apply(d.currents); publish(d.bits)
    """

    def __init__(self, rig: Rig | None = None, limits: SafetyLimits | None = None):
        self.rig = rig if rig is not None else Rig()
        self.limits = _limits(limits if limits is not None else SafetyLimits())
        self._u: float | None = None          # last valid command (unclipped)
        self._u_requested = math.nan
        self._t_command: float | None = None  # when the last valid command arrived
        self._invalid = False
        self._hot = False
        self.last = DriveDecision((0.0, 0.0), math.nan, math.nan, SafetyBits.STALE_COMMAND,
                                  ("no command received yet",))

    def set_limits(self, limits: SafetyLimits) -> None:
        """Change the thresholds (takes effect at the next update)."""
        self.limits = _limits(limits)

    def command(self, u: float, now: float) -> bool:
        """A command received at time ``now`` (s). Returns False when it is refused (NaN/inf)."""
        self._u_requested = float(u)
        if not math.isfinite(self._u_requested):
            self._invalid = True
            return False
        self._invalid = False
        self._u = self._u_requested
        self._t_command = float(now)
        return True

    def update(self, now: float, T_a: float, T_b: float, device_fault: bool = False) -> DriveDecision:
        """Decide the currents for the period starting at ``now`` from the measured temperatures."""
        lim = self.limits
        bits = SafetyBits.OK
        reasons = []
        if self._t_command is None:
            bits |= SafetyBits.STALE_COMMAND
            reasons.append("no command received yet")
        elif now - self._t_command >= lim.command_timeout - 1e-9:
            bits |= SafetyBits.STALE_COMMAND
            reasons.append(f"no command for {now - self._t_command:.3f} s "
                           f"(command_timeout {lim.command_timeout:g} s)")
        if self._invalid:
            bits |= SafetyBits.INVALID_COMMAND
            reasons.append(f"command u={self._u_requested!r} refused: not a finite number")
        finite = math.isfinite(T_a) and math.isfinite(T_b)
        if device_fault or not finite:
            bits |= SafetyBits.DEVICE_FAULT
            reasons.append("device fault" if device_fault else
                           f"temperature reading not finite (T_a={T_a!r}, T_b={T_b!r})")
        # Judged on every finite reading (degC), during DEVICE_FAULT too: the bit is reported
        # and the hysteresis latch follows the wire, so a fault's end cannot re-enable a hot wire.
        if finite:
            hottest = max(T_a, T_b)
            if hottest > lim.temperature_limit:
                self._hot = True
            elif hottest < lim.temperature_limit - lim.temperature_hysteresis:
                self._hot = False
            if self._hot:
                bits |= SafetyBits.OVER_TEMPERATURE
                reasons.append(f"wire temperature {hottest:.1f} degC: over the "
                               f"{lim.temperature_limit:g} degC limit, re-enabled below "
                               f"{lim.temperature_limit - lim.temperature_hysteresis:g} degC")
        if bits:
            decision = DriveDecision((0.0, 0.0), math.nan, self._u_requested, bits, tuple(reasons))
        else:
            u = clip_command(self._u, self.rig)
            i_a = self.rig.i_bias + self.rig.i_gain * u
            i_b = self.rig.i_bias - self.rig.i_gain * u
            decision = DriveDecision((i_a, i_b), u, self._u_requested, bits, ())
        self.last = decision
        return decision

    def cut(self, reason: str) -> DriveDecision:
        """Drive off at once (shutdown, device error): currents (0, 0), DEVICE_FAULT reported."""
        self.last = DriveDecision((0.0, 0.0), math.nan, self._u_requested,
                                  self.last.bits | SafetyBits.DEVICE_FAULT, (reason,))
        return self.last


def _limits(limits) -> SafetyLimits:
    """``limits`` checked again (a SafetyLimits whose fields were forced past __post_init__
    is refused too); TypeError for anything else."""
    if not isinstance(limits, SafetyLimits):
        raise TypeError(f"limits must be a SafetyLimits, got {limits!r}")
    check_limits(limits.command_timeout, limits.temperature_limit, limits.temperature_hysteresis)
    return limits


def describe(bits: int) -> str:
    """The names of the bits set, e.g. ``"STALE_COMMAND|OVER_TEMPERATURE"`` (``"OK"`` for 0)."""
    if not bits:
        return "OK"
    return "|".join(b.name for b in SafetyBits if b and bits & b)


__all__ = ["DEFAULT_COMMAND_TIMEOUT", "DEFAULT_TEMPERATURE_HYSTERESIS",
           "DEFAULT_TEMPERATURE_LIMIT", "DriveDecision", "DriveSafety", "SAFETY_BOUNDS",
           "SafetyBits", "SafetyBound", "SafetyLimits", "check_limit", "check_limits",
           "describe"]
